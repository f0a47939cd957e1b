"""Models ``f(x, u, params) -> x_next`` and the integrators that build them."""

from biased_mppi.models import gym_pendulum
from biased_mppi.models.integrators import euler, rk4

__all__ = ["gym_pendulum", "euler", "rk4"]
