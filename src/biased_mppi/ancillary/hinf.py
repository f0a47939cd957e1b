"""An H-infinity velocity-tracking controller for the Roboat, synthesised with python-control + slycot.

The paper converts the Braking and Go-to-Goal velocity references to thrusts with a linear
H-infinity controller designed with Matlab's ``musyn``; its weights are not published. Here:

Plant (the design model): the Roboat's velocity dynamics linearised at rest (the Coriolis term is
second order in the velocities and vanishes there):
  G(s):  nu_dot = -M^-1 D nu + M^-1 B f,   y = nu = [u, v, r],   3 outputs, 4 thrust inputs.

Mixed-sensitivity problem (``control.mixsyn``, i.e. ``augw`` + ``hinfsyn``), error e = nu_ref - nu:
  minimise  || [W1 S ; W2 K S] ||_inf,   S = (I + G K)^-1,
  W1(s) = (s / MS + WB) / (s + WB * AS) * I3  with MS = 2 (peak |S| <= 2 gamma: robustness),
          WB = 1 rad/s (closed-loop bandwidth), AS = 0.05 (|S(0)| <= 0.05 gamma: a leaky
          integrator; a pure one, AS -> 0, makes "braking" sail back to where it began, since the
          integral of the velocity error is the displacement);
  W2 = 0.1 * I4  (1 / W2 = 10 N, about the thrust range: keeps |K S| and so the thrusts moderate).
Achieved: gamma = 1.36 (``HinfTracker.gamma``; ~1.4 for AS -> 0, as measured when choosing the
dependencies), controller order 6.

Reduction and discretisation: the synthesised controller has one mode at ~-2e7 rad/s (an
artefact of the bi-proper problem); it is residualised (``residualize``: DC gain kept, frequency
response unchanged to ~1e-4 below 10 rad/s), leaving order 5, then discretised with ``control.c2d``
(Tustin) at the 10 Hz control rate. The discrete loop with the ZOH plant is stable (largest
closed-loop pole modulus 0.97). Measured on the nonlinear model with thrust saturation: a 1 m/s surge
step reaches 90 % in 2.5 s and settles 6 % short (the leak); a 0.5 rad/s yaw-rate step reaches
90 % in 1.5 s.

In the rollout the controller is a stateful ``FeedbackPolicy``: its state xc [A, 5] (one copy per
vessel) starts at zero at every plan and advances with its own rollout:
  f_k = Cd xc_k + Dd e_k,   xc_{k+1} = Ad xc_k + Bd e_k.
The synthesis runs once per process (``functools.cache``).
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import NamedTuple

import control
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from biased_mppi.core.proposals import FeedbackPolicy
from biased_mppi.models import roboat

__all__ = ["HinfTracker", "velocity_plant", "weights", "residualize", "synthesize", "tracker_update",
           "velocity_tracking_policy", "MS", "WB", "AS", "W2"]

MS = 2.0  # high-frequency bound of |S| (1 / MS is W1's high-frequency gain)
WB = 1.0  # rad/s, bandwidth of W1
AS = 0.05  # low-frequency bound of |S| (leaky integral action)
W2 = 0.1  # 1/N, control weight


class HinfTracker(NamedTuple):
    """A synthesised velocity tracker.

    Ad [nk, nk], Bd [nk, 3], Cd [4, nk], Dd [4, 3]: the discrete controller, e [3] -> f [4];
    gamma: the achieved H-infinity norm of the weighted problem; continuous: the reduced continuous
    controller (python-control StateSpace); full_order: order before the reduction; dt: its period.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    gamma: float
    continuous: object
    full_order: int
    dt: float

    @property
    def order(self) -> int:
        return int(self.Ad.shape[0])


def velocity_plant(p: roboat.RoboatParams = roboat.NOMINAL) -> control.StateSpace:
    """G(s): thrusts [4] -> body velocities [3], linearised at rest."""
    m = np.diag([p.m11, p.m22, p.m33])
    d = np.diag([p.d11, p.d22, p.d33])
    a = -np.linalg.solve(m, d)
    b = np.linalg.solve(m, roboat.thrust_matrix(p))
    return control.ss(a, b, np.eye(3), np.zeros((3, 4)))


