"""Closed loops against real gymnasium environments: our JAX controller plans with its model, the env is
the plant (``run_gym``); Pendulum-v1 (the demo's plant) and MountainCarContinuous-v0 (a JAX model, an
energy-pumping ancillary controller and the example's two controllers)."""

from biased_mppi.envs import mountain_car, pendulum
from biased_mppi.envs.closed_loop import (GymEpisode, check_action_space, run_gym, set_unwrapped_state,
                                          stack_episodes, unwrapped_state)

__all__ = ["GymEpisode", "run_gym", "check_action_space", "unwrapped_state", "set_unwrapped_state",
           "stack_episodes", "pendulum", "mountain_car"]
