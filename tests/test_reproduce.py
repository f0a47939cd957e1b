"""`biased-mppi reproduce` and `report`: a tiny reproduction end to end, resumption, re-rendering from the
results files alone, and the report's Markdown -> HTML converter."""

import json
import math
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.cli import app
from biased_mppi.experiments.store import loads_line
from biased_mppi.paper.registry import EXPERIMENTS
from biased_mppi.paper.reports.html import markdown_to_html

runner = CliRunner()

TABLES_AND_FIGURES = {
    "pendulum": ["table.md", "boxplots.png", "influence.png"],
    "thrown-box": ["table.md", "fig8.png", "run_biased.gif", "run_mppi.gif"],
    "crossing": ["table.md", "crossing.png", "run_biased.gif", "run_ia-mppi.gif"],
    "canal": ["table.md", "canal.png", "run_biased.gif", "run_ia-mppi.gif"],
}
SAVES_REPLAY_DATA = ("pendulum", "thrown-box", "canal")  # their figures re-render without any simulation
RENDERED = [(name, f) for name, files in TABLES_AND_FIGURES.items() for f in files]


def sub(name: str, preset: str = "tiny") -> str:
    """The experiment's folder in a reproduction (the thrown box: one per sampling, thrown-box/white)."""
    return EXPERIMENTS[name].folder_name(EXPERIMENTS[name].presets[preset].options)


def flat(output: str) -> str:
    return " ".join(output.replace("│", " ").split())


def rows_of(path):
    return [loads_line(line) for line in path.read_text().splitlines()[1:]]


def forbid_simulation(monkeypatch):
    """Any episode or campaign run raises."""
    from biased_mppi.experiments import worker
    from biased_mppi.paper.scenarios.canal import CanalScenario
    from biased_mppi.paper.scenarios.crossing import CrossingScenario
    from biased_mppi.paper.scenarios.qube import QubeScenario
    from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario

    def boom(*args, **kwargs):
        raise AssertionError("an episode was run")

    for cls in (QubeScenario, ThrownBoxScenario, CrossingScenario, CanalScenario):
        monkeypatch.setattr(cls, "episode_fn", boom)
    monkeypatch.setattr(worker.Worker, "run", boom)


GOLDEN = Path(__file__).parent / "data" / "golden_tiny_rows.json"
VOLATILE = ("wall_s", "peak_rss_mb", "version", "machine")


