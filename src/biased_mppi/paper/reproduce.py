"""Reproduce the paper: every registered experiment into ``DIR/<experiment>/``, then one report.

``reproduce(out, preset)`` runs each experiment of ``registry.EXPERIMENTS`` with the preset's grid
into its own folder (the same ``results.jsonl``, resumption and figures as the single commands),
renders its table and figures, and writes ``DIR/report.md`` and
``DIR/report.html`` (still figures embedded, animations referenced). Re-running continues where it stopped, and draws again only the experiments that
got new runs (or lack a table or figure). ``DIR/reproduction.json`` records the
preset, the executor and the time each invocation took.

``render_folder(dir)`` re-renders tables, figures and the report from the results files (and the
replay data saved beside the figures) alone: ``dir`` is one experiment's folder or a reproduction's
(its direct sub-folders and the registered variant folders such as ``thrown-box/white``; deeper only
when asked), and a folder whose table and figures are drawn from its inputs as they are is left as it
is (``up_to_date``).

Freshness by content: every drawing of a folder (a campaign command, ``reproduce``, ``render_folder``)
writes ``DRAWN`` (``drawn.json``) beside it, the SHA-256 digests of what it was drawn from (results.jsonl
and the replay data, ``*.npz``) and of what it drew (table.md and the figures). A folder is up to date
while both still match, whatever the files' modification times say (a fresh clone gives every file the
same). A folder drawn before these records existed is judged by modification times: no output older
than an input.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import datetime
import hashlib
import importlib.metadata
import json
import os
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

from biased_mppi._version import __version__
from biased_mppi.experiments.campaign import open_results, run_campaign
from biased_mppi.experiments.contract import RunSpec, check_grid, grid
from biased_mppi.experiments.executors import Executor, LocalExecutor
from biased_mppi.experiments.store import ResultsError, ResultsStore, read_header, run_key
from biased_mppi.experiments.worker import cpu_info
from biased_mppi.paper.registry import EXPERIMENTS, PRESETS, Experiment, Preset
from biased_mppi.paper.reports.html import markdown_to_html

__all__ = ["reproduce", "render_folder", "write_report", "plan", "estimate_duration", "PlanItem", "Listener",
           "ReproductionError", "machine_info", "up_to_date", "draw_folder", "mark_drawn", "MANIFEST", "DRAWN"]

MANIFEST = "reproduction.json"
RESULTS = "results.jsonl"
DRAWN = "drawn.json"  # a folder's record of what its table and figures were drawn from (module docstring)


class ReproductionError(RuntimeError):
    """A folder cannot be used as asked (other settings, not a results folder, ...)."""


@dataclasses.dataclass
class PlanItem:
    """One experiment of a reproduction: its grid, its store and what is left to run."""

    experiment: Experiment
    preset: Preset
    folder: Path
    specs: list[RunSpec]
    store: ResultsStore
    scenario: object

    @property
    def name(self) -> str:
        return self.experiment.name

    @property
    def pending(self) -> int:
        return sum(not self.store.done(run_key(s._asdict())) for s in self.specs)

    def rows(self) -> list[dict]:
        keys = {tuple(s) for s in self.specs}
        return [r for r in self.store.rows if run_key(r) in keys]


class Listener:
    """Progress hooks of ``reproduce`` (no-ops; the CLI draws progress bars)."""

    def planned(self, items: Sequence[PlanItem]) -> None: ...

    def started(self, item: PlanItem, index: int) -> None: ...

    def row(self, item: PlanItem, row: dict, done: int, total: int) -> None: ...

    def rendering(self, item: PlanItem) -> None: ...

    def finished(self, item: PlanItem, written: dict[str, Path]) -> None: ...


# ---------------------------------------------------------------------- files
def _read_header(path: Path) -> dict:
    try:
        return read_header(path)
    except ResultsError as e:
        raise ReproductionError(str(e)) from None


def _load_manifest(out: Path) -> dict:
    path = out / MANIFEST
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError:
            pass
    return {"format": "biased-mppi-reproduction", "experiments": {}, "sessions": []}


def _save_manifest(out: Path, manifest: dict) -> None:
    tmp = out / (MANIFEST + ".tmp")
    try:
        tmp.write_text(json.dumps(manifest, indent=1))
        os.replace(tmp, out / MANIFEST)
    except OSError as e:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ReproductionError(f"{out / MANIFEST}: cannot be written ({e.strerror or e}); the finished runs are "
                                "in their results files") from None


def machine_info() -> dict:
    """Versions and the machine, for the report."""
    def version(name):
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return None

    return {"biased_mppi": __version__, "jax": version("jax"), "jaxlib": version("jaxlib"),
            "numpy": version("numpy"), "python": platform.python_version(), "platform": platform.platform(),
            "cpu": cpu_info()[0], "cpu_count": os.cpu_count()}


# ---------------------------------------------------------------------- running
def estimate_duration(items: Sequence[PlanItem], executor: Executor | None = None, scale: float | None = None):
    """The estimated seconds of the pending runs and the rendering of ``items`` (``paper.durations``;
    local executors' jobs capped per experiment as ``reproduce`` does; Ray: as many workers as this
    machine's cores, a lower bound of a cluster's speed). Returns a ``durations.Estimate``."""
    from biased_mppi.paper import durations

    jobs = getattr(executor, "jobs", None) if isinstance(executor, LocalExecutor) else (os.cpu_count() or 1)
    jobs = jobs or 1
    pending, workers, options = {}, {}, {}
    for item in items:
        pending[item.name] = durations.pending_runs(item.specs, item.store)
        options[item.name] = item.preset.options
        cap = item.experiment.local_jobs if isinstance(executor, LocalExecutor) else None
        workers[item.name] = min(jobs, cap) if cap else jobs
    if scale is None and not any(pending.values()):
        scale = 1.0  # nothing to run: no probe
    return durations.estimate(pending, workers, scale=scale, options=options)


def plan(out: Path, preset: str = "quick", names: Sequence[str] | None = None,
         read_only: bool = False) -> list[PlanItem]:
    """Every registered experiment's grid and results store under ``out`` (created or resumed, each store its
    folder's writer until closed; with read_only, neither: nothing is written, for a dry run). Raises ReproductionError (one line) for a folder
    holding runs made with other settings, or a grid that cannot run. names: only these experiments
    (default: every registered one)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose from {list(PRESETS)}")
    unknown = sorted(set(names or ()) - set(EXPERIMENTS))
    if unknown:
        raise ReproductionError(f"unknown experiment(s) {unknown}; choose from {list(EXPERIMENTS)}")
    items = []
    for experiment in EXPERIMENTS.values():
        if names and experiment.name not in names:
            continue
        p = experiment.presets[preset]
        folder = Path(out) / experiment.folder_name(p.options)
        try:
            scenario = experiment.build(p.options)
            specs = grid(scenario, experiment.methods, p.samples, range(p.runs))
            check_grid(scenario, specs)
            store = open_results(folder / RESULTS, scenario, experiment.factory(), p.options, specs,
                                 read_only=read_only)
        except (ResultsError, ValueError) as e:
            for item in items:  # the writers opened so far let go
                item.store.close()
            raise ReproductionError(f"{experiment.name}: {e}" if not isinstance(e, ResultsError) else str(e)) from None
        items.append(PlanItem(experiment, p, folder, specs, store, scenario))
    return items


