"""Campaigns: a grid of method x K x seed of one scenario, run by an executor, resumable, never mixed.

Only the parent writes results: every finished run is appended to the ``ResultsStore`` at once, so
Ctrl-C, a kill or a crash loses at most the runs in flight; re-running the same command skips the
finished ones. A row that cannot be written (a full disk) stops the campaign with a one-line
``ResultsWriteError`` and is put in a rescue file elsewhere (``ResultsStore.rescue``), never dropped. ``open_results`` refuses a results file whose runs were made with other settings
(the header's scenario options, or any row's ``config`` against what the scenario would run now),
so one file never mixes settings.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path


from biased_mppi.experiments.contract import RunSpec, Scenario, ScenarioFactory, legacy_methods, same_options
from biased_mppi.experiments.executors import Executor, LocalExecutor
from biased_mppi.experiments.store import ResultsError, ResultsStore, ResultsWriteError, read_header, run_key

__all__ = ["run_campaign", "open_results", "settings_conflict", "merge_results", "CampaignInterrupted",
           "SettingsMismatch"]


class CampaignInterrupted(RuntimeError):
    """Raised after Ctrl-C once the finished runs are safely on disk."""


class SettingsMismatch(ResultsError):
    """The results file holds runs made with other settings than those asked for."""


def _differences(held: dict, now: dict, limit: int = 3) -> str:
    keys = [k for k in dict.fromkeys([*held, *now]) if held.get(k, "<absent>") != now.get(k, "<absent>")]
    def shown(d, k):
        return json.dumps(d.get(k, "<absent>"))[:40]

    text = "; ".join(f"{k}: {shown(held, k)} there, {shown(now, k)} now" for k in keys[:limit])
    return text + (f"; and {len(keys) - limit} more" if len(keys) > limit else "")


def settings_conflict(store: ResultsStore, scenario: Scenario, specs: Sequence[RunSpec]) -> str | None:
    """Why the runs in ``store`` cannot be mixed with ``specs`` of ``scenario`` (None if they can): a
    method's finished runs were made with a ``config`` (K aside) other than ``scenario.describe`` now."""
    def settings(config):
        return {k: v for k, v in json.loads(json.dumps(config or {})).items() if k != "K"}

    held: dict[str, dict[str, dict]] = {}  # method -> {canonical settings: settings}, each distinct one once
    for row in store.rows:
        config = settings(row.get("config"))
        held.setdefault(row["method"], {}).setdefault(json.dumps(config, sort_keys=True), config)
    for method, k in dict.fromkeys((s.method, s.K) for s in specs):
        now = settings(scenario.describe(method, k))
        for config in held.get(method, {}).values():
            if config != now:
                return f"its {method} runs were made with other settings ({_differences(config, now)})"
    return None


def open_results(path: str | Path, scenario: Scenario, factory: ScenarioFactory, options: dict,
                 specs: Sequence[RunSpec] = (), read_only: bool = False) -> ResultsStore:
    """The results store at ``path`` for ``specs`` of ``scenario`` (made by ``factory(**options)``),
    created or resumed (read_only: neither, for a dry run: ``ResultsStore``), its rows read with the
    factory's ``legacy_methods`` renamed (``contract.legacy_methods``). Raises ``ResultsError`` for a
    foreign or corrupt file and ``SettingsMismatch`` (one line, saying how to proceed) when its runs were
    made with other options or settings."""
    path = Path(path)
    store = ResultsStore(path, scenario.name, meta={"options": options}, read_only=read_only,
                         aliases=legacy_methods(factory))
    held = store.header.get("options", {})
    why = None
    if not same_options(factory, held, options):
        why = f"{path} holds runs made with options {json.dumps(held)}, not {json.dumps(options)}"
    elif reason := settings_conflict(store, scenario, specs):
        why = f"{path}: {reason}"
    if why:
        store.close()  # a refused writer lets go of the folder at once
        raise SettingsMismatch(f"{why}; choose another --out (or delete the folder to start over)")
    return store


