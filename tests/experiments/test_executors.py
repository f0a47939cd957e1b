"""Executors: Ray gives the local executor's rows and shares its results files; Ray only when asked."""

import subprocess
import sys
from pathlib import Path

import pytest

from biased_mppi.experiments import ResultsStore, grid, run_campaign
from biased_mppi.experiments.executors import RAY_HINT, ExecutorUnavailable, LocalExecutor, make_executor

HERE = Path(__file__).resolve().parent
from toy_scenario import ToyScenario  # noqa: E402  (tests/experiments is on sys.path)

TOY = ToyScenario


def strip(rows):
    return sorted(({k: v for k, v in r.items() if k not in ("wall_s", "peak_rss_mb")} for r in rows),
                  key=lambda r: (r["method"], str(r["K"]), r["seed"]))


def toy_specs(runs=3):
    return grid(TOY(), ["good", "bad", "fixed"], [10, 20], range(runs))


@pytest.mark.integration
def test_ray_executor_gives_the_local_rows_and_resumes_a_local_campaign(tmp_path):
    pytest.importorskip("ray", reason="ray is not installed (pip install biased-mppi[cluster] or [test])")
    from biased_mppi.experiments.executors import RayExecutor

    specs = toy_specs()
    local = run_campaign(TOY, {}, specs, ResultsStore(tmp_path / "local.jsonl", "toy"), executor=LocalExecutor(1))
    # The toy scenario lives in tests/: the actors find it through the job's PYTHONPATH.
    ray_executor = RayExecutor(jobs=2, runtime_env={"env_vars": {"PYTHONPATH": str(HERE)}})
    try:
        seen = []
        remote = run_campaign(TOY, {}, specs, ResultsStore(tmp_path / "ray.jsonl", "toy"), executor=ray_executor,
                              on_row=lambda row, n, total: seen.append((n, total)))
        assert strip(remote) == strip(local)
        assert seen == [(n, len(specs)) for n in range(1, len(specs) + 1)]
        assert len({r["config"]["delay"] for r in remote}) == 1
        # Resumption across executors: the first 5 runs locally, the rest on Ray, one results file.
        path = tmp_path / "mixed.jsonl"
        run_campaign(TOY, {}, specs[:5], ResultsStore(path, "toy"), jobs=1)
        rest = run_campaign(TOY, {}, specs, ResultsStore(path, "toy"), executor=ray_executor)
        assert len(rest) == len(specs) - 5
        rows = ResultsStore(path, "toy").rows
        assert strip(rows) == strip(local)
    finally:
        ray_executor.close()
    import ray

    assert not ray.is_initialized()  # the executor stops the local instance it started


def test_ray_is_imported_only_when_asked_for(tmp_path):
    code = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
import biased_mppi.cli
from biased_mppi.experiments import ResultsStore, grid, run_campaign
from toy_scenario import ToyScenario
from biased_mppi.paper import reproduce, registry
specs = grid(ToyScenario(), ["good"], [10], range(2))
run_campaign(ToyScenario, {{}}, specs, ResultsStore({str(tmp_path / 'r.jsonl')!r}, "toy"), jobs=2)
assert "ray" not in sys.modules, "ray was imported"
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_missing_ray_gives_one_clear_line(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(ExecutorUnavailable, match=r"pip install biased-mppi\[cluster\]"):
        make_executor("ray")
    from typer.testing import CliRunner

    from biased_mppi.cli import app

    res = CliRunner().invoke(app, ["reproduce", "--tiny", "--executor", "ray", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and RAY_HINT in " ".join(res.output.split()) and "Traceback" not in res.output
    with pytest.raises(ValueError, match="unknown executor"):
        make_executor("dask")


def _children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_worker_processes_end_when_the_campaign_is_killed(tmp_path):
    # A campaign killed with SIGKILL cannot shut its pool down; its workers must not go on running
    # episodes nobody stores (each run here sleeps 300 s, longer than the test waits).
    import signal
    import time

    code = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
from biased_mppi.experiments import ResultsStore, grid, run_campaign
from toy_scenario import ToyScenario
specs = grid(ToyScenario(delay=300.0), ["good"], [10], range(4))
run_campaign(ToyScenario, {{"delay": 300.0}}, specs, ResultsStore({str(tmp_path / 'r.jsonl')!r}, "toy"), jobs=2)
"""
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 60
        workers = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.5)
            workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
        assert len(workers) == 2, "the pool's two workers did not start"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # a worker still importing when its campaign dies ends once it has started (slow on a loaded machine)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
            time.sleep(0.2)
        alive = [w for w in workers if Path(f"/proc/{w}").exists()
                 and Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
        assert not alive, f"workers {alive} outlived their campaign"
    finally:
        if proc.poll() is None:
            proc.kill()
