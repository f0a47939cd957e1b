"""An H-infinity velocity-tracking controller for the Roboat, synthesised with python-control + slycot.

It turns a body-velocity reference nu_ref = [u, v, r] into thrusts [4]: the Braking and Go-to-Goal
ancillary controllers (and the learned one) of ``ancillary.vessels`` track their references with it,
and so do the dataset's vessels of ``paper.predictor_training``.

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
state xc [A, 5] (one copy per vessel) is set at the start of every plan (``start_state``) and advances
with its own rollout (``tracker_update``):
  f_k = Cd xc_k + Dd e_k,   xc_{k+1} = Ad xc_k + Bd e_k.

Start of a plan (``start``, one of ``STARTS``), from the vessel's body velocity nu0 and the error
e0 = nu_ref(x0, 0) - nu0 of the plan's first step:
  "rest":    xc0 = 0 (the tracker starts as if the vessel were at rest: f_0 = Dd e0, near zero thrust
             for a vessel already sailing).
  "motion":  bumpless: xc0 is the state of a tracker that has been holding the vessel at nu0, so that
             its first output is the thrust that holds nu0 (the default).
The holding thrust solves the design plant's steady state, D nu0 = B f (the Coriolis term vanishes in
straight motion and is not in the design model); its least-norm solution f_hold = B^+ D nu0. The
tracker's steady states under a constant error e_s are xc = X e_s, X = (I - Ad)^-1 Bd [nk, 3]; the
start is the steady state whose output with the error e0 is f_hold, in the least-squares sense:
  Cd X e_s + Dd e0 = f_hold   =>   e_s = (Cd X)^+ (f_hold - Dd e0),
  xc0 = X e_s = Hnu nu0 + He e0,   Hnu = X (Cd X)^+ B^+ D,   He = -X (Cd X)^+ Dd.
Here the residual is zero: rank(Cd) = 3 and the ranges of Cd, Dd and B^+ are the same (thrust
patterns that move the hull), so f_0 = f_hold exactly; ``HinfTracker.Hnu`` and ``HinfTracker.He``
are computed once at synthesis, and the start is two matrix products in the rollout. From the
second step the error acts as in any step response: xc1 = xc0 + Bd (e0 - e_s).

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

__all__ = ["HinfTracker", "velocity_plant", "weights", "residualize", "synthesize", "tracker_update", "start_state",
           "check_start", "holding_gains", "velocity_tracking_policy", "STARTS", "MS", "WB", "AS", "W2"]

MS = 2.0  # high-frequency bound of |S| (1 / MS is W1's high-frequency gain)
WB = 1.0  # rad/s, bandwidth of W1
AS = 0.05  # low-frequency bound of |S| (leaky integral action)
W2 = 0.1  # 1/N, control weight
STARTS = ("motion", "rest")  # how a tracker starts a plan (module docstring); the first is the default


class HinfTracker(NamedTuple):
    """A synthesised velocity tracker.

    Ad [nk, nk], Bd [nk, 3], Cd [4, nk], Dd [4, 3]: the discrete controller, e [3] -> f [4];
    Hnu [nk, 3], He [nk, 3]: the bumpless start xc0 = Hnu nu0 + He e0 (module docstring);
    gamma: the achieved H-infinity norm of the weighted problem; continuous: the reduced continuous
    controller (python-control StateSpace); full_order: order before the reduction; dt: its period.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    Dd: np.ndarray
    Hnu: np.ndarray
    He: np.ndarray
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
    hold = holding_gains(*mats, plant)
    return HinfTracker(*mats, *hold, gamma=gamma, continuous=reduced, full_order=int(k.nstates), dt=float(dt))


def holding_gains(ad, bd, cd, dd, plant: control.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """(Hnu [nk, 3], He [nk, 3]) of the bumpless start xc0 = Hnu nu0 + He e0 (module docstring) for the
    discrete controller (ad, bd, cd, dd) and the design plant nu_dot = A nu + B' f (B' = M^-1 B, so the
    holding thrust B^+ D nu0 is B'^+ (-A) nu0)."""
    x = np.linalg.solve(np.eye(ad.shape[0]) - ad, bd)  # steady states per constant error
    to_state = x @ np.linalg.pinv(cd @ x)  # f - Dd e0 -> xc0
    hold = np.linalg.pinv(np.asarray(plant.B, np.float64)) @ -np.asarray(plant.A, np.float64)  # nu -> f_hold
    return to_state @ hold, -to_state @ dd


def tracker_update(tracker: HinfTracker, xc, error):
    """One controller step for A vessels: xc [A, nk], error [A, 3] -> (thrusts [A, 4], xc [A, nk])."""
    dtype = error.dtype
    ad, bd, cd, dd = (jnp.asarray(m, dtype) for m in (tracker.Ad, tracker.Bd, tracker.Cd, tracker.Dd))
    thrust = xc @ cd.T + error @ dd.T
    return thrust, xc @ ad.T + error @ bd.T


def start_state(tracker: HinfTracker, start: str, nu, error):
    """The tracker state [A, nk] at a plan's start (``start`` in ``STARTS``, module docstring) for A
    vessels with body velocities nu [A, 3] and first-step errors error [A, 3]."""
    if start == "rest":
        return jnp.zeros((*nu.shape[:-1], tracker.order), nu.dtype)
    hnu, he = (jnp.asarray(m, nu.dtype) for m in (tracker.Hnu, tracker.He))
    return nu @ hnu.T + error @ he.T


def check_start(start: str) -> str:
    """``start`` if it is one of ``STARTS`` (ValueError otherwise)."""
    if start not in STARTS:
        raise ValueError(f"a tracker's start must be one of {list(STARTS)}, got {start!r}")
    return start


def velocity_tracking_policy(reference: Callable, num_agents: int, name: str,
                             tracker: HinfTracker | None = None, start: str = STARTS[0]) -> FeedbackPolicy:
    """A stateful policy for A vessels: ``reference(x [A*6], t, params) -> nu_ref [A, 3]`` (body
    surge, sway, yaw rate), tracked by the H-infinity controller of every vessel, started at every plan
    as ``start`` says (``STARTS``: "motion", bumpless, or "rest"). Returns thrusts [A*4] (the controller
    clips them to the bounds)."""
    tracker = tracker or synthesize()
    count = int(num_agents)
    start = check_start(start)

    def init(x0, params):
        nu = x0.reshape(count, roboat.STATE_DIM)[:, 3:]
        error = jnp.asarray(reference(x0, jnp.zeros((), jnp.int32), params), x0.dtype) - nu
        return start_state(tracker, start, nu, error)

    def policy(x, t, params, xc):
        nu = x.reshape(count, roboat.STATE_DIM)[:, 3:]
        error = jnp.asarray(reference(x, t, params), x.dtype) - nu
        thrust, xc = tracker_update(tracker, xc, error)
        return thrust.reshape(count * roboat.INPUT_DIM), xc

    return FeedbackPolicy(policy=policy, name=name, init=init)
