"""Energy-based swing-up (Astrom & Furuta 2000) for the gym pendulum.

For Pendulum-v1, dE/dt = u * theta_dot exactly (E = 1/2 I theta_dot^2 + m g l/2 cos theta), so
u = sat(gain (E_top - E) sign(theta_dot)) drives the energy towards the upright value. At rest
(theta_dot = 0) the sign is taken as +1 so that the swing starts from the bottom.
"""

from __future__ import annotations

import jax.numpy as jnp

from biased_mppi.core.proposals import FeedbackPolicy
from biased_mppi.models import gym_pendulum as pend

__all__ = ["pendulum_energy_pumping"]


def pendulum_energy_pumping(gain: float = 2.0, name: str = "energy") -> FeedbackPolicy:
    """A closed-loop ancillary controller pumping the gym pendulum's energy to the upright level."""

    def policy(x, t, params):
        del t, params
        error = pend.upright_energy() - pend.energy(x)
        direction = jnp.where(x[1] >= 0.0, 1.0, -1.0)
        return jnp.clip(gain * error * direction, -pend.MAX_TORQUE, pend.MAX_TORQUE)[None]

    return FeedbackPolicy(policy=policy, name=name)