def run_campaign(
    factory: ScenarioFactory,
    options: dict,
    specs: Sequence[RunSpec],
    store: ResultsStore,
    jobs: int = 1,
    on_row: Callable[[dict, int, int], None] | None = None,
    executor: Executor | None = None,
) -> list[dict]:
    """Run every spec not yet in ``store`` on ``factory(**options)``; returns the rows written now.

    jobs: worker processes of the default local executor (1 runs in this process). executor: an
    ``executors.Executor`` (e.g. ``RayExecutor``) instead; the caller closes it. on_row(row, done,
    total) is called after each row is on disk (the CLI's progress bar).
    """
    pending = [s for s in specs if not store.done(run_key(s._asdict()))]
    written: list[dict] = []
    total = len(pending)
    if not pending:
        return written
    executor = executor or LocalExecutor(jobs)
    rows = executor.rows(factory, options, pending)
    try:
        for row in rows:
            try:
                store.append(row)
            except ResultsWriteError as e:
                rows.close()  # stop the workers: nothing more can be stored
                rescued = store.rescue([e.row])
                where = (f"that run's row was saved in {rescued} (gather it: biased-mppi merge {rescued} --into "
                         f"{store.path.parent})" if rescued else "that run's row could not be saved anywhere")
                raise ResultsWriteError(f"{e}; {len(written)} runs of this session are saved, {where}; fix the "
                                        "folder (free space), then run the same command to resume", e.row) from None
            written.append(row)
            if on_row:
                on_row(row, len(written), total)
    except KeyboardInterrupt:
        rows.close()  # stops the workers; the finished runs are on disk
        raise CampaignInterrupted(f"interrupted after {len(written)} of {total} runs") from None
    finally:
        rows.close()
    return written


def _specs_of(rows: Sequence[dict]) -> list[RunSpec]:
    return [RunSpec(r["scenario"], r["method"], r["K"], r["seed"]) for r in rows]


def merge_results(dest: str | Path, sources: Sequence[str | Path], experiments: dict) -> tuple[int, int]:
    """Append to the results file ``dest`` every run of the results files ``sources`` that it does not hold
    (campaigns of one grid run on several machines or in several processes, then gathered); returns (runs
    added, runs already there). ``experiments``: {name: ``paper.registry.Experiment``-like, with ``factory``}.

    Nothing is written unless every source can be merged: each must hold the same experiment with the same
    options as ``dest`` (``dest`` is created with a source's header when missing), and every row of every
    file must have been made with the settings the scenario would run now (``open_results``'s check), so the
    merged file is what one campaign would have written. A run in ``dest`` and in a source is kept once (the
    one in ``dest``). Raises ``ResultsError`` / ``SettingsMismatch`` (one line) otherwise."""
    dest = Path(dest)
    sources = [Path(src) for src in sources]
    for src in sources:
        if not src.is_file():
            raise ResultsError(f"{src}: no such results file")
        if src.resolve() == dest.resolve():
            raise ResultsError(f"{src} is the destination itself")
    names = {read_header(src).get("experiment") for src in sources}
    if dest.is_file():
        names.add(read_header(dest).get("experiment"))
    if len(names) != 1:
        raise ResultsError(f"these files hold results of different experiments ({sorted(names)}); merge one at a time")
    name = names.pop()
    if name not in experiments:
        raise ResultsError(f"unknown experiment {name!r}; choose from {sorted(experiments)}")
    factory = experiments[name].factory()
    aliases = legacy_methods(factory)  # a source's legacy rows go to dest as dest names that method
    # read-only: a source is never changed (a torn last line, a run in flight, is left to its campaign)
    opened = [(src, ResultsStore(src, name, read_only=True, aliases=aliases)) for src in sources]
    held = ResultsStore(dest, name, aliases=aliases) if dest.is_file() else None
    options = held.header.get("options", {}) if held else opened[0][1].header.get("options", {})
    scenario = factory(**options)
    stores, specs = [], []
    for src, store in opened:
        theirs = store.header.get("options", {})
        if not same_options(factory, theirs, options):
            raise SettingsMismatch(f"{src} holds runs made with options {json.dumps(theirs)}, {dest} with "
                                   f"{json.dumps(options)}: they cannot be merged")
        why = settings_conflict(store, scenario, _specs_of(store.rows))
        if why:
            raise SettingsMismatch(f"{src}: {why}; it cannot be merged")
        stores.append(store)
        specs += _specs_of(store.rows)
    if held is not None:
        why = settings_conflict(held, scenario, specs + _specs_of(held.rows))
        if why:
            raise SettingsMismatch(f"{dest}: {why}; nothing was merged")
    target = held or ResultsStore(dest, name, meta={"options": options}, aliases=aliases)
    added = skipped = 0
    with target:  # the destination's writer until every row is in
        for store in stores:
            for row in store.rows:
                if target.done(run_key(row)):
                    skipped += 1
                    continue
                target.append(row)
                added += 1
    return added, skipped

