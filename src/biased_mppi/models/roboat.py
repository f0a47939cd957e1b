"""The quarter-scale Roboat: a 3-DOF surface vessel with four thrusters (Wang et al., ICRA 2018).

Notation (SI units, one vessel):
  s = [x, y, psi, u, v, r]   pose in the world frame (psi = 0 points along +x, not wrapped) and body
                             velocities: surge u, sway v [m/s], yaw rate r [rad/s].
  f = [f1, f2, f3, f4]       thrusts [N], |f_i| <= F_MAX = 6 N: f1, f2 port / starboard surge
                             thrusters, f3, f4 bow / stern sway thrusters.
  LENGTH x WIDTH             the hull, 0.90 m x 0.45 m (used by the scenarios' collision checks).

Continuous dynamics (``derivative``; identified parameters, the defaults of ``RoboatParams``):
  M nu_dot + C(nu) nu + D nu = B f,        eta_dot = R(psi) nu,
  M = diag(m11, m22, m33) = diag(12, 24, 1.5),   D = diag(d11, d22, d33) = diag(6, 8, 1.35),
  C(nu) = [[0, 0, -m22 v], [0, 0, m11 u], [m22 v, -m11 u, 0]]   (skew-symmetric: no work done),
  B = [[1, 1, 0, 0], [0, 0, 1, 1], [a/2, -a/2, b/2, -b/2]],  a = 0.45 m, b = 0.90 m
  (``thrust_matrix``; ``coriolis_force`` = C(nu) nu, ``kinetic_energy`` = 1/2 nu' M nu).
``NOMINAL`` keeps the Coriolis/centripetal term C; ``WITHOUT_CORIOLIS`` drops it.
Steady straight motion (``steady_surge_speed``): u = (f1 + f2) / d11, so full forward thrust gives
2 m/s, the vessel's top surge speed.

Directional instability (with C): linearised about straight motion at surge speed u0, sway and yaw
obey
  [v, r]_dot = [[-d22/m22, -m11 u0/m22], [-(m22 - m11) u0/m33, -d33/m33]] [v, r]
(``sway_yaw_matrix``), whose determinant is negative above
  u* = sqrt(d22 d33 / (m11 (m22 - m11))) = 0.27 m/s   (``critical_surge_speed``):
above it the heading diverges unless it is actively controlled (at 1.5 m/s the unstable mode grows
at 2.4 /s, doubling every 0.3 s).

Discretisation (``step``): 10 Hz (DT = 0.1 s), zero-order hold on f, one classic RK4 step per period.
The planner and the simulated plant use the same model.

Several vessels (``joint_dynamics``, ``joint_bounds``): the joint state is the flat vessel-major
vector [A * 6] (vessel a owns s[6a : 6a + 6]) and the joint input [A * 4] (f[4a : 4a + 4]); vessels
do not interact physically.

Rationale and measurements: docs/vessels.md.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from biased_mppi import numerics

__all__ = [
    "DT", "F_MAX", "STATE_DIM", "INPUT_DIM", "LENGTH", "WIDTH", "RoboatParams", "NOMINAL", "WITHOUT_CORIOLIS",
    "critical_surge_speed", "sway_yaw_matrix",
    "thrust_matrix", "derivative", "step", "joint_dynamics", "joint_bounds", "kinetic_energy",
    "coriolis_force", "steady_surge_speed",
]

DT = 0.1  # s (10 Hz)
F_MAX = 6.0  # N per thruster
STATE_DIM = 6
INPUT_DIM = 4
LENGTH = 0.90  # m, hull length of the quarter-scale Roboat
WIDTH = 0.45  # m, hull width


class RoboatParams(NamedTuple):
    """Model parameters: inertia m11, m22, m33 [kg, kg, kg m^2], damping d11, d22, d33
    [N s/m, N s/m, N m s], thruster lever arms a, b [m]; coriolis: include C(nu) nu (static)."""

    m11: float = 12.0
    m22: float = 24.0
    m33: float = 1.5
    d11: float = 6.0
    d22: float = 8.0
    d33: float = 1.35
    a: float = 0.45
    b: float = 0.90
    coriolis: bool = True


NOMINAL = RoboatParams()
WITHOUT_CORIOLIS = RoboatParams(coriolis=False)


def thrust_matrix(p: RoboatParams = NOMINAL) -> np.ndarray:
    """B [3, 4]: thrusts to body forces and moment (tau_u, tau_v, tau_r)."""
    return np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0], [p.a / 2, -p.a / 2, p.b / 2, -p.b / 2]])


def steady_surge_speed(thrust_each: float, p: RoboatParams = NOMINAL) -> float:
    """Steady surge speed [m/s] for f1 = f2 = thrust_each, f3 = f4 = 0: B f / D = 2 f / d11."""
    return 2.0 * thrust_each / p.d11


def sway_yaw_matrix(u0: float, p: RoboatParams = NOMINAL) -> np.ndarray:
    """[2, 2]: the sway-yaw dynamics linearised about straight motion at surge speed u0 (with C)."""
    return np.array([[-p.d22 / p.m22, -p.m11 * u0 / p.m22], [-(p.m22 - p.m11) * u0 / p.m33, -p.d33 / p.m33]])


def critical_surge_speed(p: RoboatParams = NOMINAL) -> float:
    """The surge speed [m/s] above which straight motion is unstable with C (module docstring)."""
    return float(np.sqrt(p.d22 * p.d33 / (p.m11 * (p.m22 - p.m11))))


def coriolis_force(nu, p: RoboatParams = NOMINAL):
    """C(nu) nu [3] for body velocities nu = [u, v, r] [3]."""
    u, v, r = nu[0], nu[1], nu[2]
    return jnp.stack([-p.m22 * v * r, p.m11 * u * r, (p.m22 - p.m11) * u * v])


def kinetic_energy(s, p: RoboatParams = NOMINAL):
    """1/2 nu' M nu of one vessel state s [6] (or [..., 6])."""
    s = jnp.asarray(s)
    return 0.5 * (p.m11 * s[..., 3] ** 2 + p.m22 * s[..., 4] ** 2 + p.m33 * s[..., 5] ** 2)


