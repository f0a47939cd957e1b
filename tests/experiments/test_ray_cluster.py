"""A real two-node Ray cluster on this machine (a head and a worker node, separate processes, loopback
only): a tiny reproduction sent to it with `reproduce --executor ray --address`, the worker node killed
mid-campaign; the campaign still finishes, no row lost, duplicated or different from a local run."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from biased_mppi.experiments import ResultsStore, run_campaign
from biased_mppi.experiments.contract import grid
from biased_mppi.paper import registry
from biased_mppi.paper.registry import Preset

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from toy_scenario import ToyScenario, toy_experiment  # noqa: E402

DELAY = 0.2  # seconds per run: long enough to kill the worker node mid-campaign
PRESET = Preset(8, (10, 20), {"delay": DELAY})


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def strip(rows):
    return sorted(({k: v for k, v in r.items() if k not in ("wall_s", "peak_rss_mb")} for r in rows),
                  key=lambda r: (r["method"], str(r["K"]), r["seed"]))


def start_node(args, env, log):
    """``ray start ... --block`` in its own process group (killed with its raylet and workers)."""
    ray = Path(sys.executable).with_name("ray")
    return subprocess.Popen([str(ray), "start", "--block", "--node-ip-address=127.0.0.1", "--num-cpus=1",
                             "--disable-usage-stats", *args], env=env, stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def wait_for_cpus(address, cpus, env, timeout=120):
    code = (f"import ray, time\nray.init(address={address!r}, log_to_driver=False)\n"
            f"t = time.time()\nwhile ray.cluster_resources().get('CPU', 0) < {cpus} and time.time() - t < {timeout}:\n"
            "    time.sleep(0.5)\nprint(ray.cluster_resources().get('CPU', 0))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout + 60)
    assert out.returncode == 0 and float(out.stdout.split()[-1]) >= cpus, out.stderr[-2000:]


@pytest.fixture
def toy():
    experiment = registry.register(toy_experiment({"tiny": PRESET, "quick": PRESET, "full": PRESET}))
    yield experiment
    registry.unregister("toy")


@pytest.mark.integration
def test_a_two_node_cluster_loses_its_worker_node_and_no_row_is_lost(toy, tmp_path, monkeypatch):
    pytest.importorskip("ray", reason="ray is not installed (pip install biased-mppi[cluster] or [test])")
    from biased_mppi.cli import make_app

    port = free_port()
    address = f"127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]),
           # notice a lost node within seconds, not the default half minute
           "RAY_health_check_period_ms": "500", "RAY_health_check_failure_threshold": "4",
           "RAY_health_check_initial_delay_ms": "500"}
    log = open(tmp_path / "ray.log", "w")
    head = start_node(["--head", f"--port={port}", "--include-dashboard=false"], env, log)
    worker = None
    try:
        time.sleep(3)
        worker = start_node([f"--address={address}"], env, log)
        wait_for_cpus(address, 2, env)

        out = tmp_path / "repro"
        results = out / "toy" / "results.jsonl"
        killed = threading.Event()

        def kill_worker_mid_campaign():
            while not killed.is_set():
                if results.exists() and len(results.read_text().splitlines()) >= 1 + 8:  # 8 rows done of 24
                    os.killpg(worker.pid, signal.SIGKILL)
                    killed.set()
                time.sleep(0.05)

        killer = threading.Thread(target=kill_worker_mid_campaign, daemon=True)
        killer.start()
        monkeypatch.setenv("PYTHONPATH", env["PYTHONPATH"])  # the driver's actors get the toy module too
        res = CliRunner().invoke(make_app(), ["reproduce", "--tiny", "--only", "toy", "--executor", "ray",
                                              "--address", address, "--out", str(out)])
        killed.set()
        assert res.exit_code == 0, res.output
        assert worker.poll() is not None, "the worker node was not killed"

        rows = [json.loads(line) for line in results.read_text().splitlines()[1:]]
        keys = [(r["method"], r["K"], r["seed"]) for r in rows]
        assert len(keys) == len(set(keys)) == 3 * 8  # good at K 10, 20; fixed once; 8 seeds: nothing lost or twice
        scenario = ToyScenario(delay=DELAY)
        specs = grid(scenario, ["good", "fixed"], PRESET.samples, range(PRESET.runs))
        local = run_campaign(ToyScenario, {"delay": DELAY}, specs, ResultsStore(tmp_path / "local.jsonl", "toy"))
        assert strip(rows) == strip(local)  # the same rows as a local run
    finally:
        for node in (worker, head):
            if node is not None and node.poll() is None:
                os.killpg(node.pid, signal.SIGKILL)
        log.close()
        import ray

        if ray.is_initialized():
            ray.shutdown()
