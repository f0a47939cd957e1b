"""The named sampling settings as one table (``PRESETS``: name -> ``SamplingPreset``), in the order they are
listed. Standard library only: help texts and reports read the descriptions without loading JAX;
``core.presets`` builds them (``sampling_preset``).

A preset is a one-line ``description`` and ``build(core) -> (sampler, plan_filter or None)``, given the
``biased_mppi.core`` package (so this table imports nothing of it). Adding a preset is one entry here and
its test; every help text, the thrown-box report and the ROS node's parameter list read it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from typing import Any

__all__ = ["SamplingPreset", "PRESETS", "describe"]


@dataclasses.dataclass(frozen=True)
class SamplingPreset:
    """One named sampling setting: ``description`` (one line, no final period) and ``build(core) ->
    (sampler, plan_filter or None)``, called with the ``biased_mppi.core`` package."""

    description: str
    build: Callable[[Any], tuple[Any, Any]]


PRESETS: dict[str, SamplingPreset] = {
    "white": SamplingPreset("white noise redrawn every step, no plan filter",
                            lambda core: (core.white(), None)),
    "knots": SamplingPreset("white noise at a knot every 5 steps, linearly interpolated, no plan filter",
                            lambda core: (core.knots(5), None)),
    "knots10": SamplingPreset("white noise at a knot every 10 steps (1 s for the vessels), linearly interpolated, "
                              "no plan filter", lambda core: (core.knots(10), None)),
    "halton": SamplingPreset("the authors' Halton-spline noise, computed once and reused at every step, no plan "
                             "filter", lambda core: (core.halton_spline(reuse=True), None)),
    "halton-sg": SamplingPreset("the authors' Halton-spline noise, computed once and reused at every step, and a "
                                "Savitzky-Golay filter on every new plan (their Jackal example's setting)",
                                lambda core: (core.halton_spline(reuse=True), core.SavitzkyGolay(9, 2))),
}


def describe(names: Iterable[str] | None = None) -> str:
    """"white (its description), ..., or halton-sg (its description)" for ``names`` (default: every preset,
    in table order), for help texts."""
    names = list(PRESETS if names is None else names)
    parts = [f"{name} ({PRESETS[name].description})" for name in names]
    return parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " or " + parts[-1]
