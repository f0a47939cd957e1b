"""biased-mppi: Biased-MPPI (Trevisan & Alonso-Mora) sampling-based MPC in JAX.

The core (``biased_mppi.core``) is re-exported here:

    cfg = MPPIConfig(horizon=50, num_samples=100, state_dim=2, control_dim=1, noise_cov=1.0,
                     lower=-2.0, upper=2.0, temperature_rule=EtaBand(2, 5))
    ctrl = Controller(cfg, dynamics, running_cost, ancillary=[FeedbackPolicy(my_policy, "lqr")])
    state = ctrl.init(jax.random.key(0))
    u, state, info = ctrl.step(state, x)
"""

from biased_mppi.core import (
    Controller,
    ControllerState,
    EtaBand,
    FeedbackPolicy,
    FixedTemperature,
    MPPIConfig,
    OpenLoop,
    SavitzkyGolay,
    StepInfo,
    coloured,
    constant,
    halton_spline,
    knots,
    white,
)
from biased_mppi._version import __version__
from biased_mppi.loop import Episode, run_episode

__all__ = [
    "Controller", "ControllerState", "StepInfo", "MPPIConfig", "EtaBand", "FixedTemperature",
    "FeedbackPolicy", "OpenLoop", "constant", "white", "knots", "coloured", "halton_spline", "SavitzkyGolay",
    "Episode", "run_episode", "__version__",
]
