"""The controller core: configuration, proposals, samplers, filters, weighting, temperature rules, noise,
the stages of one step, and the two controllers built on them (one joint stage, two-stage multi-agent)."""

from biased_mppi.core.config import MPPIConfig
from biased_mppi.core.controller import Controller, ControllerState, StepInfo
from biased_mppi.core.filters import PlanFilter, SavitzkyGolay
from biased_mppi.core.multiagent import TwoStageController, TwoStageInfo
from biased_mppi.core.proposals import (
    AgentFeedbackPolicy,
    AgentOpenLoop,
    FeedbackPolicy,
    FeedbackProposal,
    OpenLoop,
    OpenLoopProposal,
    agent_constant,
    constant,
    for_each_agent,
)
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
    "FeedbackProposal", "OpenLoopProposal", "Sampler", "white", "knots", "coloured", "halton_spline", "PlanFilter",
    "SavitzkyGolay",
    "EtaBand", "FixedTemperature", "TemperatureRule", "Weighting", "BiasedWeighting", "ClassicWeighting",
    "classic_control_cost", "normalized_weights", "sanitize_costs",
    "TwoStageController", "TwoStageInfo", "AgentFeedbackPolicy", "AgentOpenLoop", "agent_constant", "for_each_agent",
]
