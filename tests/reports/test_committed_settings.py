"""Every committed results folder can be resumed: its header's options and every row's saved settings agree
with what the code would run now (otherwise `open_results` refuses it, and a reproduction of the paper's
size could no longer be extended). A change that alters what runs shows up here first."""

import json
import shutil
from pathlib import Path

import pytest

from biased_mppi.experiments.campaign import open_results
from biased_mppi.experiments.contract import grid
from biased_mppi.experiments.store import loads_line
from biased_mppi.paper.registry import EXPERIMENTS

RESULTS = Path(__file__).resolve().parents[2] / "results"
FOLDERS = sorted(p.parent for p in RESULTS.rglob("results.jsonl"))


@pytest.mark.parametrize("folder", FOLDERS, ids=[str(f.relative_to(RESULTS)) for f in FOLDERS])
def test_committed_results_agree_with_what_would_run_now(folder, tmp_path):
    copy = tmp_path / "results.jsonl"
    shutil.copy(folder / "results.jsonl", copy)  # open_results may cut a torn tail: never on the original
    lines = copy.read_text().splitlines()
    header = json.loads(lines[0])
    experiment = EXPERIMENTS[header["experiment"]]
    options = header.get("options", {})
    rows = [loads_line(line) for line in lines[1:]]
    scenario = experiment.build(options)
    methods = sorted({r["method"] for r in rows})
    ks = sorted({r["K"] for r in rows if r["K"] is not None})
    specs = grid(scenario, methods, ks, range(1))
    store = open_results(copy, scenario, experiment.factory(), options, specs)  # raises SettingsMismatch
    assert len(store.rows) == len(rows)


def test_the_committed_results_are_the_reproduction_folder_reproduce_full_resumes(tmp_path):
    """`biased-mppi reproduce --full --out results` finds every experiment's committed folder (none is
    created anew) and has nothing left to run but the canal's K = 2000, which is being filled in."""
    from biased_mppi.paper.reproduce import plan

    for path in RESULTS.rglob("results.jsonl"):  # a copy: planning creates the files of missing folders
        target = tmp_path / path.relative_to(RESULTS)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, target)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("results.jsonl"))
    items = plan(tmp_path, "full")
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("results.jsonl")) == before
    assert {item.name for item in items} == set(EXPERIMENTS)
    pending = {item.name: [s for s in item.specs if not item.store.done((s.scenario, s.method, s.K, s.seed))]
               for item in items}
    assert all(not specs for name, specs in pending.items() if name != "canal"), pending
    assert all(s.K == 2000 for s in pending["canal"])
