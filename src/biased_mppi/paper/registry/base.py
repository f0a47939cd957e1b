"""What every experiment entry shares: ``Option`` (re-exported from ``biased_mppi.options``), ``Preset``,
``Experiment``, the ``EXPERIMENTS`` registry (``register``, ``unregister``) and the vessel experiments' option
list (``VESSEL_OPTIONS``, the crossing's and the canal's).

A method renamed after results were committed keeps its old name in its scenario's ``legacy_methods``
({legacy name: method}, ``experiments.contract.legacy_methods``): the results store reads such rows under
the new name and records the folder's own name for it (``ResultsStore.spellings``, {method: legacy
name}); ``render``, ``compare`` and ``figures_of`` take those spellings, so a folder written before the
rename renders as it did (``run_classic.gif``, ``classic`` in its tables)."""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from biased_mppi import sampling_presets
from biased_mppi.options import Option

__all__ = ["Option", "Preset", "Experiment", "EXPERIMENTS", "PRESETS", "VESSEL_METHODS", "VESSEL_OPTIONS", "register",
           "unregister", "imported", "choices_of"]

PRESETS = ("tiny", "quick", "full")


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
    methods: dict[str, str]  # {method: what it is}, reproduced by default, in order
    presets: dict[str, Preset]
    # The experiment's report: a module name (imported when used) or a module-like object, with
    # render(out, rows, scenario, replay=..., frames=...[, spellings=...]) -> {name: path} (``draw``) and
    # compare(rows[, spellings]) -> our numbers beside the paper's, Markdown (``compared``)
    report: str | Any
    figures: tuple[tuple[str, str], ...]  # (file name, caption), in report order
    summary: str  # the command's help
    more_methods: dict[str, str] = dataclasses.field(default_factory=dict)  # {method: what it is}, run when asked
    options: tuple[Option, ...] = ()
    missing_figures: dict[str, str] = dataclasses.field(default_factory=dict)  # why a figure can be absent
    local_jobs: int | None = None  # cap on local worker processes (None: all asked for)
    frames: int = 60  # frames per animation by default
    subfolder: Callable[[dict], str] | None = None  # options -> its folder under results/ (default: the name)
    variant_figures: Callable[[dict], tuple] | None = None  # options -> the figures of that variant (default: figures)

    @property
    def methods_help(self) -> str:
        """Every method named with what it is (``methods``, then ``more_methods``): the ``--methods`` help."""
        named = {**self.methods, **self.more_methods}
        return ", ".join(f"{m} ({what})" if what else m for m, what in named.items()) + "." if named else ""

    def folder_name(self, options: dict | None = None) -> str:
        """The folder (relative, under a results or reproduction folder) of a campaign with these scenario
        options: the name, or ``subfolder(options)`` for an experiment whose variants live side by side."""
        return self.subfolder(dict(options or {})) if self.subfolder else self.name

    def figures_of(self, options: dict | None = None,
                   spellings: dict[str, str] | None = None) -> tuple[tuple[str, str], ...]:
        """The figures (file name, caption) a folder of these scenario options holds, in report order; a
        method's animation ``run_<method>.gif`` named as the folder's ``spellings`` name the method."""
        variant = self.variant_figures(dict(options or {})) if self.variant_figures else None
        names = {f"run_{method}.gif": f"run_{name}.gif" for method, name in (spellings or {}).items()}
        return tuple((names.get(file, file), caption) for file, caption in variant or self.figures)

    def factory(self) -> Callable[..., Any]:
        """The scenario factory (a class: picklable, so workers rebuild the scenario from it)."""
        return self.scenario()

    def legacy_methods(self) -> dict[str, str]:
        """{legacy name: method} of the scenario (module docstring): how older results files name methods."""
        from biased_mppi.experiments.contract import legacy_methods

        return legacy_methods(self.factory())

    def build(self, options: dict | None = None):
        """The scenario with these options (ValueError or TypeError if they are not valid)."""
        return self.factory()(**(options or {}))

    def reporter(self):
        """The report module (``report``, imported if named)."""
        return importlib.import_module(self.report) if isinstance(self.report, str) else self.report

    def draw(self, out: Path, rows: list[dict], scenario, spellings: dict[str, str] | None = None,
             **options) -> dict[str, Path]:
        """``render(out, rows, scenario, **options)``, given the folder's legacy ``spellings`` only where it
        has some (a new experiment's render need not know of them)."""
        return self.reporter().render(out, rows, scenario, **options,
                                      **({"spellings": spellings} if spellings else {}))

    def compared(self, rows: list[dict], spellings: dict[str, str] | None = None) -> str:
        """``compare(rows)``, given the folder's legacy ``spellings`` only where it has some."""
        compare = self.reporter().compare
        return compare(rows, spellings) if spellings else compare(rows)


