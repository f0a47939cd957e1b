"""Temperature (lambda) rules: how lambda changes from one control step to the next.

A rule is any object with the two methods of ``TemperatureRule`` (``update(temperature, eta) ->
temperature``, traced; ``validate()``), typically a frozen dataclass whose fields are its
hyperparameters, as an optax transformation's closure holds them. ``MPPIConfig(temperature_rule=...)``
accepts any such object. ``eta`` is the normaliser of the weights, sum_k exp(-(S_k - min S) / lambda),
in [1, K]: roughly the number of samples that carry weight. Built-ins: ``FixedTemperature``,
``EtaBand`` (the paper's).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Protocol, runtime_checkable

import jax.numpy as jnp

__all__ = ["FixedTemperature", "EtaBand", "TemperatureRule"]


@runtime_checkable
class TemperatureRule(Protocol):
    """What the controller needs from a temperature rule.

    ``update(temperature, eta) -> temperature``: lambda [] for the next step from this step's lambda []
    and eta [] (both traced scalars of the config's dtype); pure and traceable (``jnp.where``, not
    ``if``), called inside the jitted step only when the step produced valid weights.
    ``validate()``: raise ``ValueError`` with a fix if the hyperparameters are impossible (called when
    the config is built).

    Optional: a rule that clips lambda to a range exposes it as ``min_temperature`` and
    ``max_temperature``; the config then refuses an initial temperature outside it.
    """

    def update(self, temperature, eta): ...

    def validate(self) -> None: ...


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

