"""The command line: the demo writes its figure; bad arguments give one clear line."""

import pytest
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
    assert "Biased-MPPI" in res.output and "information-theoretic" in res.output  # the demo's two methods, named
    assert "gymnasium Pendulum-v1" in flat(res.output)  # the plant is gymnasium's own env


def test_demo_checks_its_inputs_before_computing(tmp_path):
    res = runner.invoke(app, ["demo", "--samples", "2", "--out", str(tmp_path / "d.png")])
    assert res.exit_code == 2 and "Traceback" not in res.output and "K" in res.output
    assert not (tmp_path / "d.png").exists()
    # a missing folder is created, not a traceback after the episodes
    out = tmp_path / "missing" / "deeper" / "demo.png"
    res = runner.invoke(app, ["demo", "--out", str(out), "--runs", "1", "--steps", "20", "--samples", "4"])
    assert res.exit_code == 0, res.output
    assert out.is_file()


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


@pytest.mark.integration
def test_bench_json_prints_only_json_and_times_samplers(tmp_path):
    # A real process: the JSON must be the whole of stdout (notes such as the thread warning go to stderr).
    import os
    import subprocess
    import sys

    exe = os.path.join(os.path.dirname(sys.executable), "biased-mppi")
    out = subprocess.run([exe, "bench", "--samples", "16", "--samplers", "white,knots", "--modes", "classic,biased",
                          "--warmup", "2", "--timed", "5", "--json"], capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    modes = [r["mode"] for r in data["rows"]]
    assert modes == ["classic", "biased", "biased+knots"]  # classic has no density for knot noise: skipped
    assert data["pinned_cpu"] in os.sched_getaffinity(0) and all(r["cpu_per_wall"] > 0 for r in data["rows"])


def test_bench_rejects_bad_samples():
    res = runner.invoke(app, ["bench", "--samples", "10,abc"])
    assert res.exit_code != 0 and "comma-separated integers" in flat(res.output)
    res = runner.invoke(app, ["bench", "--modes", "fancy"])
    assert res.exit_code != 0 and "unknown mode" in flat(res.output)
    res = runner.invoke(app, ["bench", "--samplers", "pink"])
    assert res.exit_code != 0 and "unknown sampler" in flat(res.output)


@pytest.mark.integration
def test_pendulum_campaign_end_to_end_and_resume(tmp_path):
    out = tmp_path / "pendulum"
    args = ["pendulum", "--runs", "1", "--samples", "16", "--steps", "30", "--jobs", "1", "--out", str(out)]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    for name in ("results.jsonl", "table.md", "boxplots.png", "influence.png"):
        assert (out / name).exists(), name
    rows = (out / "results.jsonl").read_text().splitlines()
    assert len(rows) == 1 + 3  # header + biased, mppi (K = 16) and switching
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and "3 already in" in flat(res.output)
    assert len((out / "results.jsonl").read_text().splitlines()) == 4
    before = {q: q.stat().st_mtime_ns for q in out.iterdir()}
    res = runner.invoke(app, [*args[:-2], "--runs", "2", "--out", str(out), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert "6 runs in the grid, 3 already in" in flat(res.output) and "3 to run" in flat(res.output)
    assert "dry run: nothing was run or written" in flat(res.output)
    assert {q: q.stat().st_mtime_ns for q in out.iterdir()} == before  # not a file touched


@pytest.mark.integration
def test_dry_runs_write_nothing(tmp_path):
    res = runner.invoke(app, ["crossing", "--runs", "2", "--samples", "500", "--out", str(tmp_path / "c"), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert "4 runs in the grid, 0 already in" in flat(res.output) and "estimated duration: about" in flat(res.output)
    res = runner.invoke(app, ["reproduce", "--tiny", "--out", str(tmp_path / "r"), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert "tiny reproduction into" in flat(res.output) and "dry run: nothing was run or written" in flat(res.output)
    assert list(tmp_path.iterdir()) == []
    res = runner.invoke(app, ["crossing", "--sampling", "white", "--out", str(tmp_path / "c"), "--dry-run"])
    assert res.exit_code == 0 and not (tmp_path / "c").exists()


def test_pendulum_bad_arguments_give_one_clear_line(tmp_path):
    res = runner.invoke(app, ["pendulum", "--samples", "10,x", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "comma-separated integers" in flat(res.output)
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    res = runner.invoke(app, ["pendulum", "--out", str(a_file)])
    assert res.exit_code != 0 and "is a file" in flat(res.output)
    res = runner.invoke(app, ["pendulum", "--methods", "biased,magic", "--out", str(tmp_path / "o")])
    assert res.exit_code != 0 and "unknown method" in flat(res.output)
    assert "Traceback" not in res.output
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "results.jsonl").write_text("not,ours\n")
    res = runner.invoke(app, ["pendulum", "--out", str(foreign), "--runs", "1", "--samples", "8"])
    assert res.exit_code == 2 and "not a biased-mppi-results file" in flat(res.output)


def test_canal_bad_arguments_give_one_clear_line(tmp_path):
    res = runner.invoke(app, ["canal", "--methods", "biased,greedy", "--out", str(tmp_path), "--no-estimate"])
    assert res.exit_code == 2 and "greedy" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["canal", "--samples", "50,x", "--out", str(tmp_path), "--no-estimate"])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_crossing_rejects_unknown_sampling_and_costs(tmp_path):
    res = runner.invoke(app, ["crossing", "--sampling", "pink", "--out", str(tmp_path / "c"), "--no-estimate"])
    assert res.exit_code != 0 and "unknown --sampling" in flat(res.output)
    res = runner.invoke(app, ["crossing", "--costs", "mine", "--out", str(tmp_path / "c"), "--no-estimate"])
    assert res.exit_code != 0 and "unknown --costs" in flat(res.output)


def test_crossing_refuses_a_folder_made_with_other_settings(tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    header = {"format": "biased-mppi-results", "format_version": 1, "experiment": "crossing",
              "options": {"sampling": "knots"}}
    (out / "results.jsonl").write_text(json.dumps(header) + "\n")
    res = runner.invoke(app, ["crossing", "--sampling", "white", "--out", str(out), "--no-estimate", "--runs", "1"])
    assert res.exit_code != 0 and "choose another --out" in flat(res.output)


def test_canal_rejects_unknown_stages_and_refuses_a_folder_made_with_other_settings(tmp_path):
    res = runner.invoke(app, ["canal", "--stages", "three", "--out", str(tmp_path / "c"), "--no-estimate"])
    assert res.exit_code != 0 and "unknown --stages" in flat(res.output)
    out = tmp_path / "joint"
    out.mkdir()
    header = {"format": "biased-mppi-results", "format_version": 1, "experiment": "canal",
              "options": {"stages": "joint"}}
    (out / "results.jsonl").write_text(json.dumps(header) + "\n")
    res = runner.invoke(app, ["canal", "--out", str(out), "--no-estimate", "--runs", "1"])  # default: two stages
    assert res.exit_code != 0 and "choose another --out" in flat(res.output)


def one_line_error(res) -> str:
    """The error of a refused command: exit 2, no traceback, and the message."""
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.exception is None or isinstance(res.exception, SystemExit)
    return flat(res.output)


def test_too_few_samples_are_refused_before_any_run(tmp_path):
    for command, k in (("pendulum", "2"), ("thrown-box", "1")):
        out = tmp_path / command
        res = runner.invoke(app, [command, "--samples", f"16,{k}", "--runs", "1", "--out", str(out), "--no-estimate"])
        assert f"K = {k}" in one_line_error(res), res.output
        assert not (out / "results.jsonl").exists()  # nothing was written, not even a header


@pytest.mark.integration
def test_every_campaign_refuses_to_mix_settings(tmp_path):
    # pendulum at 30 steps, then asked for 20 steps in the same folder: refused, the folder is untouched
    out = tmp_path / "p"
    args = ["pendulum", "--runs", "1", "--samples", "16", "--methods", "switching", "--jobs", "1", "--out", str(out)]
    assert runner.invoke(app, [*args, "--steps", "30"]).exit_code == 0
    before = (out / "results.jsonl").read_text()
    text = one_line_error(runner.invoke(app, [*args, "--steps", "20"]))
    assert "choose another --out" in text and '"num_steps": 30' in text
    assert (out / "results.jsonl").read_text() == before
    # the same options in the header, but rows made with other settings (here: an edited row): refused too
    lines = before.splitlines()
    row = json.loads(lines[1])
    row["config"]["alpha_catch"] = 0.5
    (out / "results.jsonl").write_text(lines[0] + "\n" + json.dumps(row) + "\n")
    text = one_line_error(runner.invoke(app, [*args, "--steps", "30", "--runs", "2"]))
    assert "switching runs were made with other settings" in text and "alpha_catch" in text


def test_piped_tables_are_not_cut():
    res = runner.invoke(app, ["bench", "--samples", "16", "--modes", "biased", "--warmup", "2", "--timed", "5"])
    assert res.exit_code == 0, res.output
    header = next(line for line in res.output.splitlines() if line.startswith("| mode"))
    assert "| closed-loop cost | final \\|angle\\| |" in header or "closed-loop cost" in header
    assert "…" not in res.output


def test_help_shows_every_experiment_and_its_options():
    from biased_mppi.paper.registry import EXPERIMENTS

    res = runner.invoke(app, ["--help"])
    for name in EXPERIMENTS:
        assert name in res.output
    res = runner.invoke(app, ["reproduce", "--help"])
    assert "biased-mppi[cluster]" in flat(res.output).replace("biased- mppi", "biased-mppi")
    res = runner.invoke(app, ["pendulum", "--help"])
    assert "[default: 50" in flat(res.output)  # the paper's runs, as the README says


def test_refused_commands_create_no_folder(tmp_path):
    base = ["pendulum", "--runs", "1", "--samples", "16", "--steps", "5", "--jobs", "1", "--no-estimate"]
    cases = [(["--steps", "-5"], "--steps must be at least 1, got -5"),
             (["--executor", "dask"], "unknown executor 'dask'"),
             (["--address", "foo:1"], "--address is for the ray executor"),
             (["--methods", "biased,magic"], "unknown method")]
    for extra, message in cases:
        out = tmp_path / "p"
        assert message in one_line_error(runner.invoke(app, [*base, *extra, "--out", str(out)])), extra
        assert not out.exists(), extra  # no folder, no header
    res = runner.invoke(app, ["canal", "--time-limit", "-1", "--out", str(tmp_path / "c"), "--no-estimate"])
    assert "--time-limit must be at least 1.0" in one_line_error(res) and not (tmp_path / "c").exists()
    assert "cannot write results there" in one_line_error(runner.invoke(app, [*base, "--out", "/proc/nope"]))


def test_a_second_writer_of_a_folder_is_refused_in_one_line(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "p"
    hold = ("import time; from biased_mppi.experiments import ResultsStore; "
            f"s = ResultsStore({str(out / 'results.jsonl')!r}, 'pendulum', meta={{'options': {{'num_steps': 5}}}}); "
            "print('holding', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", hold], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "holding"
        before = (out / "results.jsonl").read_bytes()
        args = ["pendulum", "--runs", "1", "--samples", "16", "--steps", "5", "--jobs", "1", "--out", str(out)]
        text = one_line_error(runner.invoke(app, [*args, "--no-estimate"]))
        assert f"is being written by process {proc.pid}" in text
        assert (out / "results.jsonl").read_bytes() == before
        res = runner.invoke(app, [*args, "--dry-run", "--no-estimate"])  # a reader: not refused, and no probe
        assert res.exit_code == 0 and "dry run: nothing was run or written" in flat(res.output), res.output
        assert "estimated duration" not in res.output and "timing a few" not in res.output
    finally:
        proc.kill()
        proc.wait()


def test_version_and_a_bench_with_nothing_to_time():
    from biased_mppi._version import __version__

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.output.strip() == f"biased-mppi {__version__}"
    text = one_line_error(runner.invoke(app, ["bench", "--modes", "classic", "--samplers", "knots"]))
    assert "nothing to time" in text


def test_help_and_version_import_no_heavy_library():
    # A fresh process, as a user's shell runs it: --help and --version must not load JAX, matplotlib, the
    # scenarios or the optional extras (they take seconds to import; the commands load them when they run).
    import subprocess
    import sys

    heavy = ("jax", "matplotlib", "numpy", "scipy", "gymnasium", "ray", "rclpy", "biased_mppi.core",
             "biased_mppi.paper.scenarios", "biased_mppi.experiments", "biased_mppi.plotting")
    report = ("import atexit, json, sys; atexit.register(lambda: sys.stderr.write('LOADED ' + json.dumps("
              f"sorted(m for m in sys.modules if m.startswith({heavy!r}))) + '\\n')); "
              "import runpy; sys.argv = ['biased-mppi'] + sys.argv[1:]; "
              "runpy.run_module('biased_mppi.cli', run_name='__main__')")
    for args in (["--help"], ["--version"], ["pendulum", "--help"], ["demo", "--help"], ["ros", "--help"]):
        proc = subprocess.run([sys.executable, "-c", report, *args], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        line = next(x for x in proc.stderr.splitlines() if x.startswith("LOADED "))
        assert json.loads(line.removeprefix("LOADED ")) == [], (args, line)


def test_demo_and_bench_check_every_option_before_creating_or_running_anything(tmp_path):
    out = tmp_path / "new" / "demo.png"
    demo = ["demo", "--runs", "1", "--steps", "20", "--samples", "4", "--out", str(out)]
    cases = [(["--runs", "0"], "--runs must be at least 1, got 0"),
             (["--steps", "-5"], "--steps must be at least 20, got -5"),
             (["--samples", "0"], "--samples must be at least 1, got 0"),
             (["--samples", "2"], "--samples 2: num_samples K=2 is too small"),  # Biased-MPPI's J + 1
             (["--horizon", "1"], "--horizon must be at least 2, got 1"),
             (["--fan-step", "-1"], "--fan-step must be at least 0, got -1"),
             (["--fan-step", "20"], "--fan-step must be below --steps (20), got 20"),
             (["--out", str(tmp_path / "new" / "demo.txt")], "unknown format '.txt'"),
             (["--out", str(tmp_path)], "is a directory"),
             (["--out", "/proc/nope/demo.png"], "cannot create files in /proc")]
    for extra, message in cases:
        assert message in one_line_error(runner.invoke(app, [*demo, *extra])), extra
        assert list(tmp_path.iterdir()) == [], extra  # no figure, not even its folder
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    assert "is a file, not a folder" in one_line_error(runner.invoke(app, [*demo, "--out", str(a_file / "d.png")]))

    report = tmp_path / "bench" / "b.json"
    bench = ["bench", "--samples", "16", "--warmup", "1", "--timed", "5", "--json-file", str(report)]
    cases = [(["--warmup", "0"], "--warmup must be at least 1, got 0"),
             (["--timed", "4"], "--timed must be at least 5, got 4"),
             (["--samples", "0"], "--samples must be positive integers"),
             (["--samples", "16,2", "--modes", "classic,biased"], "--samples 16,2: num_samples K=2 is too small"),
             (["--modes", "classic,fancy"], "unknown mode 'fancy'"),
             (["--samplers", "pink"], "unknown sampler 'pink'"),
             (["--cpu", "100000"], "unknown --cpu 100000"),
             (["--json-file", str(tmp_path)], "--json-file"),
             (["--json-file", "/proc/nope.json"], "cannot create files in /proc")]
    for extra, message in cases:
        res = runner.invoke(app, [*bench, *extra])
        text = one_line_error(res)
        assert message in text and "K=16" not in text, extra  # refused before any row was timed (none printed)
        assert not (tmp_path / "bench").exists(), extra