EXPERIMENTS: dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Add ``experiment`` (the CLI gets its command, ``reproduce`` runs it); returns it."""
    if experiment.name in EXPERIMENTS:
        raise ValueError(f"experiment {experiment.name!r} is already registered")
    EXPERIMENTS[experiment.name] = experiment
    return experiment


def unregister(name: str) -> None:
    EXPERIMENTS.pop(name, None)


# ---------------------------------------------------------------------- imported when used
# An entry names its scenario, its report and its option choices by "module:attribute", imported when
# called, so that the CLI's --help stays instant (it imports no JAX).
def imported(target: str) -> Callable[[], Any]:
    """A function that imports ``"module:attribute"`` and returns the attribute (e.g. a scenario class)."""
    module, attribute = target.split(":")

    def load():
        return getattr(importlib.import_module(module), attribute)

    load.__qualname__ = f"imported({target!r})"
    return load


def choices_of(target: str) -> Callable[[], tuple]:
    """An ``Option``'s choices: the names of ``"module:collection"`` (a tuple or a dict's keys), imported when asked."""
    load = imported(target)
    return lambda: tuple(load())


# ---------------------------------------------------------------------- the vessel experiments' methods, options
VESSEL_METHODS = {"biased": "Biased-IA-MPPI",
                  "ia-mppi": "IA-MPPI: Gaussian samples only, the same weighting; formerly classic"}

# (name, where its choices are, help): every one a string whose default is the scenario's.
_VESSEL_CHOICES = (
    ("sampling", "biased_mppi.core.presets:SAMPLING_PRESETS",
     f"How both methods sample: {sampling_presets.describe()}"),
    ("costs", "biased_mppi.paper.scenarios.ia_mppi:COST_VARIANTS",
     "Cost weights and ranges of both methods: ours, waiting (ours with the speed charged only above the "
     "reference), hulls (waiting with a hard hull-contact term, a soft centre-distance margin and the paper's 1 m "
     "slow-down ramp) or authors (the authors' code's)"),
    ("stages", "biased_mppi.paper.scenarios.ia_mppi:SAMPLING",
     "Sampling stages of both methods: joint (one stage over the joint state) or two-stage (IA-MPPI's)"),
    ("tracker_start", "biased_mppi.ancillary.hinf:STARTS",
     "How Biased-IA-MPPI's H-infinity trackers (Braking, Go-to-Goal, the learned one) start every plan: motion "
     "(bumpless, from the thrust that holds the vessel's velocity) or rest (from zero, the old start)"),
    ("planners", "biased_mppi.paper.scenarios.vessel_base:PLANNER_FORMS",
     "How the vessels' planners of one control period run: vmap (batched over the vessels) or unrolled (one by one "
     "in the compiled period: the same plans up to float rounding, less CPU time)"),
)
VESSEL_OPTIONS = tuple(Option(name, str, None, f"{text}; default: the scenario's.", choices=choices_of(target))
                       for name, target, text in _VESSEL_CHOICES)
