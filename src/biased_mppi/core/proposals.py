"""Ancillary controllers: the proposals that bias the sampling distribution.

Each ancillary controller contributes exactly one of the K input sequences per control step (paper
Sec. III-B); the other K - J are Gaussian perturbations of the shifted previous plan. Two kinds:

* ``FeedbackPolicy``: a closed-loop policy evaluated at every horizon step on the state of *its own*
  rollout, inside the same batched rollout as the Gaussian samples (LQR, energy-based swing-up, a
  tracker). It may carry internal state (an integrator, a dynamic H-infinity controller) that
  advances along its rollout.
* ``OpenLoop``: a whole input sequence computed once from the current state (braking, go-slow, a
  sequence from a planner or a learned predictor). ``constant`` builds the common special case.

Shapes: x [n] one state, u [m] one input, sequence [T, m]. ``params`` is whatever the user passes to
``Controller.step`` (a pytree, or None).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax.numpy as jnp

__all__ = ["FeedbackPolicy", "OpenLoop", "constant", "Ancillary"]


@dataclasses.dataclass(frozen=True)
class FeedbackPolicy:
    """A closed-loop ancillary controller.

    Stateless: ``policy(x, t, params) -> u``.
    Stateful (``init`` given): ``policy(x, t, params, policy_state) -> (u, policy_state)`` and
    ``init(x0, params) -> policy_state``, called at the start of every rollout with the current state.

    x: [n] the state of this policy's own rollout at horizon step t (t: int32 scalar, 0..T-1).
    u: [m], clipped to the controller's bounds before it is applied.
    """

    policy: Callable[..., Any]
    name: str = "feedback"
    init: Callable[[Any, Any], Any] | None = None

    @property
    def stateful(self) -> bool:
        return self.init is not None


@dataclasses.dataclass(frozen=True)
class OpenLoop:
    """An open-loop ancillary controller: ``sequence(x0, params) -> [T, m]`` (or [m], held constant)."""

    sequence: Callable[[Any, Any], Any]
    name: str = "open_loop"


def constant(u, name: str = "constant") -> OpenLoop:
    """An open-loop primitive holding the input u ([m]) over the whole horizon (e.g. braking: zeros)."""
    u = jnp.asarray(u)

    def sequence(x0, params):
        del x0, params
        return u  # [m]: the controller broadcasts it to [T, m]

    return OpenLoop(sequence=sequence, name=name)


Ancillary = FeedbackPolicy | OpenLoop
