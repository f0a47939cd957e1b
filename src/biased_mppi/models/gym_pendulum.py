"""The gym/gymnasium Pendulum-v1 (the demo and the peer benchmark's problem).

State x = [theta, theta_dot] with theta = 0 upright; input u = [torque], |u| <= 2; dt = 0.05 s:
  theta_dot' = clip(theta_dot + (3 g / (2 l) sin(theta) + 3 / (m l^2) u) dt, -8, 8)
  theta'     = theta + theta_dot' dt
Running cost (gym's reward, negated): wrap(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2, charged here on
the state the input leads to (as in the peer benchmark).
"""

from __future__ import annotations

import jax.numpy as jnp

from biased_mppi import numerics

__all__ = ["G", "MASS", "LENGTH", "DT", "MAX_SPEED", "MAX_TORQUE", "dynamics", "dynamics_with_mass",
           "running_cost", "energy", "upright_energy"]

G, MASS, LENGTH, DT = 10.0, 1.0, 1.0, 0.05
MAX_SPEED, MAX_TORQUE = 8.0, 2.0


def dynamics(x, u, params=None):
    """x [2], u [1] -> x_next [2] (the input is clipped to +-2 as gym does)."""
    del params
    return dynamics_with_mass(x, u, MASS)


def dynamics_with_mass(x, u, mass):
    """``dynamics`` of a rod of ``mass`` kg instead of MASS: a plant that is not the model (``mass`` may be
    traced, e.g. vmapped over a sweep of plants)."""
    theta, theta_dot = x[0], x[1]
    torque = jnp.clip(u[0], -MAX_TORQUE, MAX_TORQUE)
    accel = 3.0 * G / (2.0 * LENGTH) * numerics.sin(theta) + 3.0 / (mass * LENGTH**2) * torque
    theta_dot = jnp.clip(theta_dot + accel * DT, -MAX_SPEED, MAX_SPEED)
    return jnp.stack([theta + theta_dot * DT, theta_dot])


def running_cost(x, u, t=None, params=None):
    """Gym's per-step cost of reaching x with input u: wrap(theta)^2 + 0.1 theta_dot^2 + 0.001 u^2."""
    del t, params
    return numerics.wrap_angle(x[0]) ** 2 + 0.1 * x[1] ** 2 + 0.001 * u[0] ** 2


def energy(x):
    """Mechanical energy of the rod (I = m l^2 / 3, zero at the pivot height): 1/2 I w^2 + m g l/2 cos."""
    inertia = MASS * LENGTH**2 / 3.0
    return 0.5 * inertia * x[1] ** 2 + MASS * G * 0.5 * LENGTH * numerics.cos(x[0])


def upright_energy() -> float:
    """Energy at rest upright."""
    return MASS * G * 0.5 * LENGTH
