"""A fast deterministic scenario for campaign tests (no JAX): metrics depend only on (method, K, seed)."""

import time
from typing import NamedTuple

import numpy as np


class ToyRecord(NamedTuple):
    total_cost: float
    ok: bool


class ToyScenario:
    name = "toy"
    methods = ("good", "bad", "fixed")

    def __init__(self, delay: float = 0.0):
        self.delay = delay

    def uses_samples(self, method):
        return method != "fixed"

    def check(self, method, num_samples):
        if method not in self.methods:
            raise ValueError(f"toy: unknown method {method!r}; choose from {list(self.methods)}")
        if self.uses_samples(method) and (not isinstance(num_samples, int) or num_samples < 1):
            raise ValueError(f"toy: {method} needs K >= 1; got K = {num_samples!r}")

    def describe(self, method, num_samples):
        return {"delay": self.delay, "K": num_samples}

    def episode_fn(self, method, num_samples, record_plans=False):
        offset = {"good": 0.0, "bad": 5.0, "fixed": 3.0}[method]

        def run(seed):
            time.sleep(self.delay)
            rng = np.random.default_rng([seed, num_samples or 0, len(method)])
            return ToyRecord(total_cost=float(offset + rng.normal()), ok=bool(rng.random() > 0.2))

        return None, run

    def metrics(self, record):
        return {"total_cost": record.total_cost, "ok": record.ok}


def render(out, rows, scenario, replay=True, frames=None):
    """The toy experiment's report: one Markdown table of every row."""
    from pathlib import Path

    lines = ["# Toy", "", "| method | K | seed | total_cost |", "|---|---|---|---|"]
    lines += [f"| {r['method']} | {r['K']} | {r['seed']} | {r['total_cost']:.3f} |" for r in rows]
    (Path(out) / "table.md").write_text("\n".join(lines) + "\n")
    return {"table": Path(out) / "table.md"}


def compare(rows):
    """The toy's report beside its (absent) paper (``Experiment.report`` names this module)."""
    return f"{len(rows)} toy runs."


def toy_experiment(presets=None):
    """A registry entry for the toy scenario (register it with ``paper.registry.register``)."""
    from biased_mppi.paper.registry import Experiment, Option, Preset

    return Experiment(
        name="toy", title="A toy experiment", where="nowhere", paper_numbers="none",
        scenario=lambda: ToyScenario, methods={"good": "", "fixed": ""}, more_methods={"bad": ""},
        summary="The toy campaign.",
        options=(Option("delay", float, 0.0, "Seconds each run sleeps."),),
        presets=presets or {"tiny": Preset(2, (10,)), "quick": Preset(2, (10,)), "full": Preset(3, (10, 20))},
        report="toy_scenario", figures=())