def reproduce(out: str | Path, preset: str = "quick", executor: Executor | None = None,
              listener: Listener | None = None, names: Sequence[str] | None = None) -> Path:
    """Run, render and report every implemented experiment; returns the path of report.md.

    executor: default ``LocalExecutor(1)``; a local executor's jobs are capped per experiment
    (``Experiment.local_jobs``); any other executor (Ray) runs every experiment. The caller closes it.
    Raises ``CampaignInterrupted`` on Ctrl-C with every finished run on disk.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ReproductionError(f"{out}: cannot create the folder ({e.strerror or e})") from None
    listener = listener or Listener()
    executor = executor or LocalExecutor(1)
    items = plan(out, preset, names)  # every experiment's writer: its lock and write probe, before any run
    try:
        return _reproduce(out, preset, executor, listener, items)
    finally:
        for item in items:
            item.store.close()


def _reproduce(out: Path, preset: str, executor: Executor, listener: Listener, items: list[PlanItem]) -> Path:
    manifest = _load_manifest(out)
    manifest.update(preset=preset, executor=executor.describe(), machine=machine_info())
    session = {"started": datetime.datetime.now().isoformat(timespec="seconds"), "preset": preset,
               "executor": executor.describe(), "runs": 0, "seconds": 0.0}
    manifest.setdefault("sessions", []).append(session)
    _save_manifest(out, manifest)
    listener.planned(items)
    t_start = time.perf_counter()
    for index, item in enumerate(items):
        listener.started(item, index)
        entry = manifest["experiments"].setdefault(item.name, {})
        entry.update(preset=preset, runs=item.preset.runs, samples=list(item.preset.samples),
                     methods=list(item.experiment.methods), options=item.preset.options,
                     render=item.preset.render)
        ex = executor
        if isinstance(executor, LocalExecutor) and item.experiment.local_jobs:
            ex = LocalExecutor(min(executor.jobs, item.experiment.local_jobs))
        t0 = time.perf_counter()
        try:
            written = run_campaign(item.experiment.factory(), item.preset.options, item.specs, item.store, executor=ex,
                                   on_row=lambda row, n, total, item=item: listener.row(item, row, n, total))
        finally:
            session["seconds"] = round(time.perf_counter() - t_start, 1)
            _save_manifest(out, manifest)
        session["runs"] += len(written)
        entry["campaign_seconds"] = round(time.perf_counter() - t0, 1)
        rows = item.rows()
        rendered = {"runs": len(rows), "render": item.preset.render}
        options = item.store.header.get("options", {})
        present = all(p.is_file() for p in _outputs(item.experiment, item.folder, options, item.store.spellings))
        if not written and entry.get("rendered") == rendered and present:
            files = {}  # nothing new since its table and figures were drawn: not drawn again
        else:
            listener.rendering(item)
            t0 = time.perf_counter()
            files = draw_folder(item.experiment, item.folder, rows, item.scenario, options, item.store.spellings,
                                replay=True, **item.preset.render)
            entry["render_seconds"] = round(time.perf_counter() - t0, 1)
            entry["rendered"] = rendered
        session["seconds"] = round(time.perf_counter() - t_start, 1)
        _save_manifest(out, manifest)
        listener.finished(item, files)
    report = write_report(out, [Section(item.experiment, item.folder, item.rows(), item.store.header.get("options", {}),
                                        item.store.spellings) for item in items], manifest)
    session["seconds"] = round(time.perf_counter() - t_start, 1)
    _save_manifest(out, manifest)
    return report


# ---------------------------------------------------------------------- re-rendering
class Section(NamedTuple):
    """One results folder of a report: its experiment, where it is, its runs, its header's options and how
    its results file names renamed methods (``ResultsStore.spellings``, {method: legacy name})."""

    experiment: Experiment
    folder: Path
    rows: list[dict]
    options: dict
    spellings: dict = {}


def _layout_parents() -> set[str]:
    """The folders (relative) that registered experiments keep their variants in, e.g. ``thrown-box`` for
    ``thrown-box/white``: a results tree's known layout, looked into without ``recursive``."""
    parents = set()
    for experiment in EXPERIMENTS.values():
        for preset in experiment.presets.values():
            parent = Path(experiment.folder_name(preset.options)).parent
            if parent != Path("."):
                parents.add(parent.as_posix())
    return parents


