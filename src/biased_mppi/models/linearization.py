"""Linearisation of a discrete (or continuous-time) model about an equilibrium.

``linearize(dynamics, x_eq, u_eq, params) -> (A [n, n], B [n, m])``, the Jacobians of
``dynamics(x, u, params)`` with respect to x and u at (x_eq, u_eq), by ``jax.jacfwd`` in float32,
returned as float64 NumPy (what controller synthesis consumes). The model layer owns it so that models
(``qube.linearize_top``) and the ancillary controllers built on them (``ancillary.linear``) share it.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["linearize"]


def linearize(dynamics: Callable, x_eq, u_eq, params=None) -> tuple[np.ndarray, np.ndarray]:
    """(A [n, n], B [n, m]) of x_next = dynamics(x, u, params) at (x_eq, u_eq), in float64 NumPy."""
    # Concrete even when called while JAX traces (a policy built inside jit): the synthesis is NumPy.
    with jax.ensure_compile_time_eval():
        x_eq = jnp.asarray(x_eq, jnp.float32)
        u_eq = jnp.asarray(u_eq, jnp.float32)
        a = jax.jacfwd(dynamics, argnums=0)(x_eq, u_eq, params)
        b = jax.jacfwd(dynamics, argnums=1)(x_eq, u_eq, params)
    return np.asarray(a, np.float64), np.asarray(b, np.float64)
