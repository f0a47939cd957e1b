"""The paper's experiments: one ``Experiment`` entry each, which drives the campaign commands, ``reproduce``
and ``report``.

An entry binds an experiment's name (the results header's ``experiment``, the folder's and the
command's name), the paper's section and numbers, its scenario factory, the methods reproduced, the
command's own options (``Option``: flags mapped to scenario options), the grid of each preset
(``tiny`` for the tests, ``quick``, ``full`` = the paper's size), the render function of its report
(``render(out, rows, scenario, replay, frames) -> {name: path}``), the figures in report order and a
``compare(rows)`` that puts our numbers beside the paper's. Adding an experiment is a scenario module,
its report module and one ``register(Experiment(...))``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["Option", "Preset", "Experiment", "EXPERIMENTS", "PRESETS", "register", "unregister"]

PRESETS = ("tiny", "quick", "full")


@dataclasses.dataclass(frozen=True)
class Option:
    """A command's option: ``--name`` (underscores become dashes); a campaign command's own ones map to scenario
    options (the CLI's ``demo`` and ``bench`` declare theirs the same way).

    ``to_options(value) -> dict`` gives the scenario options (default: ``{name: value}``); a value of
    None (an option whose default is "the scenario's") adds nothing. ``choices`` are checked before
    anything runs, and so is ``minimum`` (the smallest value a number may take): ``check``. A bool option
    reads ``--x/--no-x``.
    """

    name: str
    type: type
    default: Any
    help: str
    to_options: Callable[[Any], dict] | None = None
    choices: tuple | Callable[[], tuple] | None = None
    minimum: float | None = None

    @property
    def flag(self) -> str:
        """The option on the command line: ``--name`` with dashes."""
        return "--" + self.name.replace("_", "-")

    def allowed(self) -> tuple | None:
        return self.choices() if callable(self.choices) else self.choices

    def check(self, value):
        """``value`` if ``choices`` and ``minimum`` allow it (None always passes), else ValueError naming the flag."""
        if value is None:
            return value
        allowed = self.allowed()
        if allowed is not None and value not in allowed:
            raise ValueError(f"unknown {self.flag} {value!r}; choose from {list(allowed)}")
        if self.minimum is not None and not value >= self.minimum:  # NaN too
            raise ValueError(f"{self.flag} must be at least {self.minimum}, got {value!r}")
        return value

    def options(self, value) -> dict:
        """The scenario options of an allowed ``value`` (``check``; ValueError otherwise)."""
        if self.check(value) is None:
            return {}
        return self.to_options(value) if self.to_options else {self.name: value}


@dataclasses.dataclass(frozen=True)
class Preset:
    """One grid: ``runs`` seeds (0..runs-1) per method and K; scenario options; render options."""

    runs: int
    samples: tuple[int, ...]
    options: dict = dataclasses.field(default_factory=dict)
    render: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment of the paper, implemented (module docstring)."""

    name: str
    title: str
    where: str  # section, table, figure of the paper
    paper_numbers: str  # Markdown: what the paper reports
    scenario: Callable[[], Callable[..., Any]]  # () -> the scenario factory (its class), imported when called
    methods: tuple[str, ...]  # reproduced by default; the scenario may have more
    presets: dict[str, Preset]
    render: Callable[..., dict[str, Path]]  # render(out, rows, scenario, replay=..., frames=...)
    compare: Callable[[list[dict]], str]
    figures: tuple[tuple[str, str], ...]  # (file name, caption), in report order
    summary: str  # the command's help
    methods_help: str = ""
    options: tuple[Option, ...] = ()
    missing_figures: dict[str, str] = dataclasses.field(default_factory=dict)  # why a figure can be absent
    local_jobs: int | None = None  # cap on local worker processes (None: all asked for)
    frames: int = 60  # frames per animation by default
    subfolder: Callable[[dict], str] | None = None  # options -> its folder under results/ (default: the name)
    variant_figures: Callable[[dict], tuple] | None = None  # options -> the figures of that variant (default: figures)

    def folder_name(self, options: dict | None = None) -> str:
        """The folder (relative, under a results or reproduction folder) of a campaign with these scenario
        options: the name, or ``subfolder(options)`` for an experiment whose variants live side by side."""
        return self.subfolder(dict(options or {})) if self.subfolder else self.name

    def figures_of(self, options: dict | None = None) -> tuple[tuple[str, str], ...]:
        """The figures (file name, caption) a folder of these scenario options holds, in report order."""
        variant = self.variant_figures(dict(options or {})) if self.variant_figures else None
        return variant or self.figures

    def factory(self) -> Callable[..., Any]:
        """The scenario factory (a class: picklable, so workers rebuild the scenario from it)."""
        return self.scenario()

    def build(self, options: dict | None = None):
        """The scenario with these options (ValueError or TypeError if they are not valid)."""
        return self.factory()(**(options or {}))


EXPERIMENTS: dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Add ``experiment`` (the CLI gets its command, ``reproduce`` runs it); returns it."""
    if experiment.name in EXPERIMENTS:
        raise ValueError(f"experiment {experiment.name!r} is already registered")
    EXPERIMENTS[experiment.name] = experiment
    return experiment


def unregister(name: str) -> None:
    EXPERIMENTS.pop(name, None)


# ---------------------------------------------------------------------- pendulum
def _median(rows, method, k, metric):
    import numpy as np  # here, not at the top: the CLI's --help imports this module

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
# The sampling both methods use in a reproduction and the thrown-box command's default (docs/thrown-box.md
# says why white).
THROWN_BOX_SAMPLING = "white"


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



# ---------------------------------------------------------------------- scenario factories and renderers
# Imported when a command runs, so that the CLI's --help stays instant.
def _qube():
    from biased_mppi.scenarios.qube import QubeScenario

    return QubeScenario


def _thrown_box():
    from biased_mppi.scenarios.thrown_box import ThrownBoxScenario

    return ThrownBoxScenario


def _crossing():
    from biased_mppi.scenarios.crossing import CrossingScenario

    return CrossingScenario


def _canal():
    from biased_mppi.scenarios.canal import CanalScenario

    return CanalScenario


def _render_pendulum(out, rows, scenario, replay=True, frames=None):
    from biased_mppi.reports.pendulum import render

    return render(out, rows, scenario, replay=replay, frames=frames)


def _render_thrown_box(out, rows, scenario, replay=True, frames=60):
    from biased_mppi.reports.thrown_box import render

    return render(out, rows, scenario, replay=replay, frames=frames)


def _render_crossing(out, rows, scenario, replay=True, frames=50):
    from biased_mppi.reports.crossing import render

    return render(out, rows, scenario, replay=replay, frames=frames)


def _render_canal(out, rows, scenario, replay=True, frames=60):
    from biased_mppi.reports.canal import render

    return render(out, rows, scenario, replay=replay, frames=frames)


def _thrown_box_loop_figures():
    from biased_mppi.reports.thrown_box import LOOP_FIGURES

    return LOOP_FIGURES


def _thrown_box_sampling():
    from biased_mppi.scenarios.thrown_box import SAMPLING

    return tuple(SAMPLING)


def _vessel_sampling():
    from biased_mppi.scenarios.sampling import SAMPLING_PRESETS

    return tuple(SAMPLING_PRESETS)


def _cost_variants():
    from biased_mppi.scenarios.ia_mppi import COST_VARIANTS

    return tuple(COST_VARIANTS)


def _stages():
    from biased_mppi.scenarios.ia_mppi import SAMPLING

    return tuple(SAMPLING)


def _tracker_starts():
    from biased_mppi.ancillary.hinf import STARTS

    return STARTS


def _planner_forms():
    from biased_mppi.scenarios.vessel_base import PLANNER_FORMS

    return PLANNER_FORMS


def _canal_steps(seconds: float) -> dict:
    from biased_mppi.scenarios.canal import CHUNK, CanalScenario

    steps = max(CHUNK, int(round(seconds * 10 / CHUNK)) * CHUNK)
    return {"num_steps": steps} if steps != CanalScenario.num_steps else {}


VESSEL_OPTIONS = (
    Option("sampling", str, None, "How both methods sample (a preset of scenarios/sampling.py: white, knots, knots10, "
                                  "halton, halton-sg); default: the scenario's.", choices=_vessel_sampling),
    Option("costs", str, None, "Cost weights and ranges of both methods: ours, waiting (ours with the speed charged "
                               "only above the reference), hulls (waiting with a hard hull-contact term, a "
                               "soft centre-distance margin and the paper's 1 m slow-down ramp) or authors (the authors' code's); "
                               "default: the scenario's.", choices=_cost_variants),
    Option("stages", str, None, "Sampling stages of both methods: joint (one stage over the joint state) or "
                                "two-stage (IA-MPPI's); default: the scenario's.", choices=_stages),
    Option("tracker_start", str, None, "How Biased-IA-MPPI's H-infinity trackers (Braking, Go-to-Goal, the learned "
                                       "one) start every plan: motion (bumpless, from the thrust that holds the "
                                       "vessel's velocity) or rest (from zero, the old start); default: the "
                                       "scenario's.", choices=_tracker_starts),
    Option("planners", str, None, "How the vessels' planners of one control period run: vmap (batched over the "
                                  "vessels) or unrolled (one by one in the compiled period: the same plans up to "
                                  "float rounding, less CPU time); default: the scenario's.", choices=_planner_forms),
)


register(Experiment(
    name="pendulum", title="Rotary inverted pendulum (QUBE-Servo 2): swing-up and tracking", where="Sec. IV, Figs. 5-6",
    paper_numbers="Biased-MPPI has a lower total cost than both classic MPPI and the switching controller for every K "
                  "(50 runs per K; K = 50, 100, 200, 500, 1000; box plots of total cost and effort).",
    scenario=_qube, methods=("biased", "classic", "switching"),
    summary="The paper's rotary-pendulum experiment (Sec. IV): campaign, table, box plots and Fig. 6.",
    methods_help="biased (Biased-MPPI), classic (MPPI with Gaussian samples only, the paper's weighting), switching "
                 "(the energy / LQR / LQI switching controller, no samples).",
    options=(Option("steps", int, 250, "Steps per episode (250 = 5 s at 50 Hz).",
                    to_options=lambda v: {"num_steps": v}, minimum=1),),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 30}),
        "quick": Preset(20, (50, 200, 1000), {"num_steps": 250}),
        "full": Preset(50, (50, 100, 200, 500, 1000), {"num_steps": 250}),
    },
    render=_render_pendulum, compare=_compare_pendulum,
    figures=(("boxplots.png", "Total cost and total effort per method and K (the paper's Fig. 5)."),
             ("influence.png", "One Biased-MPPI episode: samples, plan and the most influential ancillary "
                               "controller at three instants (the paper's Fig. 6).")),
))

register(Experiment(
    name="crossing", title="Two vessels crossing (Biased-IA-MPPI vs IA-MPPI)", where="Sec. V-A, Table I",
    paper_numbers="50 runs per K (K = 50, 200, 500, 1000, 2000): Biased-IA-MPPI 0 collisions and 0 runs with rule "
                  "violations at every K; IA-MPPI 4-10 collisions and 4-15 runs with violations; Biased travels less "
                  "distance (17.3-19.1 m vs 18.7-21.9 m) with a lower variance of the arrival time.",
    scenario=_crossing, methods=("biased", "classic"),
    summary="The paper's two-vessel crossing (Sec. V-A): campaign, Table I beside the paper's, the crossing figure "
            "and one GIF per method.",
    methods_help="biased (Biased-IA-MPPI), classic (IA-MPPI: Gaussian samples only, the same weighting).",
    options=VESSEL_OPTIONS, frames=50,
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
))

register(Experiment(
    name="canal", title="Four vessels in an urban canal (Herengracht)", where="Sec. V-B, Table II",
    paper_numbers="50 runs per K: Biased 40/46/49/50/49 successes at K = 50/200/500/1000/2000 vs 34/43/47/45/47 for "
                  "IA-MPPI; Biased has 10 deadlocks at K = 50 (conservative) and 0-3 collisions vs 3-16.",
    scenario=_canal, methods=("biased", "classic"),
    summary="Four vessels in an urban canal (Sec. V-B): campaign, Table II beside the paper's, the travel distance / "
            "time box plots, a map figure with one run's trajectories and one GIF per method.",
    methods_help="biased (Biased-IA-MPPI), classic (IA-MPPI: Gaussian samples only, the same weighting), "
                 "biased-no-learned (the ablation: Biased-IA-MPPI without the learned ancillary).",
    options=(Option("learned", bool, True, "Give Biased-IA-MPPI the learned ancillary (the trajectory predictor "
                                           "tracked by H-infinity); --no-learned: only the crossing's four.",
                    to_options=lambda v: {} if v else {"learned": False}),
             Option("time_limit", float, 120.0, "Seconds per run before it counts as a deadlock.",
                    to_options=_canal_steps, minimum=1.0),
             *VESSEL_OPTIONS),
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
))

register(Experiment(
    name="thrown-box", title="Thrown box (Jackal, unicycle model), simulated", where="Sec. VI, Fig. 8",
    paper_numbers="10 runs on the real robot at K = 300: classic MPPI collided with the box in 6/10, Biased-MPPI "
                  "in 0/10.",
    scenario=_thrown_box, methods=("biased", "classic"),
    summary="The paper's thrown-box experiment (Sec. VI) in simulation: campaign, table, Fig. 8 and one GIF per "
            "method.",
    methods_help="biased (Biased-MPPI with a braking ancillary), classic (MPPI with Gaussian samples only, the "
                 "same weighting).",
    options=(Option("sampling", str, THROWN_BOX_SAMPLING,
                    "How both methods sample: white (white noise, no filter), halton-sg (the authors' Halton-spline "
                    "noise + Savitzky-Golay filter), halton (without the filter) or knots (a knot every 5 steps, "
                    "linear). Give each its own --out (docs/thrown-box.md).", choices=_thrown_box_sampling),),
    presets={
        "tiny": Preset(1, (16,), {"num_steps": 40, "sampling": THROWN_BOX_SAMPLING}, {"frames": 4}),
        "quick": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 40}),
        "full": Preset(10, (300,), {"sampling": THROWN_BOX_SAMPLING}, {"frames": 60}),
    },
    render=_render_thrown_box, compare=_compare_thrown_box, local_jobs=1,
    subfolder=lambda options: f"thrown-box/{options.get('sampling', THROWN_BOX_SAMPLING)}",
    variant_figures=lambda options: _thrown_box_loop_figures() if options.get("loop", "in-process") != "in-process"
    else None,
    figures=(("fig8.png", "The lowest-cost sampled trajectories (at most 50) when the box lands, per method (the "
                          "paper's Fig. 8)."),
             ("run_biased.gif", "Biased-MPPI, the replayed run."),
             ("run_classic.gif", "Classic MPPI, the same throw.")),
))
