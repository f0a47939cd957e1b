"""Temperature (lambda) rules: how lambda changes from one control step to the next.

A rule is any object with the two methods of ``TemperatureRule`` (``update(temperature, eta) ->
temperature``, traced; ``validate()``), typically a frozen dataclass whose fields are its
hyperparameters, as an optax transformation's closure holds them. ``MPPIConfig(temperature_rule=...)``
accepts any such object. ``eta`` is the normaliser of the weights, sum_k exp(-(S_k - min S) / lambda),
in [1, K]: roughly the number of samples that carry weight. Built-ins: ``FixedTemperature``,
``EtaBand`` (the paper's; ``initial="auto"`` chooses the first lambda from the first step's costs:
eta increases with lambda, so a bisection on log lambda finds the lambda whose eta is the band's
geometric middle, ``temperature_for_eta``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar, Literal, Protocol, runtime_checkable

import jax
import jax.numpy as jnp

__all__ = ["FixedTemperature", "EtaBand", "TemperatureRule", "temperature_for_eta", "BISECTION_STEPS"]

BISECTION_STEPS = 32
"""Halvings of the log-lambda bracket in ``temperature_for_eta``: from EtaBand's default [1e-6, 1e6] to
~6e-9 in log lambda, below float32's resolution."""


@runtime_checkable
class TemperatureRule(Protocol):
    """What the controller needs from a temperature rule.

    ``update(temperature, eta) -> temperature``: lambda [] for the next step from this step's lambda []
    and eta [] (both traced scalars of the config's dtype); pure and traceable (``jnp.where``, not
    ``if``), called inside the jitted step only when the step produced valid weights.
    ``validate()``: raise ``ValueError`` with a fix if the hyperparameters are impossible (called when
    the config is built).

    Optional: a rule that clips lambda to a range exposes it as ``min_temperature`` and
    ``max_temperature``; the config then refuses an initial temperature outside it. A rule whose
    ``initial`` is ``"auto"`` chooses the first step's lambda itself: the controller calls its
    ``initial_temperature(temperature, costs) -> temperature`` (traced; costs [K], NaN already +inf)
    at step 0 only (``state.step == 0``), and that step's weights use the result. A rule that moves
    lambda to hold eta at a target says so with ``steers_eta = True`` (absent: False); the classic
    weighting warns against such rules (``core.weighting``).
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

    ``initial``: ``"given"`` (default, the paper's) starts from the config's lambda_0; ``"auto"`` replaces
    it at the first step by the lambda whose eta on that step's costs is sqrt(eta_min eta_max), inside the
    band (``temperature_for_eta``), so eta starts in the band whatever the costs' scale. Where no lambda in
    [min_temperature, max_temperature] reaches the band (fewer than eta_min finite samples, or more than
    eta_max tied at the minimum), lambda_0 is kept.
    """

    eta_min: float = 2.0
    eta_max: float = 5.0
    decrease: float = 0.9
    increase: float = 1.2
    min_temperature: float = 1e-6
    max_temperature: float = 1e6
    initial: Literal["given", "auto"] = "given"
    steers_eta: ClassVar[bool] = True

    def validate(self) -> None:
        if self.initial not in ("given", "auto"):
            raise ValueError(f"EtaBand.initial must be 'given' (start from the config's temperature) or 'auto' "
                             f"(choose it from the first step's costs), got {self.initial!r}")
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

    def initial_temperature(self, temperature, costs):
        """The first step's lambda [] for its costs [K] (``initial="auto"``; the class docstring)."""
        low, high = self.min_temperature, self.max_temperature
        calibrated = temperature_for_eta(costs, math.sqrt(self.eta_min * self.eta_max), low, high)
        reachable = ((_eta(costs, jnp.asarray(high, costs.dtype)) >= self.eta_min)
                     & (_eta(costs, jnp.asarray(low, costs.dtype)) <= self.eta_max))
        return jnp.where(reachable, calibrated, temperature).astype(jnp.result_type(temperature))


def _eta(costs, temperature):
    """eta = sum_k exp(-(S_k - min S) / lambda) over the finite costs [K] (NaN if none is finite)."""
    finite = jnp.isfinite(costs)
    best = jnp.min(jnp.where(finite, costs, jnp.inf))
    return jnp.sum(jnp.where(finite, jnp.exp(-(jnp.where(finite, costs, best) - best) / temperature), 0.0))


def temperature_for_eta(costs, target, low, high, steps: int = BISECTION_STEPS):
    """The lambda [] in [low, high] at which eta(lambda) = sum_k exp(-(S_k - min S) / lambda) over the finite
    costs [K] equals ``target`` (the end of the range nearest to it where none does). eta increases with
    lambda, from the number of samples tied at the minimum to the number of finite ones, so ``steps``
    halvings of [log low, log high] find it. Pure and traceable; the result has the costs' dtype."""
    dtype = jnp.result_type(costs)
    bracket = (jnp.log(jnp.asarray(low, dtype)), jnp.log(jnp.asarray(high, dtype)))

    def halve(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        above = _eta(costs, jnp.exp(mid)) > target
        return jnp.where(above, lo, mid), jnp.where(above, mid, hi)

    lo, hi = jax.lax.fori_loop(0, steps, halve, bracket)
    return jnp.exp(0.5 * (lo + hi))