def _candidates(folder: Path, recursive: bool) -> list[Path]:
    """The results folders a report of ``folder`` covers: itself, else its direct sub-folders and the known
    layout's variant folders (``_layout_parents``), else (recursive) every folder below it."""
    if (folder / RESULTS).is_file():
        return [folder]
    if not folder.is_dir():
        return []
    if recursive:
        files = folder.rglob(RESULTS)
    else:
        files = [*folder.glob(f"*/{RESULTS}"), *(f for parent in _layout_parents()
                                                 for f in (folder / parent).glob(f"*/{RESULTS}"))]
    return sorted({p.parent for p in files if p.is_file()})


def _sections(folder: Path, recursive: bool = False) -> tuple[list[Section], list[str]]:
    """The ``Section`` of every results folder ``folder`` covers (``_candidates``; an experiment may have
    several, e.g. the crossing with other cost weights), in registry order, then by path; and the folders
    of unknown experiments."""
    candidates = _candidates(folder, recursive)
    if not candidates:
        deeper = "" if recursive else " (--recursive looks deeper)"
        raise ReproductionError(f"{folder}: no {RESULTS} there or in its direct sub-folders{deeper}")
    sections, unknown = [], []
    for sub in candidates:
        header = _read_header(sub / RESULTS)
        name = header.get("experiment")
        if name not in EXPERIMENTS:
            unknown.append(f"{_label(folder, sub)} ({name})")
            continue
        experiment = EXPERIMENTS[name]
        try:  # a report only reads
            store = ResultsStore(sub / RESULTS, name, read_only=True, aliases=experiment.legacy_methods())
        except ResultsError as e:
            raise ReproductionError(str(e)) from None
        sections.append(Section(experiment, sub, store.rows, header.get("options", {}), store.spellings))
    order = list(EXPERIMENTS)
    sections.sort(key=lambda s: (order.index(s.experiment.name), _label(folder, s.folder)))
    return sections, unknown