def derivative(s, f, p: RoboatParams = NOMINAL):
    """s_dot [6] of one vessel: state s [6], thrusts f [4]."""
    psi, u, v, r = s[2], s[3], s[4], s[5]
    c, sn = numerics.cos(psi), numerics.sin(psi)
    tau_u = f[0] + f[1]
    tau_v = f[2] + f[3]
    tau_r = 0.5 * p.a * (f[0] - f[1]) + 0.5 * p.b * (f[2] - f[3])
    if p.coriolis:
        tau_u = tau_u + p.m22 * v * r
        tau_v = tau_v - p.m11 * u * r
        tau_r = tau_r - (p.m22 - p.m11) * u * v
    u_dot = (tau_u - p.d11 * u) / p.m11
    v_dot = (tau_v - p.d22 * v) / p.m22
    r_dot = (tau_r - p.d33 * r) / p.m33
    return jnp.stack([u * c - v * sn, u * sn + v * c, r, u_dot, v_dot, r_dot])


def step(s, f, p: RoboatParams = NOMINAL, dt: float = DT):
    """One vessel over one period: RK4, zero-order hold on f. s [6], f [4] -> [6]."""
    k1 = derivative(s, f, p)
    k2 = derivative(s + 0.5 * dt * k1, f, p)
    k3 = derivative(s + 0.5 * dt * k2, f, p)
    k4 = derivative(s + dt * k3, f, p)
    return s + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def joint_dynamics(num_agents: int, p: RoboatParams = NOMINAL, dt: float = DT):
    """The model of A = num_agents independent vessels: ``f(x [A*6], u [A*4], params) -> [A*6]``
    (params, the planner's, is ignored)."""
    a_count = int(num_agents)

    def dynamics(x, u, params=None):
        del params
        parts = [step(x[STATE_DIM * a: STATE_DIM * (a + 1)], u[INPUT_DIM * a: INPUT_DIM * (a + 1)], p, dt)
                 for a in range(a_count)]
        return jnp.concatenate(parts)

    return dynamics


def joint_bounds(num_agents: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) [A*4] thrust bounds."""
    hi = np.full(INPUT_DIM * int(num_agents), F_MAX)
    return -hi, hi
