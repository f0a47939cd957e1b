"""The results committed under results/ re-render from their files alone: no episode is simulated."""

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.paper.scenarios.crossing import CrossingScenario

RESULTS = Path(__file__).resolve().parents[2] / "results"


def _no_simulation(*args, **kwargs):
    raise AssertionError("the report simulated an episode; it must redraw from replay.npz")


def _rerender(experiment: str, scenario_class, tmp_path, monkeypatch) -> tuple[Path, str]:
    """Copy results/<experiment>, delete its table and figures, re-render with ``report`` while any
    simulation fails the test; returns (the copy, its new table.md)."""
    source = RESULTS / experiment
    replay = "influence.npz" if experiment == "pendulum" else "replay.npz"
    assert (source / "results.jsonl").is_file() and (source / replay).is_file(), \
        f"{source} must hold the committed campaign (results.jsonl) and its replayed runs ({replay})"
    folder = tmp_path / experiment
    shutil.copytree(source, folder)
    for figure in folder.glob("*.png"):
        figure.unlink()
    (folder / "table.md").unlink()
    monkeypatch.setattr(scenario_class, "episode_fn", _no_simulation)
    res = CliRunner().invoke(app, ["report", str(folder), "--frames", "2"])  # the GIFs are not what is checked
    assert res.exit_code == 0, res.output
    table = (folder / "table.md").read_text()
    assert table == (source / "table.md").read_text()  # the same rows give the same table as the committed one
    return folder, table


@pytest.mark.parametrize("experiment", ["crossing", "crossing-authors-costs", "crossing-from-rest"])
def test_committed_results_rerender_without_simulating(experiment, tmp_path, monkeypatch):
    folder, table = _rerender(experiment, CrossingScenario, tmp_path, monkeypatch)
    assert "Biased-IA-MPPI" in table and "| 2000 |" in table  # every K of the paper's Table I
    assert (folder / "crossing.png").stat().st_size > 20_000


def test_committed_canal_results_rerender_without_simulating(tmp_path, monkeypatch):
    from biased_mppi.paper.scenarios.canal import CanalScenario

    folder, table = _rerender("canal", CanalScenario, tmp_path, monkeypatch)
    assert "Biased-IA-MPPI" in table and "ablation" in table
    assert (folder / "canal.png").stat().st_size > 20_000


def test_committed_pendulum_results_rerender_without_simulating(tmp_path, monkeypatch):
    from biased_mppi.paper.scenarios.qube import QubeScenario

    folder, table = _rerender("pendulum", QubeScenario, tmp_path, monkeypatch)
    assert "| 1000 | 50 |" in table and "Mann-Whitney" in table  # every K of the paper, 50 runs each
    assert (folder / "boxplots.png").stat().st_size > 20_000 and (folder / "influence.png").stat().st_size > 20_000
