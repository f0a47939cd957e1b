"""Integrators: turn continuous-time dynamics ``xdot = g(x, u, params)`` into a discrete model
``f(x, u, params) -> x_next`` (the form every controller and plant here takes). Zero-order hold on u.
"""

from __future__ import annotations

from collections.abc import Callable

import jax

__all__ = ["euler", "rk4"]


def euler(derivative: Callable, dt: float, substeps: int = 1) -> Callable:
    """Forward Euler with ``substeps`` equal sub-steps of dt / substeps."""
    h = dt / substeps

    def step(x, u, params):
        def body(_, x):
            return x + h * derivative(x, u, params)

        return jax.lax.fori_loop(0, substeps, body, x) if substeps > 1 else body(0, x)

    return step


def rk4(derivative: Callable, dt: float, substeps: int = 1) -> Callable:
    """Classic fourth-order Runge-Kutta with ``substeps`` equal sub-steps of dt / substeps."""
    h = dt / substeps

    def one(x, u, params):
        k1 = derivative(x, u, params)
        k2 = derivative(x + 0.5 * h * k1, u, params)
        k3 = derivative(x + 0.5 * h * k2, u, params)
        k4 = derivative(x + h * k3, u, params)
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def step(x, u, params):
        if substeps == 1:
            return one(x, u, params)
        return jax.lax.fori_loop(0, substeps, lambda _, x: one(x, u, params), x)

    return step
