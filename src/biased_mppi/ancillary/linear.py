"""Linear-quadratic ancillary controllers synthesised with python-control.

``linearize`` (re-exported from ``models.linearization``) differentiates the nonlinear discrete model
with ``jax.jacfwd``; ``dlqr_gain`` calls ``control.dlqr`` (slycot underneath). The resulting policy
u = u_eq - K (x - x_eq), with the angle errors wrapped, is an ordinary ``FeedbackPolicy``.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.proposals import FeedbackPolicy
from biased_mppi.models.linearization import linearize
from biased_mppi.numerics import wrap_angle

__all__ = ["linearize", "dlqr_gain", "lqr_policy"]


def dlqr_gain(a, b, q, r) -> np.ndarray:
    """The discrete LQR gain K [m, n] for weights Q [n, n] (or [n] diagonal) and R [m, m] (or [m])."""
    q = np.diag(q) if np.ndim(q) == 1 else np.asarray(q)
    r = np.diag(r) if np.ndim(r) == 1 else np.atleast_2d(r)
    gain, _, _ = control.dlqr(a, b, q, r)
    return np.asarray(gain)


def lqr_policy(
    gain, x_eq, u_eq, angle_indices: Sequence[int] = (), name: str = "lqr", region: float | None = None
) -> FeedbackPolicy:
    """u = u_eq - K (x - x_eq), angle components of the error wrapped to [-pi, pi].

    region: if given, the policy outputs u_eq (does nothing) when the wrapped error of the first
    angle index exceeds it, so that a linear controller is not asked far outside its validity.
    """
    gain = jnp.asarray(gain, jnp.float32)
    x_eq = jnp.asarray(x_eq, jnp.float32)
    u_eq = jnp.asarray(u_eq, jnp.float32)
    mask = np.zeros(x_eq.shape[0], bool)
    mask[list(angle_indices)] = True
    mask = jnp.asarray(mask)

    def policy(x, t, params):
        del t, params
        err = x - x_eq
        err = jnp.where(mask, wrap_angle(err), err)
        u = u_eq - gain @ err
        if region is not None:
            u = jnp.where(jnp.abs(err[angle_indices[0]]) <= region, u, u_eq)
        return u

    return FeedbackPolicy(policy=policy, name=name)