def _label(root: Path, sub: Path) -> str:
    """``sub`` relative to ``root`` ('.' for the root itself), with forward slashes."""
    return Path(os.path.relpath(sub, root)).as_posix()


def _outputs(experiment: Experiment, folder: Path, options: dict, spellings: dict) -> list[Path]:
    """table.md and every figure of the folder (but those that may be absent by nature and are)."""
    return [folder / "table.md", *(folder / name for name, _ in experiment.figures_of(options, spellings)
                                   if name not in experiment.missing_figures or (folder / name).exists())]


def _digests(folder: Path, paths) -> dict[str, str]:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in paths if p.is_file()}


def _inputs(folder: Path) -> list[Path]:
    return [folder / RESULTS, *sorted(folder.glob("*.npz"))]


def draw_folder(experiment: Experiment, folder: Path, rows: list[dict], scenario, options: dict | None = None,
                spellings: dict | None = None, **render) -> dict[str, Path]:
    """Draw ``folder``'s table and figures from ``rows`` (``Experiment.draw``, ``render``: its options such as
    replay and frames) and record what they were drawn from (``mark_drawn``); returns what was written."""
    written = experiment.draw(folder, rows, scenario, spellings, **render)
    mark_drawn(experiment, folder, options, spellings)
    return written


def mark_drawn(experiment: Experiment, folder: Path, options: dict | None = None,
               spellings: dict | None = None) -> Path:
    """Record in ``folder/DRAWN`` what its table and figures were just drawn from and what they are (module
    docstring); returns the record's path."""
    folder = Path(folder)
    record = {"inputs": _digests(folder, _inputs(folder)),
              "outputs": _digests(folder, _outputs(experiment, folder, dict(options or {}), dict(spellings or {})))}
    (folder / DRAWN).write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    return folder / DRAWN


def up_to_date(section: Section) -> bool:
    """Whether ``section``'s table and figures are drawn from its inputs as they are now: table.md and every
    figure (but those that may be absent by nature, ``Experiment.missing_figures``) exist and, by the
    folder's ``DRAWN`` record, its inputs and outputs are what they were when drawn; a folder without the
    record: no output older than results.jsonl or the replay data (``*.npz``) beside it."""
    experiment, folder, _, options, spellings = section
    outputs = _outputs(experiment, folder, options, spellings)
    if not all(p.is_file() for p in outputs):
        return False
    if (folder / DRAWN).is_file():
        try:
            record = json.loads((folder / DRAWN).read_text())
        except (OSError, ValueError):
            return False
        return record.get("inputs") == _digests(folder, _inputs(folder)) and record.get("outputs") == _digests(
            folder, outputs)
    newest_input = max(p.stat().st_mtime_ns for p in _inputs(folder) if p.is_file())
    return min(p.stat().st_mtime_ns for p in outputs) >= newest_input


