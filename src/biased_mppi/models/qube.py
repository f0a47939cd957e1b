"""Quanser QUBE-Servo 2 rotary inverted pendulum (the paper's Sec. IV plant and model).

Notation (SI units):
  x = [theta, alpha, theta_dot, alpha_dot]  arm angle, pendulum angle (alpha = 0 upright, alpha = pi
      hanging down), and their rates. theta is *not* wrapped (the task tracks theta_r = 1 rad).
  u = [V]  motor voltage, clipped to |V| <= V_MAX inside the model.
  Rm, kt, km  motor resistance, torque constant, back-EMF constant.
  mr, Lr      arm mass and length;  Jr = mr Lr^2 / 12 (about its centre, derived, not a parameter).
  mp, Lp      pendulum mass and length;  Jp = mp Lp^2 / 12 (about its centre, derived).
  Dr, Dp      viscous damping of the arm and the pendulum joints;  g = G = 9.81 (a constant).

Equations of motion (s = sin alpha, c = cos alpha), M(alpha) [theta_dd, alpha_dd]' = rhs:
  m11 = Jr + mp Lr^2 + 1/4 mp Lp^2 s^2     m12 = -1/2 mp Lp Lr c     m22 = Jp + 1/4 mp Lp^2
  rhs1 = tau - Dr theta_dot - 1/2 mp Lp^2 s c theta_dot alpha_dot - 1/2 mp Lp Lr s alpha_dot^2
  rhs2 = -Dp alpha_dot + 1/4 mp Lp^2 c s theta_dot^2 + 1/2 mp Lp g s
  tau  = kt (V - km theta_dot) / Rm        (back-EMF damps the arm; the sign matters)
M is solved in closed form (Cramer's rule, det = m11 m22 - m12^2 > 0). These are the Euler-Lagrange
equations of T = 1/2 (m11 theta_dot^2 + 2 m12 theta_dot alpha_dot + m22 alpha_dot^2),
U = 1/2 mp g Lp (1 + cos alpha), which ``total_energy`` returns.

The discrete model ``dynamics`` integrates these with RK4 over one control period DT (zero-order hold
on V). ``running_cost`` is the paper's C_p with theta_r = 1.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics
from biased_mppi.models.integrators import rk4
from biased_mppi.models.linearization import linearize

__all__ = ["QubeParams", "NOMINAL", "G", "DT", "V_MAX", "SUBSTEPS", "THETA_REF", "perturbed",
           "derivative", "dynamics", "upright_energy", "energy", "total_energy",
           "running_cost", "linearize_top", "linearize_top_continuous"]


class QubeParams(NamedTuple):
    """Physical parameters (a pytree: fields may be floats or JAX arrays with a common batch shape)."""

    Rm: Any  # ohm
    kt: Any  # N m / A
    km: Any  # V s / rad
    mr: Any  # kg
    Lr: Any  # m
    mp: Any  # kg
    Lp: Any  # m
    Dr: Any  # N m s / rad
    Dp: Any  # N m s / rad


# Quanser's published values; the damping values are the ones of the implementation notes.
NOMINAL = QubeParams(Rm=8.4, kt=0.042, km=0.042, mr=0.095, Lr=0.085, mp=0.024, Lp=0.129, Dr=5e-4, Dp=5e-5)
G = 9.81
DT = 0.02  # s, 50 Hz control
V_MAX = 10.0  # V
# RK4 sub-steps per control period (h = 5 ms). Measured (float64, random voltages, 50 steps = one
# 1-s horizon, against 64 sub-steps), the worst angle error from hanging, from upright and mid-swing:
# 1 sub-step 0.09 rad, 2 sub-steps 3e-3 rad, 4 sub-steps 1e-4 rad. 4 keeps the integration error
# far below the 5 % model error (and the swing-up unchanged) at 4x the cost of one step.
SUBSTEPS = 4
THETA_REF = 1.0  # rad, the task's arm reference


def perturbed(key, std: float = 0.05, base: QubeParams = NOMINAL) -> QubeParams:
    """Every field of ``base`` multiplied by (1 + gamma_i), gamma_i ~ N(0, std^2) independently.

    std is the *standard deviation* (we read the paper's "gamma ~ N(0, 0.05)" as std 0.05). Works
    under jit, and under vmap over keys (the fields then get the keys' batch shape).
    """
    gamma = std * jax.random.normal(key, (len(base),))
    return QubeParams(*(jnp.asarray(b) * (1.0 + gamma[i]) for i, b in enumerate(base)))


def _resolve(params) -> QubeParams:
    return NOMINAL if params is None else params


def derivative(x, u, params=None):
    """Continuous-time dynamics: x [4], u [1] -> x_dot [4] (V clipped to +-V_MAX), in x's dtype."""
    p = _resolve(params)
    theta_dot, alpha_dot = x[2], x[3]
    s, c = numerics.sin(x[1]), numerics.cos(x[1])
    volts = jnp.clip(u[0], -V_MAX, V_MAX)
    tau = p.kt * (volts - p.km * theta_dot) / p.Rm
    jr = p.mr * p.Lr**2 / 12.0
    jp = p.mp * p.Lp**2 / 12.0
    half_mlp = 0.5 * p.mp * p.Lp  # 1/2 mp Lp
    quarter_mlp2 = 0.25 * p.mp * p.Lp**2  # 1/4 mp Lp^2
    m11 = jr + p.mp * p.Lr**2 + quarter_mlp2 * s * s
    m12 = -half_mlp * p.Lr * c
    m22 = jp + quarter_mlp2
    rhs1 = tau - p.Dr * theta_dot - 2.0 * quarter_mlp2 * s * c * theta_dot * alpha_dot \
        - half_mlp * p.Lr * s * alpha_dot**2
    rhs2 = -p.Dp * alpha_dot + quarter_mlp2 * c * s * theta_dot**2 + half_mlp * G * s
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    theta_dd = (m22 * rhs1 - m12 * rhs2) * inv_det
    alpha_dd = (m11 * rhs2 - m12 * rhs1) * inv_det
    return jnp.stack([theta_dot, alpha_dot, theta_dd, alpha_dd]).astype(jnp.result_type(x))


_step = rk4(derivative, DT, SUBSTEPS)


def dynamics(x, u, params=None):
    """Discrete model: x [4], u [1] -> x after DT (RK4, SUBSTEPS sub-steps). params None = NOMINAL."""
    return _step(x, u, _resolve(params))


def upright_energy(params=None):
    """E_r = mp g Lp: the pendulum energy ``energy`` at rest upright."""
    p = _resolve(params)
    return p.mp * G * p.Lp


def energy(x, params=None):
    """The swing-up law's pendulum energy, as in the implementation notes (Sec. 2.4):
    E = 1/2 Jp alpha_dot^2 + 1/2 mp g Lp (1 + cos alpha),  Jp = mp Lp^2 / 12.

    Zero hanging at rest; E_r = mp g Lp (``upright_energy``) upright at rest. Jp is the inertia about
    the pendulum's *centre*, not its pivot (mp Lp^2 / 3), so this is not the energy of the pendulum
    with the pivot held still (``total_energy`` is the physical energy). Measured here, with the
    pivot inertia the level E = E_r is the homoclinic orbit in theory but the swing-up stalls near
    |alpha| = 1.4-1.9 rad on this plant for every mu in 50-300: the arm spins at ~15 rad/s and the
    centrifugal term 1/4 mp Lp^2 c s theta_dot^2 holds the pendulum near horizontal. With Jp the law
    pumps harder and the pendulum arrives at the top still moving, where the LQR catches it.
    """
    p = _resolve(params)
    jp = p.mp * p.Lp**2 / 12.0
    return 0.5 * jp * x[3] ** 2 + 0.5 * p.mp * G * p.Lp * (1.0 + numerics.cos(x[1]))


def total_energy(x, params=None):
    """Arm + pendulum kinetic energy plus the pendulum's potential energy (zero hanging at rest).

    T = 1/2 (m11 theta_dot^2 + 2 m12 theta_dot alpha_dot + m22 alpha_dot^2), U = 1/2 mp g Lp (1 + cos
    alpha). Its rate is theta_dot (tau - Dr theta_dot) - Dp alpha_dot^2: it is conserved when
    Dr = Dp = 0 and the motor exerts no torque (V = 0 and km = 0, since back-EMF brakes the arm).
    """
    p = _resolve(params)
    s, c = numerics.sin(x[1]), numerics.cos(x[1])
    theta_dot, alpha_dot = x[2], x[3]
    m11 = p.mr * p.Lr**2 / 12.0 + p.mp * p.Lr**2 + 0.25 * p.mp * p.Lp**2 * s * s
    m12 = -0.5 * p.mp * p.Lp * p.Lr * c
    m22 = p.mp * p.Lp**2 / 3.0  # Jp + 1/4 mp Lp^2, the inertia about the pivot
    kinetic = 0.5 * (m11 * theta_dot**2 + 2.0 * m12 * theta_dot * alpha_dot + m22 * alpha_dot**2)
    return kinetic + 0.5 * p.mp * G * p.Lp * (1.0 + c)


def running_cost(x, u, t=None, params=None, theta_ref: float = THETA_REF):
    """The paper's C_p on the state x [4] that the input leads to (u unused):
    100 ((theta - theta_ref)^2 + wrap(alpha)^2) + theta_dot^2 + 2 alpha_dot^2."""
    del u, t, params
    alpha = numerics.wrap_angle(x[1])
    return 100.0 * ((x[0] - theta_ref) ** 2 + alpha**2) + x[2] ** 2 + 2.0 * x[3] ** 2


def _as_arrays(params) -> QubeParams:
    """Parameters as strongly typed default-float arrays (one compilation for floats and arrays)."""
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.result_type(float)), _resolve(params))


def linearize_top(params=None) -> tuple[np.ndarray, np.ndarray]:
    """Discrete-time (A [4, 4], B [4, 1]) of ``dynamics`` at x = 0 (upright), u = 0, float64 NumPy."""
    return linearize(dynamics, np.zeros(4), np.zeros(1), _as_arrays(params))


def linearize_top_continuous(params=None) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A [4, 4], B [4, 1]) of ``derivative`` at x = 0, u = 0, float64 NumPy."""
    return linearize(derivative, np.zeros(4), np.zeros(1), _as_arrays(params))
