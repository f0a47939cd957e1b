"""Every committed results folder can be resumed: its header's options and every row's saved settings agree
with what the code would run now (otherwise `open_results` refuses it, and a reproduction of the paper's
size could no longer be extended). A change that alters what runs shows up here first."""

import json
from pathlib import Path

import pytest

from biased_mppi.experiments.campaign import open_results
from biased_mppi.experiments.contract import grid
from biased_mppi.experiments.store import loads_line
from biased_mppi.paper.registry import EXPERIMENTS

RESULTS = Path(__file__).resolve().parents[2] / "results"
FOLDERS = sorted(p.parent for p in RESULTS.rglob("results.jsonl"))


@pytest.mark.parametrize("folder", FOLDERS, ids=[str(f.relative_to(RESULTS)) for f in FOLDERS])
def test_committed_results_agree_with_what_would_run_now(folder):
    path = folder / "results.jsonl"
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    experiment = EXPERIMENTS[header["experiment"]]
    options = header.get("options", {})
    rows = [loads_line(line) for line in lines[1:]]
    scenario = experiment.build(options)
    legacy = experiment.legacy_methods()  # a folder from before a rename: its methods by their current names
    methods = sorted({legacy.get(r["method"], r["method"]) for r in rows})
    ks = sorted({r["K"] for r in rows if r["K"] is not None})
    specs = grid(scenario, methods, ks, range(1))
    # raises SettingsMismatch; read-only: a torn tail would be reported, never cut from the committed file
    store = open_results(path, scenario, experiment.factory(), options, specs, read_only=True)
    assert len(store.rows) == len(rows) and store.torn_tail is None


def test_the_committed_results_are_the_reproduction_folder_reproduce_full_resumes():
    """`biased-mppi reproduce --full --out results` finds every experiment's committed folder (none is
    created anew) and has nothing left to run: the committed reproduction is complete. Planned read-only,
    as `--dry-run` does: not a committed file is touched."""
    from biased_mppi.paper.reproduce import plan

    before = {p: p.stat().st_mtime_ns for p in RESULTS.rglob("results.jsonl")}
    items = plan(RESULTS, "full", read_only=True)
    assert {p: p.stat().st_mtime_ns for p in RESULTS.rglob("results.jsonl")} == before
    assert {item.name for item in items} == set(EXPERIMENTS)
    assert all(item.store.path in before for item in items)  # every experiment's folder is a committed one
    pending = {item.name: item.pending for item in items}
    assert not any(pending.values()), pending