def render_folder(folder: str | Path, replay: bool = False, on_render=None, frames: int | None = None,
                  recursive: bool = False, force: bool = False) -> tuple[Path, dict[str, dict]]:
    """Re-render the table and figures of every results folder ``folder`` covers and write its report.

    ``folder`` covers itself if it is a results folder, else its direct sub-folders and the registered
    experiments' variant folders (``thrown-box/white``); recursive: every results folder below it. A folder
    whose outputs are newer than its inputs (``up_to_date``) is not drawn again, unless force, replay
    or frames asks for it. replay: re-run the few episodes a figure replays when their saved data are
    missing (otherwise that figure is left as it is); frames: frames per animation instead of the saved
    render options. on_render(label, index, total) is called before each folder is drawn. Returns
    (report.md, {experiment name, or the folder relative to ``folder``: {name: path written}, empty if up to
    date}).
    """
    folder = Path(folder)
    sections, unknown = _sections(folder, recursive)
    manifest = _load_manifest(folder)
    written = {}
    stale = [i for i, s in enumerate(sections) if force or replay or frames is not None or not up_to_date(s)]
    for i, (experiment, sub, rows, options, spellings) in enumerate(sections):
        label = experiment.name if sub == folder else _label(folder, sub)
        if i not in stale:
            written[label] = {}
            continue
        if on_render:
            on_render(label, stale.index(i), len(stale))
        render_options = dict(manifest.get("experiments", {}).get(experiment.name, {}).get("render", {}))
        if frames is not None:
            render_options["frames"] = frames
        try:
            scenario = experiment.build(options)
        except (TypeError, ValueError) as e:
            raise ReproductionError(f"{sub / RESULTS}: its options {json.dumps(options)} cannot be used: {e}") from None
        written[label] = draw_folder(experiment, sub, rows, scenario, options, spellings, replay=replay,
                                     **render_options)
    return write_report(folder, sections, manifest, unknown=unknown), written


# ---------------------------------------------------------------------- the report
def _span(values: Sequence[int]) -> str:
    values = sorted(values)
    if not values:
        return "-"
    if values == list(range(values[0], values[-1] + 1)) and len(values) > 2:
        return f"{values[0]}-{values[-1]}"
    return ", ".join(map(str, values))


def _config_line(config: dict) -> str:
    skip = {"K", "x0"}
    return ", ".join(f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in config.items()
                     if k not in skip)


def _table_body(folder: Path) -> str:
    path = folder / "table.md"
    if not path.is_file():
        return "*table.md is missing.*"
    lines = path.read_text().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join(("###" + ln[1:]) if ln.startswith("#") else ln for ln in lines).strip()


def _full_grid(experiment: Experiment) -> set[tuple]:
    """The run keys of ``experiment``'s paper-size grid."""
    p = experiment.presets["full"]
    return {tuple(s) for s in grid(experiment.build(p.options), experiment.methods, p.samples, range(p.runs))}


