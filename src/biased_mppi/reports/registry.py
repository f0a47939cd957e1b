"""The paper's experiments, and how each implemented one runs, renders and compares with the paper.

``PAPER`` lists every experiment of the paper in its order, with what the paper reports.
``EXPERIMENTS`` holds the implemented ones: an ``Experiment`` names its scenario (the campaign's
registered name, the results header's ``experiment`` and the folder name are all the same), its
methods, the grid of each preset (``tiny`` for the tests, ``quick``, ``full`` = the paper's size), a
``render(out, rows, options, replay, **render_options)`` adapter around its ``reports`` module and a
``compare(rows)`` that puts our numbers beside the paper's. Adding an experiment is one entry here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["PaperExperiment", "Preset", "Experiment", "PAPER", "EXPERIMENTS", "PRESETS", "not_implemented"]

PRESETS = ("tiny", "quick", "full")


@dataclasses.dataclass(frozen=True)
class PaperExperiment:
    name: str
    title: str
    where: str  # section, table, figure of the paper
    paper_numbers: str  # Markdown: what the paper reports


@dataclasses.dataclass(frozen=True)
class Preset:
    """One grid: ``runs`` seeds (0..runs-1) per method and K; scenario options; render options."""

    runs: int
    samples: tuple[int, ...]
    options: dict = dataclasses.field(default_factory=dict)
    render: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Experiment:
    name: str
    methods: tuple[str, ...]
    presets: dict[str, Preset]
    render: Callable[..., dict[str, Path]]
    compare: Callable[[list[dict]], str]
    figures: tuple[tuple[str, str], ...]  # (file name, caption), in report order
    missing_figures: dict[str, str] = dataclasses.field(default_factory=dict)  # why a figure can be absent
    local_jobs: int | None = None  # cap on local worker processes (None: all asked for)


PAPER = (
    PaperExperiment(
        "pendulum", "Rotary inverted pendulum (QUBE-Servo 2): swing-up and tracking", "Sec. IV, Figs. 5-6",
        "Biased-MPPI has a lower total cost than both classic MPPI and the switching controller for every K "
        "(50 runs per K; K = 50, 100, 200, 500, 1000; box plots of total cost and effort).",
    ),
    PaperExperiment(
        "crossing", "Two vessels crossing (Biased-IA-MPPI vs IA-MPPI)", "Sec. V-A, Table I",
        "50 runs per K (K = 50, 200, 500, 1000, 2000): Biased-IA-MPPI 0 collisions and 0 runs with rule "
        "violations at every K; IA-MPPI 4-10 collisions and 4-15 runs with violations; Biased travels less "
        "distance (17.3-19.1 m vs 18.7-21.9 m) with a lower variance of the arrival time.",
    ),
    PaperExperiment(
        "canal", "Four vessels in an urban canal (Herengracht)", "Sec. V-B, Table II",
        "50 runs per K: Biased 40/46/49/50/49 successes at K = 50/200/500/1000/2000 vs 34/43/47/45/47 for "
        "IA-MPPI; Biased has 10 deadlocks at K = 50 (conservative) and 0-3 collisions vs 3-16.",
    ),
    PaperExperiment(
        "thrown-box", "Thrown box (Jackal, unicycle model), simulated", "Sec. VI, Fig. 8",
        "10 runs on the real robot at K = 300: classic MPPI collided with the box in 6/10, Biased-MPPI in 0/10.",
    ),
)


# ---------------------------------------------------------------------- pendulum
def _render_pendulum(out, rows, options, replay=True, **_):
    from biased_mppi.reports.pendulum import render
    from biased_mppi.scenarios.qube import QubeScenario

    return render(out, rows, QubeScenario(**options), replay=replay)


def _median(rows, method, k, metric):
    v = np.asarray([r[metric] for r in rows if r["method"] == method and r["K"] == k], float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


def _compare_pendulum(rows):
    ks = sorted({r["K"] for r in rows if r["K"] is not None and r["method"] == "biased"})
    has = {r["method"] for r in rows}
    lines = ["| K | biased | classic | switching | biased lowest (paper: yes) |", "|---|---|---|---|---|"]
    held = []
    for k in ks:
        b, c = _median(rows, "biased", k, "total_cost"), _median(rows, "classic", k, "total_cost")
        s = _median(rows, "switching", None, "total_cost")
        others = [x for m, x in (("classic", c), ("switching", s)) if m in has]
        lowest = bool(others) and all(b < x for x in others if not math.isnan(x))
        held.append(lowest)
        cell = lambda x: "-" if math.isnan(x) else f"{x:.0f}"  # noqa: E731
        lines.append(f"| {k} | {cell(b)} | {cell(c)} | {cell(s)} | {'yes' if lowest else 'no'} |")
    verdict = (f"Ours: Biased-MPPI has the lowest median total cost at {sum(held)} of {len(held)} K values."
               if held else "Ours: no Biased-MPPI runs.")
    return "Median total cost per method and K:\n\n" + "\n".join(lines) + "\n\n" + verdict


# ---------------------------------------------------------------------- thrown box
# The sampling both methods use in a reproduction (ThrownBoxScenario.sampling; docs/thrown-box.md says why
# white). The same as the thrown-box command's --sampling default (cli.THROWN_BOX_SAMPLING).
THROWN_BOX_SAMPLING = "white"


def _render_thrown_box(out, rows, options, replay=True, frames=60, **_):
    from biased_mppi.reports.thrown_box import render
    from biased_mppi.scenarios.thrown_box import ThrownBoxScenario

    return render(out, rows, ThrownBoxScenario(**options), replay_runs=replay, frames=frames)


def _compare_thrown_box(rows):
    from biased_mppi.reports.thrown_box import sampling_of

    parts = []
    for k in sorted({r["K"] for r in rows}):
        cells = []
        for m, paper in (("classic", "6/10"), ("biased", "0/10")):
            g = [r for r in rows if r["method"] == m and r["K"] == k]
            if g:
                cells.append(f"{m} {sum(bool(r['collision']) for r in g)}/{len(g)} (paper {paper})")
        parts.append(f"K = {k}: collisions " + ", ".join(cells))
    return f"Ours (sampling {', '.join(sorted(sampling_of(rows)))}): " + "; ".join(parts) + "."


# ---------------------------------------------------------------------- crossing
def _render_crossing(out, rows, options, replay=True, frames=50, **_):
    from biased_mppi.reports.crossing import render
    from biased_mppi.scenarios.crossing import CrossingScenario

    return render(out, rows, CrossingScenario(**options), replay_runs=replay, frames=frames)


def _compare_crossing(rows):
    from biased_mppi.reports.crossing import PAPER_TABLE_I

    lines = ["| K | collisions: biased | classic | paper (of 50): biased, classic | rule violations: biased | classic "
             "| paper (of 50): biased, classic |", "|---|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in rows}):
        cells = []
        for i, metric in enumerate(("collision", "rule_violation")):
            for m in ("biased", "classic"):
                g = [r for r in rows if r["method"] == m and r["K"] == k]
                cells.append(f"{sum(bool(r[metric]) for r in g)}/{len(g)}" if g else "-")
            paper = PAPER_TABLE_I.get(k)
            cells.append(f"{paper['biased'][i]}, {paper['classic'][i]}" if paper else "-")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    return "Ours beside the paper's Table I (time and distance are in our table below):\n\n" + "\n".join(lines)


# ---------------------------------------------------------------------- canal
def _render_canal(out, rows, options, replay=True, frames=60, **_):
    from biased_mppi.reports.canal import render
    from biased_mppi.scenarios.canal import CanalScenario

    return render(out, rows, CanalScenario(**options), replay_runs=replay, frames=frames)


def _compare_canal(rows):
    from biased_mppi.reports.canal import COLUMNS, PAPER_TABLE_II

    lines = ["| K | method | successes | deadlocks | collisions | runs with rule violations "
             "| paper (of 50): S, D, C, V |", "|---|---|---|---|---|---|---|"]
    for k in sorted({r["K"] for r in rows}):
        for m in ("classic", "biased"):
            g = [r for r in rows if r["method"] == m and r["K"] == k]
            if not g:
                continue
            cells = [f"{sum(bool(r[c]) for r in g)}/{len(g)}" for c in COLUMNS]
            paper = PAPER_TABLE_II.get(k, {}).get(m)
            lines.append(f"| {k} | {m} | " + " | ".join(cells) + f" | {', '.join(map(str, paper)) if paper else '-'} |")
    return "Ours beside the paper's Table II (travel distance and time are in our table below):\n\n" + "\n".join(lines)


EXPERIMENTS: dict[str, Experiment] = {
    "pendulum": Experiment(
        name="pendulum", methods=("biased", "classic", "switching"),
        presets={
            "tiny": Preset(1, (16,), {"num_steps": 30}),
            "quick": Preset(20, (50, 200, 1000), {"num_steps": 250}),
            "full": Preset(50, (50, 100, 200, 500, 1000), {"num_steps": 250}),
        },
        render=_render_pendulum, compare=_compare_pendulum,
        figures=(("boxplots.png", "Total cost and total effort per method and K (the paper's Fig. 5)."),
                 ("influence.png", "One Biased-MPPI episode: samples, plan and the most influential ancillary "
                                   "controller at three instants (the paper's Fig. 6).")),
    ),
    "crossing": Experiment(
        name="crossing", methods=("biased", "classic"),
        presets={
            "tiny": Preset(1, (16,), {"num_steps": 50}, {"frames": 4}),
            "quick": Preset(10, (50, 200, 500), {}, {"frames": 40}),
            "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 50}),
        },
        render=_render_crossing, compare=_compare_crossing,
        figures=(("crossing.png", "One seed with both methods at the largest K: three instants each (the paper's "
                                  "crossing figure)."),
                 ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
                 ("run_classic.gif", "IA-MPPI, the same seed.")),
    ),
    "canal": Experiment(
        name="canal", methods=("biased", "classic"),
        presets={
            "tiny": Preset(1, (16,), {"num_steps": 50, "horizon": 20}, {"frames": 4}),
            "quick": Preset(4, (50,), {}, {"frames": 40}),
            "full": Preset(50, (50, 200, 500, 1000, 2000), {}, {"frames": 60}),
        },
        render=_render_canal, compare=_compare_canal,
        missing_figures={"boxplots.png": "no seed succeeded with both methods at the same K"},
        figures=(("boxplots.png", "Travel distance per vessel and time until all arrived, over the runs that "
                                  "succeeded with both methods (the paper's travel figure)."),
                 ("canal.png", "The stand-in map with one seed's trajectories, both methods at the largest K."),
                 ("run_biased.gif", "Biased-IA-MPPI, the replayed run."),
                 ("run_classic.gif", "IA-MPPI, the same seed.")),
    ),
    "thrown-box": Experiment(
        name="thrown-box", methods=("biased", "classic"),
        presets={
            "tiny": Preset(1, (16,), {"num_steps": 40, "sampling": THROWN_BOX_SAMPLING}, {"frames": 4}),
            "quick": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 40}),
            "full": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 60}),
        },
        render=_render_thrown_box, compare=_compare_thrown_box, local_jobs=1,
        figures=(("fig8.png", "Top 50 sampled trajectories when the box lands, per method (the paper's Fig. 8)."),
                 ("run_biased.gif", "Biased-MPPI, the replayed run."),
                 ("run_classic.gif", "Classic MPPI, the same throw.")),
    ),
}


def not_implemented() -> list[PaperExperiment]:
    """The paper's experiments without an entry in ``EXPERIMENTS``."""
    return [p for p in PAPER if p.name not in EXPERIMENTS]