def weights(ms: float = MS, wb: float = WB, as_: float = AS, w2: float = W2):
    """(W1 [3x3], W2 [4x4]) of the mixed-sensitivity problem (module docstring)."""
    w1 = control.tf([1.0 / ms, wb], [1.0, wb * as_])
    w1 = control.append(*[control.ss(w1) for _ in range(3)])
    return w1, control.ss([], [], [], w2 * np.eye(4))


def residualize(sys: control.StateSpace, max_speed: float = 1e3) -> control.StateSpace:
    """Remove the modes faster than ``max_speed`` rad/s by singular perturbation (their states are
    set to their steady state): the DC gain is kept exactly."""
    a, b, c, d = (np.asarray(m, np.float64) for m in (sys.A, sys.B, sys.C, sys.D))
    _, z, slow = scipy.linalg.schur(a, output="real", sort=lambda re, im: np.hypot(re, im) < max_speed)
    if slow == a.shape[0]:
        return sys
    a, b, c = z.T @ a @ z, z.T @ b, c @ z
    a11, a12, a22 = a[:slow, :slow], a[:slow, slow:], a[slow:, slow:]
    x = scipy.linalg.solve_sylvester(a11, -a22, -a12)  # decouples the slow block: a11 x - x a22 + a12 = 0
    b1, b2 = b[:slow] - x @ b[slow:], b[slow:]
    c1, c2 = c[:, :slow], c[:, :slow] @ x + c[:, slow:]
    return control.ss(a11, b1, c1, d - c2 @ np.linalg.solve(a22, b2))


@functools.cache
def synthesize(dt: float = roboat.DT, ms: float = MS, wb: float = WB, as_: float = AS, w2: float = W2) -> HinfTracker:
    """Synthesise, reduce and discretise the tracker (cached: runs once per process and setting)."""
    plant = velocity_plant()
    w1, w2_sys = weights(ms, wb, as_, w2)
    with warnings.catch_warnings():
        # python-control 0.10's augw triggers a FutureWarning inside the library (not our call).
        warnings.simplefilter("ignore", FutureWarning)
        k, _, info = control.mixsyn(plant, w1, w2_sys)
    gamma = float(info[0])
    reduced = residualize(k)
    kd = control.c2d(reduced, dt, method="tustin")
    mats = [np.asarray(m, np.float64) for m in (kd.A, kd.B, kd.C, kd.D)]
    return HinfTracker(*mats, gamma=gamma, continuous=reduced, full_order=int(k.nstates), dt=float(dt))


def tracker_update(tracker: HinfTracker, xc, error):
    """One controller step for A vessels: xc [A, nk], error [A, 3] -> (thrusts [A, 4], xc [A, nk])."""
    dtype = error.dtype
    ad, bd, cd, dd = (jnp.asarray(m, dtype) for m in (tracker.Ad, tracker.Bd, tracker.Cd, tracker.Dd))
    thrust = xc @ cd.T + error @ dd.T
    return thrust, xc @ ad.T + error @ bd.T


def velocity_tracking_policy(reference: Callable, num_agents: int, name: str,
                             tracker: HinfTracker | None = None) -> FeedbackPolicy:
    """A stateful policy for A vessels: ``reference(x [A*6], t, params) -> nu_ref [A, 3]`` (body
    surge, sway, yaw rate), tracked by the H-infinity controller of every vessel. Returns thrusts
    [A*4] (the controller clips them to the bounds)."""
    tracker = tracker or synthesize()
    count = int(num_agents)

    def init(x0, params):
        del params
        return jnp.zeros((count, tracker.order), x0.dtype)

    def policy(x, t, params, xc):
        nu = x.reshape(count, roboat.STATE_DIM)[:, 3:]
        error = jnp.asarray(reference(x, t, params), x.dtype) - nu
        thrust, xc = tracker_update(tracker, xc, error)
        return thrust.reshape(count * roboat.INPUT_DIM), xc

    return FeedbackPolicy(policy=policy, name=name, init=init)
