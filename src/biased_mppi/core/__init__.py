"""The controller core: configuration, proposals, samplers, filters, weighting, temperature rules, noise,
and the two-stage multi-agent planner."""

from biased_mppi.core.config import MPPIConfig
from biased_mppi.core.controller import Controller, ControllerState, StepInfo
from biased_mppi.core.filters import SavitzkyGolay
from biased_mppi.core.multiagent import (
    AgentFeedbackPolicy,
    AgentOpenLoop,
    TwoStageController,
    TwoStageInfo,
    agent_constant,
)
from biased_mppi.core.proposals import FeedbackPolicy, OpenLoop, constant
from biased_mppi.core.samplers import Sampler, coloured, halton_spline, knots, white
from biased_mppi.core.temperature import EtaBand, FixedTemperature, TemperatureRule
from biased_mppi.core.weighting import (
    BiasedWeighting,
    ClassicWeighting,
    Weighting,
    classic_control_cost,
    normalized_weights,
    sanitize_costs,
)

__all__ = [
    "MPPIConfig", "Controller", "ControllerState", "StepInfo", "FeedbackPolicy", "OpenLoop", "constant",
    "Sampler", "white", "knots", "coloured", "halton_spline", "SavitzkyGolay",
    "EtaBand", "FixedTemperature", "TemperatureRule", "Weighting", "BiasedWeighting", "ClassicWeighting",
    "classic_control_cost", "normalized_weights", "sanitize_costs",
    "TwoStageController", "TwoStageInfo", "AgentFeedbackPolicy", "AgentOpenLoop", "agent_constant",
]
