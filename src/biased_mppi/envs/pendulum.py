"""gymnasium's Pendulum-v1 as the plant of the demo's swing-up (``demos.gym_pendulum``).

The env's true state ``env.unwrapped.state`` is [theta, theta_dot], theta = 0 upright and not
wrapped, which is exactly our model's state (``models.gym_pendulum``); the action is the torque,
a Box [-2, 2] of shape (1,). Reset draws theta in [-pi, pi] and theta_dot in [-1, 1]; to swing up
from hanging down, ``run_seeds`` resets with the seed and then sets the state to the scenario's X0
(``env.unwrapped.state = [pi, 0]``), so every run starts from the same state and the seed only changes
the controller's noise.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium

from biased_mppi.demos.gym_pendulum import X0
from biased_mppi.envs.closed_loop import GymEpisode, run_gym, stack_episodes, unwrapped_state

__all__ = ["ENV_ID", "make_env", "run_seeds"]

ENV_ID = "Pendulum-v1"


def make_env(max_episode_steps: int | None = None) -> gymnasium.Env:
    """A fresh Pendulum-v1 (gymnasium's default wrappers; its time limit: ``max_episode_steps``, default
    200 steps = 10 s)."""
    return gymnasium.make(ENV_ID, max_episode_steps=max_episode_steps)


def run_seeds(controller, seeds: Sequence[int], num_steps: int, x0=X0) -> GymEpisode:
    """One Pendulum-v1 episode of ``num_steps`` steps per seed (a fresh env each, reset with the seed,
    then put in state x0 [2]), stacked: fields get a leading [S] axis."""
    episodes = []
    for seed in seeds:
        env = make_env(max_episode_steps=num_steps)
        try:
            episodes.append(run_gym(controller, env, num_steps, seed, unwrapped_state, initial_state=x0))
        finally:
            env.close()
    return stack_episodes(episodes)
