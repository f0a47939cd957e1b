"""What a campaign needs of a scenario (``Scenario``), its grid of runs (``RunSpec``, ``grid``) and the one
runner every scenario shares (``make_runner``).

A scenario is built by a *factory* (normally its class) from JSON-valued keyword options; the same
factory and options rebuild it in any worker. For one (method, K), ``episode_fn`` returns the
controller and ``run(seed) -> record``, compiled once and reused for every seed; ``metrics(record)``
turns a record into the flat dict a results row holds; ``describe(method, K)`` is the settings that
ran, saved in every row.

A scenario whose methods were renamed declares the old names in ``legacy_methods`` ({legacy name:
method}, a class attribute; optional, ``legacy_methods(factory)`` reads it): results files written
before the rename are read, resumed and merged under the current names (``store.ResultsStore``).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple, Protocol

__all__ = ["Scenario", "ScenarioFactory", "RunSpec", "make_runner", "grid", "check_grid", "same_options",
           "option_defaults", "legacy_methods"]


class Scenario(Protocol):
    """The scenario contract."""

    name: str
    methods: tuple[str, ...]

    def uses_samples(self, method: str) -> bool:
        """Whether the method takes K (a switching controller does not: it runs once per seed)."""

    def check(self, method: str, num_samples: int | None) -> None:
        """Raise ValueError (one line: what to fix) if (method, K) cannot run. Cheap: nothing compiles."""

    def episode_fn(self, method: str, num_samples: int | None, record_plans: bool = False) -> tuple[Any, Callable]:
        """(controller or None, ``run(seed) -> record``)."""

    def metrics(self, record) -> dict:
        """The flat metrics of one run's record (JSON values)."""

    def describe(self, method: str, num_samples: int | None) -> dict:
        """The settings (method, K) runs with, built from the objects that run."""


ScenarioFactory = Callable[..., Scenario]


def legacy_methods(factory) -> dict[str, str]:
    """{legacy name: method} of a scenario factory or scenario (its ``legacy_methods``; {} without one)."""
    return dict(getattr(factory, "legacy_methods", None) or {})


class RunSpec(NamedTuple):
    scenario: str
    method: str
    K: int | None
    seed: int


def make_runner(scenario: Scenario, method: str, num_samples: int | None) -> Callable[[int], dict]:
    """``seed -> metrics`` of (method, K): ``episode_fn`` compiled once, ``metrics`` of each record."""
    _, run = scenario.episode_fn(method, num_samples)
    return lambda seed: scenario.metrics(run(seed))


def grid(scenario: Scenario, methods: Sequence[str], samples: Sequence[int], seeds: Iterable[int]) -> list[RunSpec]:
    """Every (method, K, seed), grouped by (method, K); methods without samples run once per seed."""
    seeds = list(seeds)
    unknown = [m for m in methods if m not in scenario.methods]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown} for {scenario.name}; choose from {list(scenario.methods)}")
    specs = []
    for method in methods:
        ks = list(samples) if scenario.uses_samples(method) else [None]
        for k in ks:
            specs.extend(RunSpec(scenario.name, method, k, s) for s in seeds)
    return specs


def check_grid(scenario: Scenario, specs: Sequence[RunSpec]) -> None:
    """``scenario.check`` of every (method, K) in ``specs``: the first that cannot run raises ValueError."""
    for method, k in dict.fromkeys((s.method, s.K) for s in specs):
        scenario.check(method, k)


def _canonical(options: dict | None) -> dict:
    return json.loads(json.dumps(options or {}))


def option_defaults(factory: ScenarioFactory) -> dict:
    """The JSON-valued defaults of a dataclass factory's init fields ({} for other factories)."""
    defaults = {}
    if dataclasses.is_dataclass(factory):
        for f in dataclasses.fields(factory):
            if f.init and f.default is not dataclasses.MISSING:
                try:
                    defaults[f.name] = _canonical({"v": f.default})["v"]
                except TypeError:  # not a JSON value: never given in a header
                    pass
    return defaults


def same_options(factory: ScenarioFactory, held: dict | None, asked: dict | None) -> bool:
    """Whether two option dicts (as a results header holds them: JSON values) ask for the same
    settings. An option given at its default equals one left out, so a header written before an
    option existed ({}) matches that option at its default, and {"sampling": "knots"} does not."""
    held, asked = _canonical(held), _canonical(asked)
    if held == asked:
        return True
    defaults = option_defaults(factory)

    def explicit(options):
        return {k: v for k, v in options.items() if not (k in defaults and defaults[k] == v)}

    return explicit(held) == explicit(asked)
