"""The rotary-pendulum experiment of the paper (Sec. IV): swing-up and arm tracking on a QUBE-Servo 2.

Task: from hanging down (theta = 0, alpha = pi) swing the pendulum up and bring the arm to
theta_r = 1 rad; running cost C_p = 100((theta - theta_r)^2 + wrap(alpha)^2) + theta_dot^2 + 2 alpha_dot^2;
50 Hz, episodes of 250 steps (5 s).

Model uncertainty (paper): every plant parameter is multiplied by (1 + gamma), gamma ~ N(0, 0.05) read
as a standard deviation, drawn from the run's seed, so all methods face the same plant for one seed.
The controllers keep the nominal model.

Methods:
  biased:    Biased-MPPI, T = 50, Sigma_s = 0.5, lambda_0 = 0.1, eta in [2, 5], ancillary samples
             LQR, LQI and EBC (closed-loop policies in the rollout).
  classic:   the same MPPI with Gaussian samples only: the paper's weighting (exp(-S/lambda)/eta)
             and eta band, no ancillary samples (the paper's "MPPI" baseline).
  switching: the paper's switching controller EBC -> LQR -> LQI (no sampling; K does not apply).

Metrics per run:
  total_cost:   sum_{t=0}^{250} C_p(x_t) (the paper's, states x_0..x_250 of the plant);
  total_effort: sum_{t=0}^{249} |u_t| (volts);
  swung_up:     |wrap(alpha)| < 0.1 rad over the whole last second (50 steps);
  upright_time: seconds until |wrap(alpha)| < 0.2 rad for the rest of the episode (NaN unless that
                rest is at least the last second);
  final_theta_error: |theta - theta_r| at the end;  fallbacks: steps whose costs were all infinite.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.ancillary import qube as qube_ctrl
from biased_mppi.core import Controller, EtaBand, MPPIConfig
from biased_mppi.loop import Episode, run_episode
from biased_mppi.models import qube
from biased_mppi.numerics import wrap_angle

__all__ = ["QubeScenario", "X0", "THETA_REF", "METRICS", "RATE_METRICS"]

X0 = np.array([0.0, np.pi, 0.0, 0.0])
THETA_REF = 1.0
METRICS = ("total_cost", "total_effort", "upright_time", "final_theta_error")
RATE_METRICS = ("swung_up",)
PARAM_STD = 0.05
UPRIGHT_WINDOW = 50


def _cost(x, u, t, params):
    return qube.running_cost(x, u, t, params, theta_ref=THETA_REF)


@dataclasses.dataclass(frozen=True)
class QubeScenario:
    """The pendulum experiment as a campaign scenario."""

    num_steps: int = 250
    horizon: int = 50
    noise_cov: float = 0.5
    eta_min: float = 2.0
    eta_max: float = 5.0
    temperature: float = 0.1
    name: str = "pendulum"
    methods: tuple[str, ...] = ("biased", "classic", "switching")

    # ------------------------------------------------------------------ recipes
    def uses_samples(self, method: str) -> bool:
        return method in ("biased", "classic")

    @functools.cache
    def ancillary(self):
        return (qube_ctrl.lqr(), qube_ctrl.lqi(theta_ref=THETA_REF), qube_ctrl.energy_swing_up())

    def controller(self, method: str, num_samples: int, **overrides) -> Controller:
        cfg = MPPIConfig(
            horizon=self.horizon, num_samples=num_samples, state_dim=4, control_dim=1,
            noise_cov=self.noise_cov, lower=-qube.V_MAX, upper=qube.V_MAX, temperature=self.temperature,
            temperature_rule=EtaBand(self.eta_min, self.eta_max), **overrides,
        )
        model = _nominal_dynamics
        if method == "biased":
            return Controller(cfg, model, _cost, ancillary=self.ancillary())
        if method == "classic":
            return Controller(cfg, model, _cost)
        raise ValueError(f"{method!r} is not a sampling method of {self.name}")

    def describe(self, method: str, num_samples: int | None) -> dict:
        d = {"num_steps": self.num_steps, "dt": qube.DT, "theta_ref": THETA_REF, "param_std": PARAM_STD,
             "x0": X0.tolist(), "v_max": qube.V_MAX}
        if self.uses_samples(method):
            d.update(horizon=self.horizon, K=num_samples, noise_cov=self.noise_cov, temperature0=self.temperature,
                     eta=[self.eta_min, self.eta_max], weighting="biased",
                     ancillary=[a.name for a in self.ancillary()] if method == "biased" else [])
        else:
            d.update(controller="switching EBC->LQR->LQI", alpha_catch=0.2, alpha_track=0.05, alpha_dot_track=0.1)
        return d

    # ------------------------------------------------------------------ episodes
    def plant_params(self, seed: int):
        """The perturbed plant of one seed (the same for every method)."""
        return qube.perturbed(jax.random.fold_in(jax.random.key(seed), 0), std=PARAM_STD)

    def episode_fn(self, method: str, num_samples: int | None):
        """A jitted ``seed_key -> (Episode-like arrays)`` for one method; compile once, call per seed."""
        x0 = jnp.asarray(X0, jnp.float32)
        steps = self.num_steps
        if self.uses_samples(method):
            ctrl = self.controller(method, num_samples)

            def run(seed_key):
                plant = qube.perturbed(jax.random.fold_in(seed_key, 0), std=PARAM_STD)
                state = ctrl.init(jax.random.fold_in(seed_key, 1))
                return run_episode(ctrl, state, x0, steps, plant=qube.dynamics, plant_params=plant)

            return ctrl, jax.jit(run)
        policy = qube_ctrl.switching(theta_ref=THETA_REF)

        def run_switching(seed_key):
            plant = qube.perturbed(jax.random.fold_in(seed_key, 0), std=PARAM_STD)

            def body(carry, t):
                x, ps = carry
                u, ps = policy.policy(x, t, None, ps)
                u = jnp.clip(u, -qube.V_MAX, qube.V_MAX)
                x_next = qube.dynamics(x, u, plant)
                return (x_next, ps), (x_next, u)

            _, (xs, us) = jax.lax.scan(body, (x0, policy.init(x0, None)), jnp.arange(steps))
            return jnp.concatenate([x0[None], xs]), us

        return None, jax.jit(run_switching)

    def make_runner(self, method: str, num_samples: int | None):
        _, fn = self.episode_fn(method, num_samples)

        def run(seed: int) -> dict:
            out = fn(jax.random.key(seed))
            if isinstance(out, Episode):
                states, controls = np.asarray(out.states), np.asarray(out.controls)
                fallbacks = int(np.asarray(out.fallback).sum())
            else:
                states, controls = (np.asarray(a) for a in out)
                fallbacks = 0
            return self.metrics(states, controls, fallbacks)

        return run

    def metrics(self, states: np.ndarray, controls: np.ndarray, fallbacks: int = 0) -> dict:
        """The run's metrics from plant states [N + 1, 4] and inputs [N, 1]."""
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
            "fallbacks": int(fallbacks),
        }


def _nominal_dynamics(x, u, params):
    """The controllers' model: always the nominal parameters (params carries the cost's, unused)."""
    del params
    return qube.dynamics(x, u, qube.NOMINAL)
