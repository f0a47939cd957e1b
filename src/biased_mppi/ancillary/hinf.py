"""An H-infinity velocity-tracking controller for the Roboat, synthesised with python-control + slycot.

It turns a body-velocity reference nu_ref = [u, v, r] into thrusts [4]: the Braking and Go-to-Goal
ancillary controllers (and the learned one) of ``ancillary.vessels`` track their references with it,
and so do the dataset's vessels of ``predictors.training``.

Plant (the design model, ``velocity_plant``): the Roboat's velocity dynamics linearised at rest (the
Coriolis term is second order in the velocities and vanishes there):
  G(s):  nu_dot = -M^-1 D nu + M^-1 B f,   y = nu = [u, v, r],   3 outputs, 4 thrust inputs.

Mixed-sensitivity problem (``control.mixsyn``, i.e. ``augw`` + ``hinfsyn``; ``weights``), error
e = nu_ref - nu:
  minimise  || [W1 S ; W2 K S] ||_inf,   S = (I + G K)^-1,
  W1(s) = (s / MS + WB) / (s + WB * AS) * I3  with MS = 2 (peak |S| <= MS gamma),
          WB = 1 rad/s (closed-loop bandwidth), AS = 0.05 (|S(0)| <= AS gamma: a leaky integrator);
  W2 = 0.1 * I4  [1/N] (1 / W2 = 10 N: keeps |K S| and so the thrusts moderate).
The achieved norm is ``HinfTracker.gamma`` (1.36 with these weights); the synthesised controller has
order 6 (``HinfTracker.full_order``).

Reduction and discretisation (``synthesize``): the modes faster than 1e3 rad/s (one, an artefact of
the bi-proper problem) are residualised (``residualize``: singular perturbation, DC gain kept),
leaving order 5 (``HinfTracker.order``), then the controller is discretised with ``control.c2d``
(Tustin) at the 10 Hz control rate: Ad, Bd, Cd, Dd. The synthesis runs once per process and setting
(``functools.cache``).

In the rollout the controller is a stateful ``FeedbackPolicy`` (``velocity_tracking_policy``): its
state xc [A, 5] (one copy per vessel) starts at zero at every plan and advances with its own rollout
(``tracker_update``):
  f_k = Cd xc_k + Dd e_k,   xc_{k+1} = Ad xc_k + Bd e_k.

Rationale and measurements: docs/vessels.md.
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
