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
