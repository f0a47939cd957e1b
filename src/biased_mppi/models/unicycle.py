"""A velocity-controlled unicycle (the paper's Sec. VI model of the Clearpath Jackal).

Notation (SI units):
  x = [px, py, theta]  position [m] and heading [rad] (theta = 0 points along +x; not wrapped).
  u = [v, w]           forward speed [m/s] and turn rate [rad/s], |v| <= V_MAX, |w| <= W_MAX.

Discrete model, explicit Euler over one control period DT (zero-order hold on u):
  px'    = px + v cos(theta) DT
  py'    = py + v sin(theta) DT
  theta' = theta + w DT
Within one period the robot therefore moves along a straight segment at heading theta, which is
what the scenario's collision check interpolates. The bounds are enforced by the controller (it clips
every sample); the model itself does not saturate.
"""

from __future__ import annotations

import jax.numpy as jnp

from biased_mppi import numerics

__all__ = ["DT", "V_MAX", "W_MAX", "LOWER", "UPPER", "dynamics"]

DT = 0.1  # s (10 Hz)
V_MAX = 2.0  # m/s
W_MAX = 1.0  # rad/s
LOWER = (-V_MAX, -W_MAX)
UPPER = (V_MAX, W_MAX)


def dynamics(x, u, params=None):
    """x [3], u [2] -> x_next [3] (params unused)."""
    del params
    theta = x[2]
    v, w = u[0], u[1]
    return jnp.stack([x[0] + v * numerics.cos(theta) * DT, x[1] + v * numerics.sin(theta) * DT, theta + w * DT])
