"""gymnasium's MountainCarContinuous-v0: a JAX model of it, an energy-pumping ancillary controller, and
the two controllers of ``examples/mountain_car.py``.

State x = [position p, velocity v] (``env.unwrapped.state``), input u = [force], |u| <= 1; one step
(written from gymnasium's description of the env; the unit of time is one step):
  v' = clip(v + 0.0015 clip(u, -1, 1) - 0.0025 cos(3 p), -0.07, 0.07)
  p' = clip(p + v', -1.2, 0.6)
  v' = 0 if p' = -1.2 and v' < 0            (an inelastic wall on the left)
The episode terminates when p' >= 0.45 (the flag) with v' >= 0; the car starts at rest with p uniform
in [-0.6, -0.4]. The engine alone cannot climb the right hill: the car must swing back and forth.

Running cost (charged on the state u leads to): 1 per step spent short of the flag (the time to reach
it) plus gymnasium's action penalty 0.1 u^2. Within a horizon that ends short of the flag the cheapest
input is no input, so only a sample whose rollout reaches the flag tells the planner where to go. The
ancillary controller pumps energy: full force in the direction of the velocity (the engine's work
0.0015 u v per step is then the largest it can be), and from rest it reaches the flag in about 110
steps.
"""

from __future__ import annotations

import jax.numpy as jnp

from biased_mppi import numerics
from biased_mppi.core import Controller, EtaBand, FeedbackPolicy, FixedTemperature, MPPIConfig

__all__ = ["ENV_ID", "POWER", "MIN_POSITION", "MAX_POSITION", "MAX_SPEED", "MAX_FORCE", "GOAL_POSITION",
           "METHODS", "dynamics", "running_cost", "at_goal", "energy_pumping", "make_controller"]

ENV_ID = "MountainCarContinuous-v0"
POWER = 0.0015
GRAVITY = 0.0025
MIN_POSITION, MAX_POSITION = -1.2, 0.6
MAX_SPEED = 0.07
MAX_FORCE = 1.0
GOAL_POSITION = 0.45
METHODS = ("classic", "biased")


def dynamics(x, u, params=None):
    """x [2], u [1] -> x_next [2] (the force clipped to +-1 as gymnasium does)."""
    del params
    position, velocity = x[0], x[1]
    force = jnp.clip(u[0], -MAX_FORCE, MAX_FORCE)
    velocity = jnp.clip(velocity + POWER * force - GRAVITY * numerics.cos(3.0 * position), -MAX_SPEED, MAX_SPEED)
    position = jnp.clip(position + velocity, MIN_POSITION, MAX_POSITION)
    velocity = jnp.where((position <= MIN_POSITION) & (velocity < 0.0), 0.0, velocity)
    return jnp.stack([position, velocity])


def at_goal(x):
    """Whether state x [..., 2] is at the flag (gymnasium's termination: p >= 0.45 and v >= 0)."""
    return (x[..., 0] >= GOAL_POSITION) & (x[..., 1] >= 0.0)


def running_cost(x, u, t=None, params=None):
    """The cost of reaching x [2] with input u [1]: 1 short of the flag (0 at it), plus 0.1 u^2."""
    del t, params
    return jnp.where(at_goal(x), 0.0, 1.0) + 0.1 * u[0] ** 2


def energy_pumping(name: str = "pump") -> FeedbackPolicy:
    """An ancillary controller pushing with full force in the direction of the velocity (+1 at rest)."""

    def policy(x, t, params):
        del t, params
        return jnp.where(x[1] >= 0.0, MAX_FORCE, -MAX_FORCE)[None]

    return FeedbackPolicy(policy=policy, name=name)


def make_controller(method: str, num_samples: int, horizon: int = 100, **overrides) -> Controller:
    """The controller of one method (``METHODS``) with K = num_samples and T = horizon: "classic" is
    information-theoretic MPPI with a fixed lambda and no ancillary sample; "biased" is Biased-MPPI with
    the energy-pumping ancillary and lambda kept in the eta band [2, 5]."""
    base = dict(horizon=horizon, num_samples=num_samples, state_dim=2, control_dim=1, noise_cov=1.0,
                lower=-MAX_FORCE, upper=MAX_FORCE, temperature=1.0)
    if method == "classic":
        cfg = MPPIConfig(**{**base, "weighting": "classic", "temperature_rule": FixedTemperature(), **overrides})
        return Controller(cfg, dynamics, running_cost)
    if method == "biased":
        cfg = MPPIConfig(**{**base, "temperature_rule": EtaBand(2.0, 5.0), **overrides})
        return Controller(cfg, dynamics, running_cost, ancillary=(energy_pumping(),))
    raise ValueError(f"unknown method {method!r}; choose from {METHODS}")
