"""The QUBE-Servo 2 pendulum's ancillary controllers (paper Sec. IV) and the switching baseline.

All are ``FeedbackPolicy`` objects on x = [theta, alpha, theta_dot, alpha_dot] (see
``biased_mppi.models.qube``) returning u = [V], clipped to +-V_MAX. Every one is designed once, at
construction, on the *nominal* model parameters passed then (None = ``qube.NOMINAL``); the ``params``
argument of the policy (the plant's or the planner's parameters) is ignored, as a controller built
from a datasheet would be.

  lqr:              discrete LQR at the upright equilibrium, regulating x to [theta_ref, 0, 0, 0].
  lqi:              the LQR plus an integrator of the arm error (tracks theta_ref); stateful.
  energy_swing_up:  Astrom-Furuta energy pumping towards the upright energy E_r.
  switching:        the paper's baseline: LQI near the top at rest, LQR close to the top, else the
                    swing-up; stateful (carries the LQI integrator).

Weights (the paper does not publish its own; ours are chosen by simulation and documented below).
"""

from __future__ import annotations

import control
import jax.numpy as jnp
import numpy as np

from biased_mppi.core.proposals import FeedbackPolicy
from biased_mppi.models import qube
from biased_mppi.numerics import cos, wrap_angle

__all__ = ["LQR_Q", "LQR_R", "LQI_Q", "LQI_R", "EBC_MU", "lqr_gain", "lqi_gain", "lqr", "lqi",
           "energy_swing_up", "switching_mode", "switching", "EBC", "LQR", "LQI"]

# Mode codes of ``switching_mode``.
EBC, LQR, LQI = 0, 1, 2

# State weights on [theta - theta_ref, alpha, theta_dot, alpha_dot] and the voltage weight.
LQR_Q = (5.0, 50.0, 0.5, 0.5)
LQR_R = 0.1
# LQI: the same state weights plus one on the integrated arm error (rad s).
LQI_Q = (5.0, 50.0, 0.5, 0.5, 10.0)
LQI_R = 0.1
# Energy-pumping gain (m/s^2 of pivot acceleration per joule of energy error).
EBC_MU = 150.0


def _diag(w) -> np.ndarray:
    return np.diag(np.asarray(w, np.float64)) if np.ndim(w) == 1 else np.asarray(w, np.float64)


def lqr_gain(params=None, q=LQR_Q, r=LQR_R) -> np.ndarray:
    """K [1, 4] of the discrete LQR (``control.dlqr``) on ``qube.linearize_top(params)``."""
    a, b = qube.linearize_top(params)
    gain, _, _ = control.dlqr(a, b, _diag(q), np.atleast_2d(r))
    return np.asarray(gain)


def lqi_gain(params=None, q=LQI_Q, r=LQI_R) -> np.ndarray:
    """K [1, 5] = [K_x, K_z] of the discrete LQI on ``qube.linearize_top(params)``.

    The augmented state is [x, z] with z_{k+1} = z_k + DT (theta_k - theta_ref), i.e. z is the arm
    error integrated in rad s. python-control's ``dlqr(..., integral_action=C)`` augments with
    z_{k+1} = z_k + C x_k, so C = [DT, 0, 0, 0]. (theta_ref drops out of the design: every
    [theta, 0, 0, 0] is an equilibrium with V = 0.)
    """
    a, b = qube.linearize_top(params)
    integrate_theta = np.array([[qube.DT, 0.0, 0.0, 0.0]])
    gain, _, _ = control.dlqr(a, b, _diag(q), np.atleast_2d(r), integral_action=integrate_theta)
    return np.asarray(gain)


def _state_error(x, theta_ref):
    """[theta - theta_ref, wrap(alpha), theta_dot, alpha_dot]."""
    return jnp.stack([x[0] - theta_ref, wrap_angle(x[1]), x[2], x[3]])


def lqr(params=None, q=LQR_Q, r=LQR_R, theta_ref: float = qube.THETA_REF) -> FeedbackPolicy:
    """Discrete LQR holding the pendulum upright: V = -K [theta - theta_ref, wrap(alpha), theta_dot,
    alpha_dot], clipped to +-V_MAX.

    The paper's LQR only "stabilises the top"; a gain on the arm angle is needed for the closed loop to
    be asymptotically stable (theta would otherwise drift), so the arm is regulated to theta_ref (the
    task's 1 rad by default, so that the LQR -> LQI hand-over in ``switching`` is smooth).
    Weights ``LQR_Q`` = diag(5, 50, 0.5, 0.5), ``LQR_R`` = 0.1, giving K = [-1.79, 27.2, -1.14, 2.25]
    on the nominal model (Quanser's balance gain is [-2, 35, -1.5, 3]). Chosen from a grid of 16
    weightings as the one whose switching swing-up (catching from |alpha| = 0.2 at up to ~10 rad/s)
    succeeded on 100/100 plants perturbed by 5 %, with margin against the 10 V limit.
    """
    gain = jnp.asarray(lqr_gain(params, q, r)[0], jnp.float32)  # [4]

    def policy(x, t, params):
        del t, params
        u = -jnp.dot(gain.astype(x.dtype), _state_error(x, theta_ref))
        return jnp.clip(u, -qube.V_MAX, qube.V_MAX)[None]

    return FeedbackPolicy(policy=policy, name="lqr")


def _lqi_parts(params, q, r, theta_ref):
    gain = lqi_gain(params, q, r)[0]
    kx = jnp.asarray(gain[:4], jnp.float32)
    kz = float(gain[4])

    def control_and_next(x, z):
        u = -jnp.dot(kx.astype(x.dtype), _state_error(x, theta_ref)) - kz * z
        return jnp.clip(u, -qube.V_MAX, qube.V_MAX)[None], z + qube.DT * (x[0] - theta_ref)

    return control_and_next