def write_report(out: Path, sections: Sequence[Section], manifest: dict | None = None,
                 unknown: Sequence[str] = ()) -> Path:
    """DIR/report.md and DIR/report.html from the rendered folders; returns report.md."""
    out = Path(out)
    manifest = manifest or {}
    info = machine_info()
    preset = manifest.get("preset")
    total = sum(len(s.rows) for s in sections)
    grids = {name: _full_grid(EXPERIMENTS[name]) for name in {s.experiment.name for s in sections}}
    full = sum(len(grids[s.experiment.name]) for s in sections)
    in_grid = sum(run_key(r) in grids[s.experiment.name] for s in sections for r in s.rows)
    versions = sorted({str(r.get("version")) for s in sections for r in s.rows})
    made_on = collections.Counter(r.get("machine") or "not recorded" for s in sections for r in s.rows)
    md = ["# Biased-MPPI: reproduction of the paper's experiments", ""]
    if preset == "quick":
        md += [f"**Quick run**: {total} runs, fewer runs per cell and fewer K than the paper (the paper-size "
               f"grid, `biased-mppi reproduce --full`, has {full}). Treat the numbers as indicative.", ""]
    elif preset == "tiny":
        md += [f"**Tiny run** (for the tests): {total} runs, one per cell, the smallest K, short episodes. "
               "The numbers mean nothing.", ""]
    elif preset == "full":
        md += [f"**Full run**: {total} runs, the paper's sizes.", ""]
    else:
        folders = f"{len(sections)} folder{'s' if len(sections) != 1 else ''}"
        extra = (f"; the other {total - in_grid} are further methods or K (e.g. an ablation)"
                 if total > in_grid else "")
        md += [f"Rendered from the results files: {total} runs. The paper-size grid of these {folders} has {full} "
               f"runs, {'all' if in_grid == full else in_grid} of them done{extra}.", ""]
    sessions = manifest.get("sessions", [])
    executor = manifest.get("executor", "-")
    md += ["| setting | value |", "|---|---|",
           f"| package | biased-mppi {info['biased_mppi']} (runs made by {', '.join(versions) or '-'}) |",
           f"| jax | jax {info['jax']}, jaxlib {info['jaxlib']}, numpy {info['numpy']}, python {info['python']} |",
           f"| machine | {info['platform']}; {info['cpu_count']} CPUs ({info['cpu']}) |",
           "| runs made on | " + "; ".join(f"{m}: {n}" for m, n in made_on.most_common())
           + " (a seed's episode may end differently on another CPU: float rounding over a long closed loop) |",
           f"| executor | {executor} |",
           f"| report written | {datetime.datetime.now().isoformat(timespec='seconds')} |"]
    if sessions:
        md.append(f"| time | {sum(s.get('seconds', 0) for s in sessions):.0f} s over {len(sessions)} invocation(s) "
                  f"(the last: {sessions[-1].get('seconds', 0):.0f} s, {sessions[-1].get('runs', 0)} runs) |")
    if unknown:
        md += ["", "Results without a renderer (skipped): " + ", ".join(unknown) + "."]
    order = list(EXPERIMENTS)
    sections = sorted(sections, key=lambda s: (order.index(s.experiment.name), _label(out, s.folder)))
    names = [s.experiment.name for s in sections]
    repeated = {n for n in names if names.count(n) > 1}
    for number, (experiment, folder, rows, options, spellings) in enumerate(sections, 1):
        named = {m: spellings.get(m, m) for m in experiment.methods}  # as this folder's results file names them
        rel = "" if folder.resolve() == out.resolve() else _label(out, folder) + "/"
        seeds = sorted({int(r["seed"]) for r in rows})
        per_cell: dict[tuple, int] = {}
        for r in rows:
            per_cell[(r["method"], r["K"])] = per_cell.get((r["method"], r["K"]), 0) + 1
        counts = sorted(set(per_cell.values())) or [0]
        cells = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
        ks = sorted({r["K"] for r in rows if r["K"] is not None})
        methods = [m for m in experiment.methods if any(r["method"] == m for r in rows)]
        variant = f": `{rel.rstrip('/')}`" if experiment.name in repeated else ""
        md += ["", f"## {number}. {experiment.title} (paper {experiment.where}){variant}", "",
               f"**Paper**: {experiment.paper_numbers}", "",
               experiment.compared(rows, spellings) if rows else "No runs yet.", "",
               "### Settings", "",
               f"- {len(rows)} runs: {cells} per method and K; seeds {_span(seeds)} (seed s fixes the run's "
               "randomness, the same for every method and K)",
               f"- methods: {', '.join(named[m] for m in methods)}; K = {', '.join(map(str, ks)) or '-'}"
               + (f" ({experiment.methods_help})" if experiment.methods_help else ""),
               f"- scenario options: `{json.dumps(options)}`; results: `{rel}{RESULTS}`"]
        configs = {m: next((r.get("config") or {} for r in rows if r["method"] == m), {}) for m in methods}
        common = {k: v for k, v in next(iter(configs.values()), {}).items()
                  if all(c.get(k, object()) == v for c in configs.values())} if len(configs) > 1 else {}
        if common:
            md.append(f"- every method: `{_config_line(common)}`")
        for m, config in configs.items():
            own = {k: v for k, v in config.items() if k not in common}
            if own:
                md.append(f"- {named[m]}: `{_config_line(own)}`")
        md += ["", "### Our table", "", _table_body(folder), "", "### Figures", ""]
        for name, caption in experiment.figures_of(options, spellings):
            if (folder / name).is_file():
                md += [f"![{caption}]({rel}{name})", "", f"*{caption}*", ""]
            else:
                why = experiment.missing_figures.get(name, "no saved replay data: run `biased-mppi report --replay`")
                md += [f"*{name} was not rendered ({why}).*", ""]
    text = "\n".join(md).rstrip() + "\n"

    def dated(t: str) -> str:  # the text without the date it was written: what decides whether it changed
        return "\n".join(line for line in t.splitlines() if not line.startswith("| report written |"))

    path, html = out / "report.md", out / "report.html"
    if not (path.is_file() and html.is_file() and dated(path.read_text()) == dated(text)):
        path.write_text(text)
        # the animations are referenced, not embedded: every folder's GIFs inline would put the page over 8 MiB
        html.write_text(markdown_to_html(text, base=out, title="Biased-MPPI reproduction", linked=(".gif",)))
    return path
