"""biased-mppi: Biased-MPPI (Trevisan & Alonso-Mora) sampling-based MPC in JAX.

The core (``biased_mppi.core``) and the episode loop (``biased_mppi.loop``) are re-exported here:

    cfg = MPPIConfig(horizon=50, num_samples=100, state_dim=2, control_dim=1, noise_cov=1.0,
                     lower=-2.0, upper=2.0, temperature_rule=EtaBand(2, 5))
    ctrl = Controller(cfg, dynamics, running_cost, ancillary=[FeedbackPolicy(my_policy, "lqr")])
    state = ctrl.init(jax.random.key(0))
    u, state, info = ctrl.step(state, x)

The re-exports load on first use (PEP 562), so that ``import biased_mppi.cli`` (the command line's
``--help``) and ``import biased_mppi.experiments.worker`` do not import JAX before they need it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from biased_mppi._version import __version__

if TYPE_CHECKING:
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
    from biased_mppi.loop import Episode, run_episode

__all__ = [
    "Controller", "ControllerState", "StepInfo", "MPPIConfig", "EtaBand", "FixedTemperature",
    "FeedbackPolicy", "OpenLoop", "constant", "white", "knots", "coloured", "halton_spline", "SavitzkyGolay",
    "Episode", "run_episode", "__version__",
]

_FROM_LOOP = frozenset({"Episode", "run_episode"})
_FROM_CORE = frozenset(__all__) - _FROM_LOOP - {"__version__"}


def __getattr__(name: str):
    if name in _FROM_CORE:
        import biased_mppi.core as source
    elif name in _FROM_LOOP:
        import biased_mppi.loop as source
    else:
        raise AttributeError(f"module 'biased_mppi' has no attribute {name!r}")
    value = getattr(source, name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