def same_value(a, b, path=""):
    """Equal, with floats to 1e-4 relative (another CPU may round differently) and NaN equal to NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), (path, sorted(set(a) ^ set(b)))
        for k in a:
            same_value(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            same_value(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert isinstance(a, (int, float)) and isinstance(b, (int, float)), (path, a, b)
        assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-4, abs=1e-6), (path, a, b)
    else:
        assert a == b, (path, a, b)


def assert_rows_unchanged(out):
    """The same seeds give the same rows (settings included) as before the experiment-layer redesign."""
    golden = json.loads(GOLDEN.read_text())["experiments"]
    assert set(golden) == set(TABLES_AND_FIGURES)
    for name, want in golden.items():
        path = out / sub(name) / "results.jsonl"
        header = json.loads(path.read_text().splitlines()[0])
        assert header["options"] == want["header"]["options"], name
        got = sorted(({k: v for k, v in r.items() if k not in VOLATILE} for r in rows_of(path)),
                     key=lambda r: (r["method"], r["K"] or 0, r["seed"]))
        same_value(got, want["rows"], name)


@pytest.mark.integration
def test_tiny_reproduction_end_to_end_resumes_and_rerenders_from_results(tmp_path, monkeypatch):
    out = tmp_path / "repro"
    args = ["reproduce", "--tiny", "--jobs", "1", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert set(TABLES_AND_FIGURES) <= set(EXPERIMENTS)  # every implemented experiment is checked here
    for name, f in RENDERED:
        assert (out / sub(name) / f).is_file() and (out / sub(name) / f).stat().st_size > 500, (name, f)
    md = (out / "report.md").read_text()
    total = sum(len(rows_of(out / sub(name) / "results.jsonl")) for name in TABLES_AND_FIGURES)
    assert "Tiny run" in md and f"{total} runs" in md
    assert "6/10" in md and "0/10" in md  # the paper's numbers beside ours
    assert "Table II" in md and "Herengracht" in md and "40/46/49/50/49" in md  # the canal, the paper's numbers
    assert "Not implemented yet" not in md  # every experiment of the paper
    assert "jax " in md and "CPUs" in md and "seeds 0" in md
    for name, f in RENDERED:
        if not f.endswith(".md"):
            assert f"]({sub(name)}/{f})" in md
    html = (out / "report.html").read_text()
    # still figures embedded, animations referenced by their path beside the report
    assert html.count("data:image/png;base64,") == sum(f.endswith("png") for _, f in RENDERED)
    assert "data:image/gif" not in html
    for name, f in RENDERED:
        if f.endswith(".gif"):
            assert f'src="{sub(name)}/{f}"' in html
    assert "<table>" in html and 'src="pendulum/' not in html  # the pendulum's figures are all embedded
    assert_rows_unchanged(out)

    # Interrupted: the thrown-box file lost its last run mid-write (a kill); re-running redoes only that one.
    results = out / sub("thrown-box") / "results.jsonl"
    lines = results.read_text().splitlines(keepends=True)
    kept = lines[1]
    results.write_text("".join(lines[:2]) + lines[2][: len(lines[2]) // 2])
    pendulum_before = (out / "pendulum" / "results.jsonl").read_text()
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "1 to run" in flat(res.output)
    rows = rows_of(results)
    assert len(rows) == 2 and {(r["method"], r["seed"]) for r in rows} == {("biased", 0), ("mppi", 0)}
    assert results.read_text().splitlines(keepends=True)[1] == kept  # the finished run was kept, not redone
    assert (out / "pendulum" / "results.jsonl").read_text() == pendulum_before
    assert len(json.loads((out / "reproduction.json").read_text())["sessions"]) == 2

    # Other settings in the same folder: refused before anything runs.
    res = runner.invoke(app, ["reproduce", "--quick", "--out", str(out)])
    assert res.exit_code == 2 and "choose another --out" in flat(res.output)

    # Re-render from the saved results only: delete every table, figure and the report; nothing may run.
    for name, f in RENDERED:
        (out / sub(name) / f).unlink()
    (out / "report.md").unlink()
    (out / "report.html").unlink()
    forbid_simulation(monkeypatch)
    res = runner.invoke(app, ["report", str(out)])
    assert res.exit_code == 0, res.output
    md = (out / "report.md").read_text()
    for name, f in RENDERED:
        if f == "table.md" or name in SAVES_REPLAY_DATA:
            assert (out / sub(name) / f).is_file(), (name, f)
        else:  # no saved replay data: left alone, and the report says how to get it back
            assert (out / sub(name) / f).is_file() or f"{f} was not rendered" in md, (name, f)
    assert "Tiny run" in md and (out / "report.html").is_file()
    # One experiment's folder works too.
    res = runner.invoke(app, ["report", str(out / "pendulum")])
    assert res.exit_code == 0, res.output
    assert "## 1. Rotary" in (out / "pendulum" / "report.md").read_text()


def test_report_of_a_folder_without_results_is_one_line(tmp_path):
    res = runner.invoke(app, ["report", str(tmp_path)])
    assert res.exit_code == 2 and "no results.jsonl" in flat(res.output) and "Traceback" not in res.output
    res = runner.invoke(app, ["reproduce", "--quick", "--full", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "choose one of" in flat(res.output)


def test_markdown_to_html_tables_images_and_escaping(tmp_path):
    from PIL import Image

    Image.new("RGB", (4, 3), "red").save(tmp_path / "a.png")
    text = ("# Title <x>\n\nSome **bold** and `a<b` text\ncontinued.\n\n| k | v |\n|---|---|\n| 1 | *two* |\n\n"
            "- one\n- two\n\n![an image](a.png)\n\n![gone](missing.png)\n")
    page = markdown_to_html(text, base=tmp_path, title="t")
    assert "<h1>Title &lt;x&gt;</h1>" in page
    assert "<p>Some <strong>bold</strong> and <code>a&lt;b</code> text continued.</p>" in page
    assert "<thead><tr><th>k</th><th>v</th></tr></thead><tbody><tr><td>1</td><td><em>two</em></td></tr>" in page
    assert "<ul><li>one</li><li>two</li></ul>" in page
    assert re.search(r'<img alt="an image" src="data:image/png;base64,[A-Za-z0-9+/=]+">', page)
    assert "missing image: missing.png" in page
    # a linked suffix is referenced by its relative path instead of embedded (the top report's animations)
    Image.new("RGB", (4, 3), "blue").save(tmp_path / "run.gif")
    page = markdown_to_html("![anim](run.gif)\n\n![still](a.png)\n", base=tmp_path, linked=(".gif",))
    assert '<img alt="anim" src="run.gif">' in page and "data:image/gif" not in page
    assert re.search(r'<img alt="still" src="data:image/png;base64,', page)


@pytest.mark.parametrize("preset", ["tiny", "quick", "full"])
def test_presets_are_nested_in_size(preset):
    for experiment in EXPERIMENTS.values():
        p, full = experiment.presets[preset], experiment.presets["full"]
        assert p.runs <= full.runs and min(p.samples) >= 1
        if preset == "quick":
            assert set(p.samples) <= set(full.samples) and p.options == full.options  # --full resumes --quick


def test_the_quick_and_full_presets_get_a_finite_estimate_that_grows_with_the_grid(tmp_path):
    from biased_mppi.experiments.executors import LocalExecutor
    from biased_mppi.paper.reproduce import estimate_duration, plan

    quick = estimate_duration(plan(tmp_path / "q", "quick"), LocalExecutor(2), scale=1.0)
    full = estimate_duration(plan(tmp_path / "f", "full"), LocalExecutor(2), scale=1.0)
    assert set(quick) == set(EXPERIMENTS) == set(full)
    assert all(v > 0 for v in quick.values()) and 0 < quick.total < full.total
    assert all(full[name] >= quick[name] for name in EXPERIMENTS)
    # twice the machine time where the probe runs twice as slow
    assert estimate_duration(plan(tmp_path / "q", "quick"), LocalExecutor(2), scale=2.0).total == pytest.approx(
        2 * quick.total)


def test_a_results_tree_reports_its_folders_the_known_layout_and_each_variant_of_an_experiment(tmp_path):
    from biased_mppi.paper.reproduce import _sections, write_report

    def folder(rel, experiment, options):
        path = tmp_path / rel
        path.mkdir(parents=True)
        header = {"format": "biased-mppi-results", "format_version": 1, "experiment": experiment, "options": options}
        (path / "results.jsonl").write_text(json.dumps(header) + "\n")

    folder("thrown-box/white", "thrown-box", {"sampling": "white"})
    folder("thrown-box/knots", "thrown-box", {"sampling": "knots"})
    folder("crossing-authors-costs", "crossing", {"costs": "authors"})
    folder("crossing", "crossing", {})
    folder("elsewhere/mystery", "not-an-experiment", {})
    in_flight = tmp_path / "crossing" / "results.jsonl"  # a campaign mid-write: a report must not cut its line
    torn = in_flight.read_bytes() + b'{"scenario": "crossing", "meth'
    in_flight.write_bytes(torn)
    sections, unknown = _sections(tmp_path)
    assert unknown == []  # elsewhere/mystery is two levels down, and no registered layout: not looked at
    assert {s.folder.relative_to(tmp_path).as_posix() for s in sections} == {
        "crossing", "crossing-authors-costs", "thrown-box/white", "thrown-box/knots"}
    sections, unknown = _sections(tmp_path, recursive=True)
    assert in_flight.read_bytes() == torn
    labels = [(s.experiment.name, s.folder.relative_to(tmp_path).as_posix()) for s in sections]
    assert {s.folder.name: s.options for s in sections}["knots"] == {"sampling": "knots"}
    order = list(EXPERIMENTS)
    assert labels == sorted(labels, key=lambda x: (order.index(x[0]), x[1]))  # registry order, then path
    assert labels[:2] == [("crossing", "crossing"), ("crossing", "crossing-authors-costs")]
    assert ("thrown-box", "thrown-box/knots") in labels and ("thrown-box", "thrown-box/white") in labels
    assert unknown == ["elsewhere/mystery (not-an-experiment)"]
    md = write_report(tmp_path, sections, unknown=unknown).read_text()
    assert len(re.findall(r"^## ", md, re.M)) == 4 and "Table I): `crossing-authors-costs`" in md
    assert "The paper-size grid of these 4 folders has" in md and "runs, 0 of them done." in md
    assert "Fig. 8): `thrown-box/white`" in md
    assert "results: `thrown-box/white/results.jsonl`" in md and "elsewhere/mystery (not-an-experiment)" in md
    assert EXPERIMENTS["thrown-box"].folder_name({"sampling": "halton"}) == "thrown-box/halton"
    assert EXPERIMENTS["canal"].folder_name({"learned": False}) == "canal"


def test_report_of_a_parent_touches_nothing_below_its_children_and_redraws_nothing_up_to_date(tmp_path):
    """A committed results folder as a direct child (its figures newer than its results) and another two levels
    down: ``report`` draws neither, changes no file but its own report, and only --recursive sees the deep one."""
    import os
    import shutil

    committed = Path(__file__).resolve().parents[1] / "results" / "pendulum"
    parent = tmp_path / "parent"
    for rel in ("pendulum", "deep/inner"):
        # without its drawn.json: a folder drawn before those records, judged by modification times
        shutil.copytree(committed, parent / rel, ignore=shutil.ignore_patterns("drawn.json", "report.*"))
        for name in ("table.md", "boxplots.png", "influence.png"):  # drawn after the results: up to date
            os.utime(parent / rel / name, ns=(2 * 10**18, 2 * 10**18))

    def stamps():
        return {p: p.stat().st_mtime_ns for p in parent.rglob("*") if p.parent != parent}

    before = stamps()
    res = runner.invoke(app, ["report", str(parent)])
    assert res.exit_code == 0, res.output
    assert "pendulum: up to date" in flat(res.output) and "drawing" not in res.output
    assert stamps() == before  # nothing below the folder itself was written
    assert "deep/inner" not in (parent / "report.md").read_text()
    report_mtime = (parent / "report.md").stat().st_mtime_ns
    assert runner.invoke(app, ["report", str(parent)]).exit_code == 0
    assert (parent / "report.md").stat().st_mtime_ns == report_mtime  # the same inputs: not rewritten
    res = runner.invoke(app, ["report", str(parent), "--recursive"])
    assert res.exit_code == 0 and "deep/inner" in (parent / "report.md").read_text() and stamps() == before
    os.utime(parent / "pendulum" / "results.jsonl", ns=(3 * 10**18, 3 * 10**18))  # new runs: drawn again
    from biased_mppi.paper.reproduce import _sections, up_to_date

    assert [up_to_date(s) for s in _sections(parent)[0]] == [False]
