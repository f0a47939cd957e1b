"""Campaigns: resumable results, interruption, corrupt and foreign files, summaries."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from biased_mppi.experiments import ResultsError, ResultsStore, grid, run_campaign
from biased_mppi.experiments.worker import machine
from biased_mppi.paper.reports.stats import markdown_table, mann_whitney_less

HERE = Path(__file__).resolve().parent
from toy_scenario import ToyScenario  # noqa: E402  (tests/experiments is on sys.path)

TOY = ToyScenario


def strip(rows):
    return sorted(({k: v for k, v in r.items() if k not in ("wall_s", "peak_rss_mb")} for r in rows),
                  key=lambda r: (r["method"], str(r["K"]), r["seed"]))


def specs_for(options=None, runs=4):
    return grid(TOY(**(options or {})), ["good", "bad", "fixed"], [10, 20], range(runs))


def test_grid_layout_and_unknown_methods():
    specs = specs_for()
    assert len(specs) == 2 * 2 * 4 + 4  # 'fixed' takes no K: once per seed
    assert {s.K for s in specs if s.method == "fixed"} == {None}
    with pytest.raises(ValueError, match="unknown method"):
        grid(TOY(), ["nope"], [10], range(2))


def test_campaign_writes_rows_and_resumes_without_redoing(tmp_path):
    store = ResultsStore(tmp_path / "r.jsonl", "toy")
    specs = specs_for()
    first = run_campaign(TOY, {}, specs[:7], store, jobs=1)
    assert len(first) == 7
    store2 = ResultsStore(tmp_path / "r.jsonl", "toy")  # reopen: as after a restart
    assert len(store2.rows) == 7
    rest = run_campaign(TOY, {}, specs, store2, jobs=1)
    assert len(rest) == len(specs) - 7
    again = run_campaign(TOY, {}, specs, ResultsStore(tmp_path / "r.jsonl", "toy"), jobs=1)
    assert again == []
    lines = (tmp_path / "r.jsonl").read_text().splitlines()
    assert len(lines) == 1 + len(specs)
    keys = [(r["method"], r["K"], r["seed"]) for r in map(json.loads, lines[1:])]
    assert len(set(keys)) == len(keys)
    row = json.loads(lines[1])
    assert {"scenario", "method", "K", "seed", "total_cost", "config", "version", "machine"} <= set(row)
    assert row["machine"] == machine() and "jaxlib" in row["machine"]  # the CPU and jaxlib the run was made with


def test_parallel_equals_serial(tmp_path):
    specs = specs_for(runs=3)
    serial = run_campaign(TOY, {}, specs, ResultsStore(tmp_path / "a.jsonl", "toy"), jobs=1)
    parallel = run_campaign(TOY, {}, specs, ResultsStore(tmp_path / "b.jsonl", "toy"), jobs=2)
    assert strip(serial) == strip(parallel)


SCRIPT = """
import signal
import sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C works even if started as a background job
sys.path.insert(0, {here!r})
from biased_mppi.experiments import ResultsStore, grid, run_campaign
from toy_scenario import ToyScenario
specs = grid(ToyScenario(delay=0.5), ["good", "bad", "fixed"], [10, 20], range(4))
run_campaign(ToyScenario, {{"delay": 0.5}}, specs, ResultsStore({path!r}, "toy"), jobs={jobs})
"""


@pytest.mark.parametrize("sig, jobs", [(signal.SIGKILL, 1), (signal.SIGINT, 2)])
def test_interrupted_campaign_resumes_with_identical_results(tmp_path, sig, jobs):
    path = tmp_path / "r.jsonl"
    code = SCRIPT.format(here=str(HERE), path=str(path), jobs=jobs)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline:
        if path.exists() and len(path.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    proc.send_signal(sig)
    proc.wait(timeout=60)
    before = ResultsStore(path, "toy").rows
    assert 3 <= len(before) < 20, len(before)
    specs = specs_for({"delay": 0.0})
    run_campaign(TOY, {"delay": 0.0}, specs, ResultsStore(path, "toy"), jobs=1)
    after = ResultsStore(path, "toy").rows
    assert len(after) == len(specs) and len({(r["method"], r["K"], r["seed"]) for r in after}) == len(specs)
    reference = run_campaign(TOY, {"delay": 0.0}, specs, ResultsStore(tmp_path / "ref.jsonl", "toy"), jobs=1)
    finished = {(r["method"], r["K"], r["seed"]) for r in before}
    ref_by_key = {(r["method"], r["K"], r["seed"]): r for r in strip(reference)}
    for r in strip(after):
        key = (r["method"], r["K"], r["seed"])
        assert r["total_cost"] == ref_by_key[key]["total_cost"]
        if key in finished:
            assert r["config"]["delay"] == 0.5  # finished runs were kept, not redone


def test_damaged_and_foreign_results_files_are_reported(tmp_path):
    path = tmp_path / "r.jsonl"
    store = ResultsStore(path, "toy")
    run_campaign(TOY, {}, specs_for(runs=1)[:3], store, jobs=1)
    original = path.read_text()
    lines = original.splitlines()
    path.write_text("\n".join(lines[:2] + ["{not json"] + lines[2:]) + "\n")
    with pytest.raises(ResultsError, match="line 3 is corrupt"):
        ResultsStore(path, "toy")
    assert "{not json" in path.read_text()  # never rewritten
    path.write_text(original)
    with pytest.raises(ResultsError, match="experiment 'toy', not 'pendulum'"):
        ResultsStore(path, "pendulum")
    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ResultsError, match="not a biased-mppi-results file"):
        ResultsStore(foreign, "toy")
    path.write_text(original + lines[-1] + "\n")  # a second copy of a run
    with pytest.raises(ResultsError, match="repeats run"):
        ResultsStore(path, "toy")


def test_torn_last_line_is_cut_and_redone(tmp_path):
    path = tmp_path / "r.jsonl"
    run_campaign(TOY, {}, specs_for(runs=1)[:3], ResultsStore(path, "toy"), jobs=1)
    with open(path, "a") as f:
        f.write('{"scenario": "toy", "method": "go')
    store = ResultsStore(path, "toy")
    assert store.torn_tail is not None and len(store.rows) == 3
    assert path.read_text().endswith("\n")
    run_campaign(TOY, {}, specs_for(runs=1), store, jobs=1)
    assert len(ResultsStore(path, "toy").rows) == len(specs_for(runs=1))


def test_markdown_table_and_mann_whitney(tmp_path):
    store = ResultsStore(tmp_path / "r.jsonl", "toy")
    rows = run_campaign(TOY, {}, specs_for(runs=12), store, jobs=1)
    table = markdown_table(rows, ["total_cost"], ["ok"], test_metric="total_cost", method="good",
                           baselines=["bad", "fixed"])
    assert "| good | 10 | 12 |" in table and "| fixed | - | 12 |" in table
    assert mann_whitney_less([0, 1, 2, 3, 4, 5], [10, 11, 12, 13, 14, 15]) < 0.01
    assert mann_whitney_less([10, 11, 12, 13], [0, 1, 2, 3]) > 0.9
    assert "p = " in table.split("Mann-Whitney")[1]


class _Entry:
    """The part of a registry entry ``merge_results`` reads."""

    @staticmethod
    def factory():
        return TOY


def test_merge_gathers_campaigns_run_apart_into_what_one_campaign_writes(tmp_path):
    from biased_mppi.experiments.campaign import merge_results, open_results

    specs = specs_for(runs=4)
    reference = run_campaign(TOY, {}, specs, open_results(tmp_path / "ref.jsonl", TOY(), TOY, {}), jobs=1)
    # two machines, two halves of the grid (seeds 0-1 and 1-3: seed 1 on both)
    a = [s for s in specs if s.seed <= 1]
    b = [s for s in specs if s.seed >= 1]
    run_campaign(TOY, {}, a, open_results(tmp_path / "a" / "results.jsonl", TOY(), TOY, {}, a), jobs=1)
    run_campaign(TOY, {}, b, open_results(tmp_path / "b" / "results.jsonl", TOY(), TOY, {}, b), jobs=1)
    dest = tmp_path / "all" / "results.jsonl"
    added, skipped = merge_results(dest, [tmp_path / "a" / "results.jsonl", tmp_path / "b" / "results.jsonl"],
                                   {"toy": _Entry})
    assert (added, skipped) == (len(specs), len([s for s in specs if s.seed == 1]))
    merged = ResultsStore(dest, "toy")
    assert strip(merged.rows) == strip(reference) and merged.header["options"] == {}
    assert merge_results(dest, [tmp_path / "a" / "results.jsonl"], {"toy": _Entry}) == (0, len(a))  # idempotent
    # a source whose campaign is mid-write (a torn last line) is merged as it stands, and left untouched
    source = tmp_path / "b" / "results.jsonl"
    torn = source.read_bytes() + b'{"scenario": "toy", "meth'
    source.write_bytes(torn)
    assert merge_results(dest, [source], {"toy": _Entry}) == (0, len(b)) and source.read_bytes() == torn
    # the merged folder resumes like any other: nothing left to run
    assert run_campaign(TOY, {}, specs, open_results(dest, TOY(), TOY, {}, specs), jobs=1) == []


def test_merge_refuses_other_options_other_settings_and_other_experiments_writing_nothing(tmp_path):
    from biased_mppi.experiments.campaign import SettingsMismatch, merge_results, open_results

    specs = specs_for(runs=1)
    here = tmp_path / "here.jsonl"
    run_campaign(TOY, {}, specs, open_results(here, TOY(), TOY, {}, specs), jobs=1)
    slow = tmp_path / "slow.jsonl"
    run_campaign(TOY, {"delay": 0.001}, specs[:2], open_results(slow, TOY(delay=0.001), TOY, {"delay": 0.001}),
                 jobs=1)
    dest = tmp_path / "dest.jsonl"
    with pytest.raises(SettingsMismatch, match=r'options \{"delay": 0.001\}.*cannot be merged'):
        merge_results(dest, [here, slow], {"toy": _Entry})
    assert not dest.exists()  # nothing written, not even a header
    # same header options, but a row made with other settings (its config says delay 0.5)
    tampered = tmp_path / "tampered.jsonl"
    lines = here.read_text().splitlines()
    row = json.loads(lines[1])
    row["config"]["delay"] = 0.5
    row["seed"] = 99
    tampered.write_text("\n".join([lines[0], json.dumps(row)]) + "\n")
    with pytest.raises(SettingsMismatch, match="other settings.*cannot be merged"):
        merge_results(dest, [here, tampered], {"toy": _Entry})
    assert not dest.exists()
    foreign = tmp_path / "foreign.jsonl"
    foreign.write_text(lines[0].replace('"toy"', '"pendulum"') + "\n")
    with pytest.raises(ResultsError, match="different experiments"):
        merge_results(dest, [here, foreign], {"toy": _Entry})
    with pytest.raises(ResultsError, match="no such results file"):
        merge_results(dest, [tmp_path / "missing.jsonl"], {"toy": _Entry})
    with pytest.raises(ResultsError, match="the destination itself"):
        merge_results(here, [here], {"toy": _Entry})
