"""Gym Pendulum-v1 swing-up from hanging down: the demo scenario.

Methods (same horizon, samples, covariance and bounds):
  classic: information-theoretic MPPI, classic weighting, fixed lambda = 1, no ancillary samples
           (the setting of the peer benchmark).
  biased:  Biased-MPPI with two closed-loop ancillary controllers, energy pumping (swing-up) and a
           discrete LQR at the top (``control.dlqr`` on the ``jax.jacfwd`` linearisation), and the
           paper's eta band [2, 5] for lambda.

Metric: an episode *swings up* when |wrap(theta)| < 0.1 rad during its whole last second. ``metrics``
reads episodes of our own closed loop (``loop.Episode``, the model as the plant); ``gym_metrics``
reads the arrays of episodes recorded against gymnasium's Pendulum-v1 (``envs.pendulum``), whose
total cost is gymnasium's own (minus the sum of its rewards).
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

__all__ = ["X0", "METHODS", "make_controller", "pendulum_lqr", "run_seeds", "SwingUpMetrics", "metrics",
           "gym_metrics", "UPRIGHT_TOLERANCE", "UPRIGHT_WINDOW"]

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


def _swing_up_metrics(theta, total_cost) -> SwingUpMetrics:
    """theta [S, N + 1] angles (not wrapped), total_cost [S]."""
    theta = np.asarray(theta)
    angle = np.abs(theta - 2.0 * np.pi * np.round(theta / (2.0 * np.pi)))  # |wrap(theta)|, in theta's dtype
    return SwingUpMetrics(
        total_cost=np.asarray(total_cost),
        final_angle=angle[:, -1],
        swung_up=(angle[:, -UPRIGHT_WINDOW:] < UPRIGHT_TOLERANCE).all(axis=1),
    )


def metrics(episodes: Episode) -> SwingUpMetrics:
    """Per-episode metrics of a batch of episodes (leading [S] axis); total cost: our model's running
    cost, charged on the state each input leads to."""
    per_step = jax.vmap(jax.vmap(model.running_cost))(episodes.states[:, 1:], episodes.controls)
    return _swing_up_metrics(episodes.states[:, :, 0], np.asarray(per_step).sum(axis=1))


def gym_metrics(states, rewards) -> SwingUpMetrics:
    """Per-episode metrics of Pendulum-v1 episodes: states [S, N + 1, 2] the env's true states, rewards
    [S, N] its rewards. Total cost = -sum of the rewards: gymnasium charges each step on the state *before*
    it, so this differs from ``metrics``' total by the first state's cost minus the last's."""
    return _swing_up_metrics(np.asarray(states)[:, :, 0], -np.asarray(rewards, np.float64).sum(axis=1))
