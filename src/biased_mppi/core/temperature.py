"""Temperature (lambda) rules: how lambda changes from one control step to the next.

A rule is a frozen dataclass with ``update(temperature, eta) -> temperature``; both arguments are
traced scalars, so the rule runs inside ``jit``. ``eta`` is the normaliser of the weights,
sum_k exp(-(S_k - min S) / lambda), in [1, K]: roughly the number of samples that carry weight.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

__all__ = ["FixedTemperature", "EtaBand", "TemperatureRule"]


@dataclasses.dataclass(frozen=True)
class FixedTemperature:
    """lambda never changes."""

    def update(self, temperature, eta):
        del eta
        return temperature

    def validate(self) -> None:
        pass


@dataclasses.dataclass(frozen=True)
class EtaBand:
    """The paper's autotuning (Sec. III-C): keep eta inside [eta_min, eta_max].

    lambda <- decrease * lambda if eta > eta_max, increase * lambda if eta < eta_min, else unchanged;
    then clipped to [min_temperature, max_temperature] so that it can never reach 0 or overflow.
    Paper values: decrease 0.9, increase 1.2; pendulum eta in [2, 5], vessels and unicycle [5, 10].
    """

    eta_min: float = 2.0
    eta_max: float = 5.0
    decrease: float = 0.9
    increase: float = 1.2
    min_temperature: float = 1e-6
    max_temperature: float = 1e6

    def validate(self) -> None:
        for name in ("eta_min", "eta_max", "decrease", "increase", "min_temperature", "max_temperature"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"EtaBand.{name} must be a finite positive number, got {v!r}")
        if self.eta_min < 1.0:
            raise ValueError(f"EtaBand.eta_min must be >= 1 (eta is at least 1), got {self.eta_min}")
        if self.eta_min > self.eta_max:
            raise ValueError(
                f"EtaBand: eta_min ({self.eta_min}) is larger than eta_max ({self.eta_max}); swap them"
            )
        if not self.decrease < 1.0 < self.increase:
            raise ValueError(
                f"EtaBand needs decrease < 1 < increase, got decrease={self.decrease}, increase={self.increase}"
            )
        if self.min_temperature > self.max_temperature:
            raise ValueError("EtaBand.min_temperature is larger than max_temperature")

    def update(self, temperature, eta):
        factor = jnp.where(eta > self.eta_max, self.decrease, jnp.where(eta < self.eta_min, self.increase, 1.0))
        return jnp.clip(temperature * factor, self.min_temperature, self.max_temperature)


TemperatureRule = FixedTemperature | EtaBand
