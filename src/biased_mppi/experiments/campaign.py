"""Campaigns: a grid of scenario x method x K x seed, run in parallel, resumable.

A *scenario* object (see ``Scenario``) knows its methods and builds, for one (method, K), a runner
``seed -> metrics`` that compiles once and is reused for every seed. Workers are separate processes
(``spawn``: JAX is not fork-safe) or Ray actors (``executors``), each single-threaded for XLA; they
cache their runners, and runs are submitted grouped by (method, K) so that each worker compiles each
group at most once.

Only the parent writes results: every finished run is appended to the ``ResultsStore`` at once,
so Ctrl-C, a kill or a crash loses at most the runs in flight; re-running the same command skips the
finished ones.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import resource
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple, Protocol

from biased_mppi.experiments.store import ResultsStore, run_key

__all__ = ["Scenario", "RunSpec", "grid", "run_campaign", "resolve_scenario", "same_options", "SCENARIOS",
           "CampaignInterrupted"]

SCENARIOS = {
    "pendulum": "biased_mppi.scenarios.qube:QubeScenario",
    "thrown-box": "biased_mppi.scenarios.thrown_box:ThrownBoxScenario",
    "crossing": "biased_mppi.scenarios.crossing:CrossingScenario",
    "canal": "biased_mppi.scenarios.canal:CanalScenario",
}


class Scenario(Protocol):
    """What a campaign needs of a scenario."""

    name: str
    methods: tuple[str, ...]

    def uses_samples(self, method: str) -> bool: ...

    def make_runner(self, method: str, num_samples: int | None) -> Callable[[int], dict]: ...

    def describe(self, method: str, num_samples: int | None) -> dict: ...


class RunSpec(NamedTuple):
    scenario: str
    method: str
    K: int | None
    seed: int


class CampaignInterrupted(RuntimeError):
    """Raised after Ctrl-C once the finished runs are safely on disk."""


def resolve_scenario(name: str, options: dict | None = None) -> Scenario:
    """A scenario by registered name (``SCENARIOS``) or ``"module:factory"``."""
    target = SCENARIOS.get(name, name)
    if ":" not in target:
        raise ValueError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}")
    module, attr = target.split(":", 1)
    return getattr(importlib.import_module(module), attr)(**(options or {}))


def same_options(name: str, held: dict | None, asked: dict | None) -> bool:
    """Whether two option dicts of scenario ``name`` (as a results header holds them: JSON values) ask for
    the same settings. An option given at its default equals one left out, so a header written before an
    option existed ({}) matches that option at its default, and {"sampling": "knots"} does not."""
    def canonical(options):
        return json.loads(json.dumps(options or {}))

    held, asked = canonical(held), canonical(asked)
    target = SCENARIOS.get(name, name)
    if held == asked or ":" not in target:
        return held == asked
    module, attr = target.split(":", 1)
    factory = getattr(importlib.import_module(module), attr)
    defaults = {}
    if dataclasses.is_dataclass(factory):
        for f in dataclasses.fields(factory):
            if f.init and f.default is not dataclasses.MISSING:
                try:
                    defaults[f.name] = canonical({"v": f.default})["v"]
                except TypeError:  # not a JSON value: never given in a header
                    pass

    def explicit(options):
        return {k: v for k, v in options.items() if not (k in defaults and defaults[k] == v)}

    return explicit(held) == explicit(asked)


def grid(scenario: Scenario, methods: Sequence[str], samples: Sequence[int], seeds: Iterable[int]) -> list[RunSpec]:
    """Every (method, K, seed); methods without samples (e.g. a switching controller) run once per seed."""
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


# ---------------------------------------------------------------------- worker side
_WORKER: dict[str, Any] = {}


def _init_worker(scenario_name: str, options: dict) -> None:
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    _WORKER["scenario"] = resolve_scenario(scenario_name, options)
    _WORKER["runners"] = {}


def _run_one(spec: RunSpec) -> dict:
    scenario = _WORKER["scenario"]
    runners = _WORKER["runners"]
    group = (spec.method, spec.K)
    if group not in runners:
        runners.clear()  # one compiled group at a time keeps memory bounded
        runners[group] = scenario.make_runner(spec.method, spec.K)
    t0 = time.perf_counter()
    metrics = runners[group](spec.seed)
    from biased_mppi import __version__

    return {
        **spec._asdict(),
        **metrics,
        "config": scenario.describe(spec.method, spec.K),
        "version": __version__,
        "wall_s": round(time.perf_counter() - t0, 4),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }


# ---------------------------------------------------------------------- parent side
def run_campaign(
    scenario_name: str,
    options: dict,
    specs: Sequence[RunSpec],
    store: ResultsStore,
    jobs: int = 1,
    on_row: Callable[[dict, int, int], None] | None = None,
    executor: Any = None,
) -> list[dict]:
    """Run every spec not yet in ``store``; returns the rows written now.

    jobs: worker processes of the default local executor (1 runs in this process). executor: an
    ``executors.Executor`` (e.g. ``RayExecutor``) instead; the caller closes it. on_row(row, done,
    total) is called after each row is on disk (the CLI's progress bar).
    """
    pending = [s for s in specs if not store.done(run_key(s._asdict()))]
    written: list[dict] = []
    total = len(pending)
    if not pending:
        return written
    if executor is None:
        from biased_mppi.experiments.executors import LocalExecutor

        executor = LocalExecutor(jobs)
    rows = executor.rows(scenario_name, options, pending)
    try:
        for row in rows:
            store.append(row)
            written.append(row)
            if on_row:
                on_row(row, len(written), total)
    except KeyboardInterrupt:
        rows.close()  # stops the workers; the finished runs are on disk
        raise CampaignInterrupted(f"interrupted after {len(written)} of {total} runs") from None
    finally:
        rows.close()
    return written
