"""The rotary-pendulum experiment of the paper (Sec. IV): swing-up and arm tracking on a QUBE-Servo 2.

Task: from hanging down (X0: theta = 0, alpha = pi) swing the pendulum up and bring the arm to
theta_r = THETA_REF = 1 rad. Running cost C_p = 100((theta - theta_r)^2 + wrap(alpha)^2) + theta_dot^2
+ 2 alpha_dot^2 (``models.qube.running_cost``); 50 Hz (DT = 0.02 s), episodes of ``num_steps`` = 250
steps (5 s); inputs in volts, clipped to +-V_MAX = 10 V. States x = [theta, alpha, theta_dot,
alpha_dot] (rad, rad/s).

Plant: every parameter of ``models.qube`` multiplied by (1 + gamma), gamma ~ N(0, PARAM_STD = 0.05)
(``qube.perturbed``). The controllers keep the nominal model.

Seeds: ``run(seed)`` uses ``jax.random.key(seed)``: fold_in 0 draws the plant (the same for every
method), fold_in 1 the controller's initial state (its sampling noise).

Methods (``describe()`` records what each ran with):
  biased:    Biased-MPPI: T = 50, Sigma_s = 0.5, lambda_0 = 0.1, eta in [2, 5], the paper's weighting,
             ancillary samples LQR, LQI and EBC (``ANCILLARY``; closed-loop policies in the rollout).
  mppi:      the same MPPI with Gaussian samples only (the paper's "MPPI" baseline; results files
             written before this name hold it as "classic": ``legacy_methods``).
  switching: the paper's switching controller EBC -> LQR -> LQI (``SWITCHING``; no sampling, no K).

Record: ``loop.Episode`` (states [N + 1, 4], controls [N, 1], fallback [N], ...; the switching run has
no controller fields). Metrics per run:
  total_cost:   sum_{t=0}^{N} C_p(x_t) over the plant states x_0..x_N (inf if the run diverged);
  total_effort: sum_{t=0}^{N-1} |u_t| (volts);
  swung_up:     |wrap(alpha)| < 0.1 rad over the whole last second (UPRIGHT_WINDOW = 50 steps);
  upright_time: seconds until |wrap(alpha)| < 0.2 rad for the rest of the episode (NaN unless that
                rest is at least the last second);
  final_theta_error: |theta - theta_r| at the end;  fallbacks: steps whose costs were all infinite.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.ancillary import qube as qube_ctrl
from biased_mppi.core import Controller
from biased_mppi.loop import Episode, run_episode
from biased_mppi.models import qube
from biased_mppi.numerics import wrap_angle
from biased_mppi.paper.scenarios.base import SingleAgentOptions, check_method, check_samples, planner_settings

__all__ = ["QubeScenario", "X0", "THETA_REF", "METRICS", "RATE_METRICS", "ANCILLARY", "SWITCHING"]

X0 = np.array([0.0, np.pi, 0.0, 0.0])
THETA_REF = 1.0
METRICS = ("total_cost", "total_effort", "upright_time", "final_theta_error")
RATE_METRICS = ("swung_up",)
PARAM_STD = 0.05
UPRIGHT_WINDOW = 50
# Biased-MPPI's ancillary controllers (built once per scenario; the count is known without building)
ANCILLARY = {"biased": (qube_ctrl.lqr, functools.partial(qube_ctrl.lqi, theta_ref=THETA_REF),
                        qube_ctrl.energy_swing_up)}
# the switching baseline's thresholds [rad, rad, rad/s] (``ancillary.qube.switching_mode``)
SWITCHING = {"alpha_catch": 0.2, "alpha_track": 0.05, "alpha_dot_track": 0.1}


def _cost(x, u, t, params):
    return qube.running_cost(x, u, t, params, theta_ref=THETA_REF)


@dataclasses.dataclass(frozen=True)
class QubeScenario(SingleAgentOptions):
    """The pendulum experiment as a campaign scenario (``experiments.contract.Scenario``); its planner
    options (T = 50, Sigma_s = 0.5, lambda_0 = 0.1) are ``SingleAgentOptions``', with eta in [2, 5]."""

    num_steps: int = 250
    eta_min: float = 2.0
    eta_max: float = 5.0
    name: str = "pendulum"
    methods: tuple[str, ...] = ("biased", "mppi", "switching")
    legacy_methods: ClassVar[dict[str, str]] = {"classic": "mppi"}

    # ------------------------------------------------------------------ recipes
    def uses_samples(self, method: str) -> bool:
        return method in ("biased", "mppi")

    def check(self, method: str, num_samples: int | None) -> None:
        """ValueError (one line) unless (method, K) can run; builds nothing. switching ignores K."""
        check_method(self.name, method, self.methods)
        if self.uses_samples(method):
            check_samples(self.name, method, num_samples, len(ANCILLARY.get(method, ())))

    @functools.cache
    def ancillary(self, method: str) -> tuple:
        """The method's ancillary controllers (``ANCILLARY``), built once."""
        return tuple(make() for make in ANCILLARY.get(method, ()))

    def controller(self, method: str, num_samples: int, **overrides) -> Controller:
        """A fresh controller of a sampling method (``overrides``: more ``MPPIConfig`` settings)."""
        if not self.uses_samples(method):
            raise ValueError(f"{method!r} is not a sampling method of {self.name}")
        cfg = self.mppi_config(num_samples, state_dim=4, control_dim=1, lower=-qube.V_MAX, upper=qube.V_MAX,
                               **overrides)
        return Controller(cfg, _nominal_dynamics, _cost, ancillary=self.ancillary(method))

    @functools.lru_cache(maxsize=8)
    def _controller(self, method: str, num_samples: int) -> Controller:
        """The controller that runs (and that ``describe`` reads), built once per (method, K)."""
        self.check(method, num_samples)
        return self.controller(method, num_samples)

    def describe(self, method: str, num_samples: int | None) -> dict:
        """The settings (method, K) runs with, read from its controller (or the switching rule's)."""
        d = {"num_steps": self.num_steps, "dt": qube.DT, "theta_ref": THETA_REF, "param_std": PARAM_STD,
             "x0": X0.tolist(), "v_max": qube.V_MAX}
        if self.uses_samples(method):
            d.update(planner_settings(self._controller(method, num_samples)))
        else:
            self.check(method, num_samples)
            d.update(controller="switching EBC->LQR->LQI", **SWITCHING)
        return d

    # ------------------------------------------------------------------ episodes
    def plant_params(self, seed: int):
        """The perturbed plant of one seed (the same for every method)."""
        return qube.perturbed(jax.random.fold_in(jax.random.key(seed), 0), std=PARAM_STD)

    def episode_fn(self, method: str, num_samples: int | None, record_plans: bool = False):
        """(controller or None, ``run(seed) -> Episode``) of one method, compiled once and reused for
        every seed. The switching controller's Episode has no controller fields (None) and no
        fallbacks; ``record_plans`` changes nothing here."""
        del record_plans
        self.check(method, num_samples)
        x0 = jnp.asarray(X0, jnp.float32)
        steps = self.num_steps
        if self.uses_samples(method):
            ctrl = self._controller(method, num_samples)

            def episode(seed_key):
                plant = qube.perturbed(jax.random.fold_in(seed_key, 0), std=PARAM_STD)
                state = ctrl.init(jax.random.fold_in(seed_key, 1))
                return run_episode(ctrl, state, x0, steps, plant=qube.dynamics, plant_params=plant)

            jitted = jax.jit(episode)
            return ctrl, lambda seed: jitted(jax.random.key(seed))
        policy = qube_ctrl.switching(theta_ref=THETA_REF, **SWITCHING)

        def switching_episode(seed_key):
            plant = qube.perturbed(jax.random.fold_in(seed_key, 0), std=PARAM_STD)

            def body(carry, t):
                x, ps = carry
                u, ps = policy.policy(x, t, None, ps)
                u = jnp.clip(u, -qube.V_MAX, qube.V_MAX)
                x_next = qube.dynamics(x, u, plant)
                return (x_next, ps), (x_next, u)

            _, (xs, us) = jax.lax.scan(body, (x0, policy.init(x0, None)), jnp.arange(steps))
            return Episode(states=jnp.concatenate([x0[None], xs]), controls=us, controller_states=None, eta=None,
                           temperature=None, fallback=jnp.zeros(steps, bool), shares=None, best_cost=None)

        jitted = jax.jit(switching_episode)
        return None, lambda seed: jitted(jax.random.key(seed))

    def metrics(self, record: Episode) -> dict:
        """The run's metrics (module docstring) from its Episode: plant states [N + 1, 4], inputs [N, 1]."""
        states, controls = np.asarray(record.states), np.asarray(record.controls)
        fallbacks = int(np.asarray(record.fallback).sum())
        cost = np.asarray(jax.vmap(lambda x: _cost(x, None, None, None))(jnp.asarray(states)), np.float64)
        alpha = np.abs(np.asarray(wrap_angle(jnp.asarray(states[:, 1]))))
        up = alpha < 0.2
        # first index from which the pendulum stays within 0.2 rad to the end
        stays = np.flip(np.cumprod(np.flip(up)))
        first = int(np.argmax(stays)) if stays.any() else len(up)
        # NaN unless it stays up for at least the final second (the swung_up window)
        upright_time = float(first * qube.DT) if len(up) - first >= UPRIGHT_WINDOW else math.nan
        finite = np.all(np.isfinite(states))
        return {
            "total_cost": float(cost.sum()) if finite else math.inf,
            "total_effort": float(np.abs(controls).sum()),
            "swung_up": bool(finite and (alpha[-UPRIGHT_WINDOW:] < 0.1).all()),
            "upright_time": upright_time,
            "final_theta_error": float(abs(states[-1, 0] - THETA_REF)),
            "fallbacks": fallbacks,
        }


def _nominal_dynamics(x, u, params):
    """The controllers' model: always the nominal parameters (params carries the cost's, unused)."""
    del params
    return qube.dynamics(x, u, qube.NOMINAL)
