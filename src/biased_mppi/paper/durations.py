"""How long a campaign will take, from the seconds its runs took when they were last measured.

The table ``data/run_seconds.json`` holds, per experiment, method and K, the median wall seconds of
one run (its episode, its metrics; compilation excluded), measured by ``benchmarks/run_seconds.py``
from campaigns on a reference machine, the seconds one (method, K) cell spends compiling, a worker's
start-up and each method's setup (neither is in a run's ``wall_s``), and the seconds rendering each
experiment's folder took; and ``probe_seconds``, what ``probe()`` measured there. On another machine
every one of them is scaled by ``probe() / probe_seconds``.

An estimate (``estimate``) adds, for every run still to do, its scaled seconds (linear in K between
the measured K of its experiment and method, proportional beyond them; proportional to ``num_steps``
where the table records the ``num_steps`` its runs had, episodes of a fixed length), divides by the
workers that run at once (at most the cores), and adds what no run's ``wall_s`` holds: a worker's
start-up (``start_seconds``: import, build the scenario) once, each pending method's setup
(``setup_seconds``: its controllers, e.g. the LQR designs, built the first time a worker meets the
method) once, the compilation of every pending (method, K) cell once (the workers start, set up and
compile side by side; a worker in the caller's own process has its imports done already, so its
start is over-counted by them), and the rendering (``render_seconds``: the figures, and one replayed
run per method at the largest K). The measured seconds already include what two workers sharing a 2-core
machine cost each other.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Iterable
from importlib import resources

__all__ = ["Estimate", "load_table", "probe", "run_seconds", "render_seconds", "steps_factor", "estimate",
           "pending_runs"]

TABLE = "run_seconds.json"


@functools.cache
def load_table() -> dict:
    """The shipped measurements (module docstring)."""
    return json.loads(resources.files("biased_mppi.paper").joinpath("data", TABLE).read_text())


@functools.cache
def probe(steps: int = 100) -> float:
    """Seconds of one closed-loop step of the crossing (both planners, Biased-IA-MPPI, K = 200), after
    compiling: the machine-speed probe the table is scaled by. Measured once per process (a compile and
    100 steps: seconds), so a second estimate in the same process is free."""
    from biased_mppi.paper.scenarios.crossing import CrossingScenario

    return CrossingScenario().step_seconds("biased", 200, steps=steps)[0]


def run_seconds(table: dict, experiment: str, method: str, k: int | None) -> float:
    """Measured seconds of one run of (experiment, method, K): linear in K between the measured K,
    proportional to K beyond the largest, the smallest's below it (module docstring). KeyError if the
    experiment or method was never measured."""
    cells = {int(key): float(v) for key, v in table["experiments"][experiment]["runs"][method].items()}
    ks = sorted(cells)
    if k is None or k <= ks[0] or ks[-1] == 0:  # K = 0: a method without samples (its runs do not depend on K)
        return cells[ks[0]]
    if k >= ks[-1]:
        return cells[ks[-1]] * k / ks[-1]
    hi = next(i for i, kk in enumerate(ks) if kk >= k)
    lo = hi - 1
    return cells[ks[lo]] + (cells[ks[hi]] - cells[ks[lo]]) * (k - ks[lo]) / (ks[hi] - ks[lo])


def render_seconds(table: dict, experiment: str, runs: list[tuple[str, int | None]], factor: float = 1.0) -> float:
    """Seconds rendering takes after ``runs``: the figures (``render_seconds`` measured at the table's
    ``render_k``, less the replayed runs in it) plus one replayed run per method at the largest K of
    ``runs`` (the reports re-simulate one run of every method there), ``factor`` times as long as the
    measured runs (``steps_factor``)."""
    entry = table["experiments"][experiment]
    methods = sorted({m for m, _ in runs})
    replay_k = entry.get("render_k")
    replayed = sum(run_seconds(table, experiment, m, replay_k) for m in methods) if replay_k is not None else 0.0
    figures = max(0.0, entry.get("render_seconds", 0.0) - replayed)
    top = max((k or 0) for _, k in runs) if runs else None
    return figures + factor * sum(run_seconds(table, experiment, m, top) for m in methods)


def pending_runs(specs, store) -> list[tuple[str, int | None]]:
    """(method, K) of every run of ``specs`` (``contract.RunSpec``) that ``store`` (a ``ResultsStore``) does
    not hold yet: what ``estimate`` is asked about, by a campaign command and by ``reproduce`` alike."""
    from biased_mppi.experiments.store import run_key

    return [(s.method, s.K) for s in specs if not store.done(run_key(s._asdict()))]


class Estimate(dict):
    """{experiment: seconds} with ``total`` and ``scale`` (this machine's probe over the table's)."""

    total: float = 0.0
    scale: float = 1.0


def steps_factor(table: dict, experiment: str, options: dict | None) -> float:
    """How much longer a run with scenario ``options`` takes than the measured runs: the ratio of
    ``num_steps`` where both the options and the table's entry give it, else 1."""
    measured = table["experiments"][experiment].get("options", {}).get("num_steps")
    asked = (options or {}).get("num_steps")
    return asked / measured if measured and asked else 1.0


def estimate(pending: dict[str, Iterable[tuple[str, int | None]]], workers: dict[str, int],
             scale: float | None = None, table: dict | None = None, render: bool = True,
             options: dict[str, dict] | None = None) -> Estimate:
    """Seconds to run ``pending`` ({experiment: [(method, K) of each run to do]}) with ``workers``
    ({experiment: worker processes}) and scenario ``options`` ({experiment: options}, default: those the
    table's runs had), scaled by ``scale`` (default: ``probe()`` against the table's). Experiments the
    table does not hold are left out of the total and reported as NaN."""
    table = table or load_table()
    if scale is None:
        scale = probe() / table["probe_seconds"]
    cores = os.cpu_count() or 1
    out = Estimate()
    out.scale = scale
    for name, runs in pending.items():
        runs = list(runs)
        entry = table["experiments"].get(name)
        if entry is None:
            out[name] = float("nan")
            continue
        if not runs:
            out[name] = 0.0
            continue
        parallel = max(1, min(workers.get(name, 1), cores, len(runs)))
        factor = steps_factor(table, name, (options or {}).get(name))
        seconds = sum(run_seconds(table, name, m, k) for m, k in runs) * factor / parallel
        # what the workers do side by side before their runs: start, build each method, compile each cell
        seconds += entry.get("start_seconds", 0.0)
        seconds += sum(entry.get("setup_seconds", {}).get(m, 0.0) for m in {m for m, _ in runs})
        seconds += entry.get("compile_seconds", 0.0) * len(set(runs))
        if render:
            seconds += render_seconds(table, name, runs, factor)
        out[name] = seconds * scale
    out.total = sum(v for v in out.values() if v == v)
    return out
