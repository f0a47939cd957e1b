"""Gym Pendulum-v1 swing-up from hanging down: the demo scenario.

Methods (same horizon, samples, covariance and bounds):
  classic: information-theoretic MPPI, classic weighting, fixed lambda = 1, no ancillary samples
           (the setting of the peer benchmark).
  biased:  Biased-MPPI with two closed-loop ancillary controllers, energy pumping (swing-up) and a
           discrete LQR at the top (``control.dlqr`` on the ``jax.jacfwd`` linearisation), and the
           paper's eta band [2, 5] for lambda.

Metric: an episode *swings up* when |wrap(theta)| < 0.1 rad during its whole last second.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.ancillary import dlqr_gain, linearize, lqr_policy, pendulum_energy_pumping
from biased_mppi.core import Controller, EtaBand, FixedTemperature, MPPIConfig
from biased_mppi.loop import Episode, run_episode
from biased_mppi.models import gym_pendulum as model
from biased_mppi.numerics import wrap_angle

__all__ = ["X0", "METHODS", "make_controller", "pendulum_lqr", "run_seeds", "SwingUpMetrics", "metrics",
           "UPRIGHT_TOLERANCE"]

X0 = np.array([np.pi, 0.0])
METHODS = ("classic", "biased")
UPRIGHT_TOLERANCE = 0.1  # rad
UPRIGHT_WINDOW = 20  # steps (1 s)


@functools.cache
def pendulum_lqr():
    """Discrete LQR at the upright equilibrium, Q = diag(1, 0.1), R = 0.01."""
    a, b = linearize(model.dynamics, [0.0, 0.0], [0.0])
    gain = dlqr_gain(a, b, [1.0, 0.1], [0.01])
    return lqr_policy(gain, [0.0, 0.0], [0.0], angle_indices=(0,), name="lqr")


def make_controller(method: str, num_samples: int, horizon: int = 30, **overrides) -> Controller:
    """The controller of one method (``METHODS``) with K = num_samples and T = horizon."""
    base = dict(horizon=horizon, num_samples=num_samples, state_dim=2, control_dim=1, noise_cov=1.0,
                lower=-model.MAX_TORQUE, upper=model.MAX_TORQUE, temperature=1.0)
    if method == "classic":
        cfg = MPPIConfig(**{**base, "weighting": "classic", "temperature_rule": FixedTemperature(), **overrides})
        return Controller(cfg, model.dynamics, model.running_cost)
    if method == "biased":
        cfg = MPPIConfig(**{**base, "temperature_rule": EtaBand(2.0, 5.0), **overrides})
        return Controller(cfg, model.dynamics, model.running_cost,
                          ancillary=(pendulum_energy_pumping(), pendulum_lqr()))
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")


def run_seeds(controller: Controller, seeds, num_steps: int) -> Episode:
    """Closed-loop episodes from X0, one per seed (batched with vmap): fields get a leading [S] axis."""
    keys = jnp.stack([jax.random.key(int(s)) for s in seeds])
    x0 = jnp.asarray(X0, jnp.float32)
    episodes = jax.jit(jax.vmap(lambda k: run_episode(controller, controller.init(k), x0, num_steps)))
    return episodes(keys)


class SwingUpMetrics(NamedTuple):
    total_cost: np.ndarray  # [S] sum of gym costs over the episode
    final_angle: np.ndarray  # [S] |wrap(theta)| at the end
    swung_up: np.ndarray  # [S] bool


def metrics(episodes: Episode) -> SwingUpMetrics:
    """Per-episode metrics of a batch of episodes (leading [S] axis)."""
    per_step = jax.vmap(jax.vmap(model.running_cost))(episodes.states[:, 1:], episodes.controls)
    angle = np.abs(np.asarray(wrap_angle(episodes.states[:, :, 0])))
    return SwingUpMetrics(
        total_cost=np.asarray(per_step).sum(axis=1),
        final_angle=angle[:, -1],
        swung_up=(angle[:, -UPRIGHT_WINDOW:] < UPRIGHT_TOLERANCE).all(axis=1),
    )
