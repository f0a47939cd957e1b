"""The results committed under results/ re-render from their files alone: no episode is simulated."""

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.scenarios.crossing import CrossingScenario

RESULTS = Path(__file__).resolve().parents[2] / "results"


def _no_simulation(*args, **kwargs):
    raise AssertionError("the report simulated an episode; it must redraw from replay.npz")


@pytest.mark.parametrize("experiment", ["crossing", "crossing-authors-costs"])
def test_committed_results_rerender_without_simulating(experiment, tmp_path, monkeypatch):
    source = RESULTS / experiment
    assert (source / "results.jsonl").is_file() and (source / "replay.npz").is_file(), \
        f"{source} must hold the committed campaign (results.jsonl) and its replayed runs (replay.npz)"
    folder = tmp_path / experiment
    shutil.copytree(source, folder)
    for figure in folder.glob("*.png"):
        figure.unlink()
    (folder / "table.md").unlink()
    monkeypatch.setattr(CrossingScenario, "episode_fn", _no_simulation)
    res = CliRunner().invoke(app, ["report", str(folder)])
    assert res.exit_code == 0, res.output
    table = (folder / "table.md").read_text()
    assert "Biased-IA-MPPI" in table and "| 2000 |" in table  # every K of the paper's Table I
    assert (folder / "crossing.png").stat().st_size > 20_000
    # The same rows give the same table as the committed one.
    assert table == (source / "table.md").read_text()


def test_committed_canal_results_rerender_without_simulating(tmp_path, monkeypatch):
    from biased_mppi.scenarios.canal import CanalScenario

    source = RESULTS / "canal"
    assert (source / "results.jsonl").is_file() and (source / "replay.npz").is_file(), \
        f"{source} must hold the committed campaign (results.jsonl) and its replayed runs (replay.npz)"
    folder = tmp_path / "canal"
    shutil.copytree(source, folder)
    for figure in folder.glob("*.png"):
        figure.unlink()
    (folder / "table.md").unlink()
    monkeypatch.setattr(CanalScenario, "episode_fn", _no_simulation)
    res = CliRunner().invoke(app, ["report", str(folder)])
    assert res.exit_code == 0, res.output
    table = (folder / "table.md").read_text()
    assert "Biased-IA-MPPI" in table and "ablation" in table
    assert (folder / "canal.png").stat().st_size > 20_000
    assert table == (source / "table.md").read_text()
