"""The experiment registry drives the CLI and `reproduce`: a toy experiment registered here gets its campaign
command (with its own option) and is reproduced and reported like the paper's."""

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.cli import make_app
from biased_mppi.paper import registry

sys.path.insert(0, str(Path(__file__).parent / "experiments"))
from toy_scenario import toy_experiment  # noqa: E402


@pytest.fixture
def toy():
    experiment = registry.register(toy_experiment())
    yield experiment
    registry.unregister("toy")


def test_a_registered_experiment_gets_a_campaign_command(toy, tmp_path):
    runner = CliRunner()
    app = make_app()
    res = runner.invoke(app, ["--help"])
    assert "toy" in res.output
    res = runner.invoke(app, ["toy", "--help"])
    assert "--delay" in res.output and "[default: 3" in res.output  # its own option; runs from the full preset
    out = tmp_path / "toy"
    res = runner.invoke(app, ["toy", "--out", str(out), "--runs", "2", "--jobs", "1", "--no-estimate"])
    assert res.exit_code == 0, res.output
    lines = (out / "results.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["experiment"] == "toy" and len(lines) == 1 + 2 * 2 + 2  # good at K 10, 20; fixed
    assert "| good | 10 | 0 |" in (out / "table.md").read_text()
    # its own option reaches the scenario, and a folder made without it refuses it
    res = runner.invoke(app, ["toy", "--out", str(out), "--runs", "2", "--delay", "0.01", "--no-estimate"])
    assert res.exit_code == 2 and "choose another --out" in res.output


def test_a_registered_experiment_is_reproduced_and_reported(toy, tmp_path):
    res = CliRunner().invoke(make_app(), ["reproduce", "--tiny", "--only", "toy", "--jobs", "1",
                                          "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    md = (tmp_path / "report.md").read_text()
    assert "## 1. A toy experiment (paper nowhere)" in md and "4 toy runs." in md
    res = CliRunner().invoke(make_app(), ["reproduce", "--tiny", "--only", "nope", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "unknown experiment" in res.output


def test_merge_gathers_a_registered_experiments_campaigns_and_report_draws_the_merged_folder(toy, tmp_path):
    runner, app = CliRunner(), make_app()
    for seeds, folder in ((1, "a"), (2, "b")):  # seed 0 in both
        res = runner.invoke(app, ["toy", "--out", str(tmp_path / folder), "--runs", str(seeds), "--jobs", "1",
                                  "--no-estimate"])
        assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["merge", str(tmp_path / "a"), str(tmp_path / "b" / "results.jsonl"),
                              "--into", str(tmp_path / "all")])
    assert res.exit_code == 0, res.output
    flat = " ".join(res.output.split())
    assert "6 runs added" in flat and "3 already there" in flat and "biased-mppi report" in flat
    res = runner.invoke(app, ["report", str(tmp_path / "all")])
    assert res.exit_code == 0, res.output
    assert "| good | 20 | 1 |" in (tmp_path / "all" / "table.md").read_text()
    res = runner.invoke(app, ["toy", "--out", str(tmp_path / "slow"), "--runs", "1", "--delay", "0.001",
                              "--no-estimate"])
    res = runner.invoke(app, ["merge", str(tmp_path / "slow"), "--into", str(tmp_path / "all")])
    assert res.exit_code == 2 and "cannot be merged" in " ".join(res.output.split()) and "Traceback" not in res.output


def test_a_folder_is_up_to_date_by_the_content_of_what_it_was_drawn_from(toy, tmp_path):
    """The campaign records the digests of its inputs and outputs (``drawn.json``): times alone (a fresh clone)
    do not make it stale, a changed table or results file does, and ``report`` draws it again."""
    import os

    from biased_mppi.paper.reproduce import DRAWN, _sections, up_to_date

    runner, app = CliRunner(), make_app()
    out = tmp_path / "toy"
    res = runner.invoke(app, ["toy", "--out", str(out), "--runs", "1", "--jobs", "1", "--no-estimate"])
    assert res.exit_code == 0, res.output
    record = json.loads((out / DRAWN).read_text())
    assert set(record["inputs"]) == {"results.jsonl"} and "table.md" in record["outputs"]
    fresh = lambda: [up_to_date(s) for s in _sections(out)[0]]  # noqa: E731
    assert fresh() == [True]
    os.utime(out / "results.jsonl", ns=(4 * 10**18, 4 * 10**18))  # newer than every output, the same content
    assert fresh() == [True]
    (out / "table.md").write_text("edited by hand\n")
    assert fresh() == [False]
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    assert fresh() == [True] and "edited by hand" not in (out / "table.md").read_text()
    lines = (out / "results.jsonl").read_text().splitlines()
    (out / "results.jsonl").write_text("\n".join(lines[:-1]) + "\n")  # a run less: drawn from other rows
    assert fresh() == [False]