def _zero_integrator(x0, params):
    del params
    return jnp.zeros((), jnp.asarray(x0).dtype)


def lqi(theta_ref: float = qube.THETA_REF, params=None, q=LQI_Q, r=LQI_R) -> FeedbackPolicy:
    """Discrete LQI tracking theta_ref with the pendulum upright (stateful).

    V = -K_x [theta - theta_ref, wrap(alpha), theta_dot, alpha_dot] - K_z z, clipped to +-V_MAX, with
    the policy state z (a scalar, ``init`` -> 0) advanced by z <- z + DT (theta - theta_ref) after
    each input. Weights ``LQI_Q`` = diag(5, 50, 0.5, 0.5, 10) (the last on z, in rad s), ``LQI_R`` =
    0.1: the LQR's weights plus an integral weight, K = [-3.05, 29.7, -1.36, 2.48, -2.49]. Measured on
    the nominal model: a 1-rad arm step from upright at rest settles within 2 % in 3.1 s (27 %
    overshoot, |alpha| <= 0.12 rad, |V| <= 3.1 V); a larger integral weight settles faster but
    overshoots more, a larger theta weight overshoots less but settles slower. (With the nominal model
    there is no steady-state offset for the integrator to remove, since V = 0 holds the top at any
    theta; it removes offsets from unmodelled constant torques.)
    """
    control_and_next = _lqi_parts(params, q, r, theta_ref)

    def policy(x, t, params, z):
        del t, params
        return control_and_next(x, z)

    return FeedbackPolicy(policy=policy, name="lqi", init=_zero_integrator)


def energy_swing_up(mu: float = EBC_MU, params=None) -> FeedbackPolicy:
    """Astrom-Furuta energy-based swing-up.

    Pivot acceleration a = sat_amax(mu (E_r - E) sign(alpha_dot cos alpha)), amax = kt V_MAX /
    (Rm mr Lr), voltage V = (Rm / kt) mr Lr a, where E is ``qube.energy`` (zero hanging at rest) and
    E_r = mp g Lp. sign(0) is taken as +1, so that the pump starts from rest at alpha = pi. With the
    pivot still, dE/dt is proportional to cos(alpha) alpha_dot theta_dd, hence the sign; note that E
    uses the centre-of-mass inertia, as the implementation notes do (see ``qube.energy`` for why).
    mu = ``EBC_MU`` = 150, the low end of the notes' 150-200. Measured: alone from rest at the bottom
    it first reaches |alpha| < 0.2 after ~1 s (mu = 50 never does); inside ``switching`` it swung up
    and balanced 200/200 plants perturbed by 5 % (mu = 125: 200/200, mu = 175: 193/200).
    """
    p = qube.NOMINAL if params is None else params
    energy_top = float(qube.upright_energy(p))
    volts_per_accel = float(p.Rm / p.kt * p.mr * p.Lr)  # V per m/s^2
    accel_max = qube.V_MAX / volts_per_accel

    def policy(x, t, params):
        del t, params
        error = energy_top - qube.energy(x, p)
        direction = jnp.where(x[3] * cos(x[1]) >= 0.0, 1.0, -1.0)
        accel = jnp.clip(mu * error * direction, -accel_max, accel_max)
        return jnp.clip(volts_per_accel * accel, -qube.V_MAX, qube.V_MAX)[None]

    return FeedbackPolicy(policy=policy, name="ebc")


def switching_mode(x, alpha_catch: float = 0.2, alpha_track: float = 0.05, alpha_dot_track: float = 0.1):
    """The paper's switching rule on the current state x [4] (no memory): int32 ``LQI`` (2) if
    |wrap(alpha)| < alpha_track and |alpha_dot| < alpha_dot_track, else ``LQR`` (1) if
    |wrap(alpha)| < alpha_catch, else ``EBC`` (0)."""
    alpha = jnp.abs(wrap_angle(x[1]))
    tracking = (alpha < alpha_track) & (jnp.abs(x[3]) < alpha_dot_track)
    return jnp.where(tracking, LQI, jnp.where(alpha < alpha_catch, LQR, EBC)).astype(jnp.int32)


def switching(theta_ref: float = qube.THETA_REF, params=None, alpha_catch: float = 0.2,
              alpha_track: float = 0.05, alpha_dot_track: float = 0.1) -> FeedbackPolicy:
    """The paper's switching baseline (stateful): EBC, LQR or LQI chosen by ``switching_mode``.

    Built from ``energy_swing_up()``, ``lqr(theta_ref=theta_ref)`` and ``lqi(theta_ref)`` with their
    default weights. The policy state is the LQI integrator z (``init`` -> 0). It advances only while
    the LQI is the active mode and is frozen otherwise (conditional integration): no wind-up during the
    swing-up or a catch, and the mode rule itself stays memoryless as in the paper.
    """
    ebc_policy = energy_swing_up(params=params).policy
    lqr_policy = lqr(params, theta_ref=theta_ref).policy
    lqi_step = _lqi_parts(params, LQI_Q, LQI_R, theta_ref)

    def policy(x, t, params, z):
        mode = switching_mode(x, alpha_catch, alpha_track, alpha_dot_track)
        u_lqi, z_next = lqi_step(x, z)
        u = jnp.where(mode == LQI, u_lqi, jnp.where(mode == LQR, lqr_policy(x, t, params), ebc_policy(x, t, params)))
        return u, jnp.where(mode == LQI, z_next, z)

    return FeedbackPolicy(policy=policy, name="switching", init=_zero_integrator)
