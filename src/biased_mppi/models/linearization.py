"""Linearisation of a discrete (or continuous-time) model about an equilibrium.

``linearize(dynamics, x_eq, u_eq, params) -> (A [n, n], B [n, m])``, the Jacobians of
``dynamics(x, u, params)`` with respect to x and u at (x_eq, u_eq), by ``jax.jacfwd`` in float32,
returned as float64 NumPy (what controller synthesis consumes). The model layer owns it so that models
(``qube.linearize_top``) and the ancillary controllers built on them (``ancillary.linear``) share it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["linearize"]


@functools.lru_cache(maxsize=64)
def _jacobians(dynamics: Callable) -> Callable:
    """(x, u, params) -> (d dynamics / dx, d dynamics / du), compiled once per model function (op by op, a
    model's integrator loop is dispatched primitive by primitive: seconds per call)."""
    return jax.jit(jax.jacfwd(dynamics, argnums=(0, 1)))


def linearize(dynamics: Callable, x_eq, u_eq, params=None) -> tuple[np.ndarray, np.ndarray]:
    """(A [n, n], B [n, m]) of x_next = dynamics(x, u, params) at (x_eq, u_eq), in float64 NumPy."""
    # Concrete even when called while JAX traces (a policy built inside jit): the synthesis is NumPy.
    with jax.ensure_compile_time_eval():
        x_eq = jnp.asarray(x_eq, jnp.float32)
        u_eq = jnp.asarray(u_eq, jnp.float32)
        a, b = _jacobians(dynamics)(x_eq, u_eq, params)
    return np.asarray(a, np.float64), np.asarray(b, np.float64)
