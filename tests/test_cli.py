"""The command line: the demo writes its figure; bad arguments give one clear line."""

import json

from typer.testing import CliRunner

from biased_mppi.cli import app

runner = CliRunner()


def flat(output: str) -> str:
    """The output with rich's box characters and line wrapping removed."""
    return " ".join(output.replace("│", " ").replace("╭", " ").replace("╰", " ").replace("─", " ").split())


def test_demo_writes_a_figure(tmp_path):
    out = tmp_path / "demo.png"
    res = runner.invoke(app, ["demo", "--out", str(out), "--runs", "2", "--steps", "40", "--samples", "8"])
    assert res.exit_code == 0, res.output
    assert out.exists() and out.stat().st_size > 10_000
    assert "biased" in res.output and "classic" in res.output


def test_demo_rejects_a_directory_as_output(tmp_path):
    res = runner.invoke(app, ["demo", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "is a directory" in flat(res.output)


def test_bench_json(tmp_path):
    res = runner.invoke(app, ["bench", "--samples", "16", "--modes", "biased", "--warmup", "2", "--timed", "5",
                              "--json", "--json-file", str(tmp_path / "b.json")])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output.strip().splitlines()[-1])
    assert data["lib"] == "biased_mppi" and data["rows"][0]["K"] == 16 and data["rows"][0]["median_ms"] > 0
    assert json.loads((tmp_path / "b.json").read_text())["rows"][0]["mode"] == "biased"


def test_bench_rejects_bad_samples():
    res = runner.invoke(app, ["bench", "--samples", "10,abc"])
    assert res.exit_code != 0 and "comma-separated integers" in flat(res.output)
    res = runner.invoke(app, ["bench", "--modes", "fancy"])
    assert res.exit_code != 0 and "unknown mode" in flat(res.output)
