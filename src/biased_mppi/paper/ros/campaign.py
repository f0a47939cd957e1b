"""The thrown-box campaign over ROS 2: the paper's real-world experiment with the controller as a node.

``run_thrown_box`` starts the simulator (``ros.thrown_box.ThrownBoxSimulator``) and, per method, one
controller node (``biased-mppi ros node biased_mppi.paper.ros.thrown_box:controller_spec``) as separate
processes on a ROS_DOMAIN_ID of their own, discovery kept on this host. It drives them as a lab
would: configure the node once per method (the compilation), then per throw: set the node's ``seed``,
reset the simulator to the seed's throw, activate the node, wait for the simulator's episode,
deactivate the node and read its loop summary. Each finished throw is one row of the results folder,
in the campaigns' format (``experiments.store``; ``ThrownBoxScenario(loop="ros2")``, so
``biased-mppi report DIR`` renders it), written as soon as it is done: an interrupted campaign resumes
where it stopped. A row holds the in-process campaign's metrics, computed from the simulator's ground
truth, and the loop's figures:
  missed_deadlines, fallbacks_loop, stale_cycles, safe_actions, dropped_messages, cycles
  latency_p50_ms, latency_p99_ms, latency_max_ms  state message stamp -> command publication
  compute_p50_ms, compute_p99_ms, compute_mean_ms the node's controller step
  watchdog_stops                                  times the base's watchdog stopped it
Each run's trajectory (the simulator's 100 Hz ground truth and the commands received) is saved beside
the results as ``trajectories/<method>-K<K>-seed<seed>.npz`` (the report draws it).
"""

from __future__ import annotations

import json
import math
import resource
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from biased_mppi._version import __version__
from biased_mppi.experiments.campaign import open_results
from biased_mppi.experiments.contract import RunSpec
from biased_mppi.experiments.store import run_key
from biased_mppi.experiments.worker import machine
from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario
from biased_mppi.ros.launch import Peer, Process, node_command, random_domain_id, ros_environment, simulator_command

__all__ = ["run_thrown_box", "thrown_box_scenario", "LOOP_METRICS", "SPEC", "trajectory_path"]

SPEC = "biased_mppi.paper.ros.thrown_box:controller_spec"
SIMULATOR = "thrown_box_simulator"
LOOP_METRICS = ("missed_deadlines", "latency_p50_ms", "latency_p99_ms", "latency_max_ms", "compute_p50_ms",
                "compute_p99_ms", "compute_mean_ms", "dropped_messages", "stale_cycles", "safe_actions", "cycles",
                "watchdog_stops")


def thrown_box_scenario(sampling: str = "white", rate_hz: float = 10.0, mocap_hz: float = 100.0,
                        pose_noise: float = 0.0, watchdog_s: float = 0.3, num_steps: int = 100):
    """(scenario, options) of a ros2 campaign: the options as a results header holds them."""
    options = {"loop": "ros2", "sampling": sampling, "rate_hz": rate_hz, "mocap_hz": mocap_hz,
               "pose_noise": pose_noise, "watchdog_s": watchdog_s}
    if num_steps != 100:
        options["num_steps"] = num_steps
    return ThrownBoxScenario(**options), options


def trajectory_path(out: Path, method: str, num_samples: int, seed: int) -> Path:
    return Path(out) / "trajectories" / f"{method}-K{num_samples}-seed{seed}.npz"


class _Episode:
    """The simulator's episodes, as they arrive."""

    def __init__(self, peer: Peer):
        from std_msgs.msg import String

        self.received = peer.collect(f"/{SIMULATOR}/episode", String, keep=lambda m: json.loads(m.data))

    def wait(self, seed: int, after: int, timeout: float) -> dict | None:
        def found():
            for _, ep in self.received[after:]:
                if ep.get("seed") == seed:
                    return ep
            return None

        return Peer.wait_for(found, timeout)


class _Boxes:
    """The box's motion-capture poses, watched only while waiting for a reset (100 Hz costs CPU)."""

    def __init__(self, peer: Peer):
        self.peer = peer

    def wait_near(self, point, radius: float, timeout: float, publish: Callable[[], None]) -> bool:
        """``publish()`` (the reset), then whether the box is seen within ``radius`` of ``point``."""
        from geometry_msgs.msg import PoseStamped

        from biased_mppi.paper.ros.thrown_box import BOX_TOPIC

        received = self.peer.collect(BOX_TOPIC, PoseStamped, keep=lambda m: (m.pose.position.x, m.pose.position.y))
        try:
            publish()
            return bool(Peer.wait_for(lambda: any(math.dist(p, point) < radius for _, p in received), timeout))
        finally:
            self.peer.stop_collecting(received)


class _Summaries:
    def __init__(self, peer: Peer, node: str):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
        self.received = peer.collect(f"/{node}/loop_summary", String, qos=qos, keep=lambda m: json.loads(m.data))

    def wait(self, activation: int, timeout: float) -> dict | None:
        return Peer.wait_for(lambda: next((s for _, s in reversed(self.received) if s["activation"] == activation),
                                          None), timeout)


def _row(scenario, spec: RunSpec, episode: dict, summary: dict, wall: float) -> dict:
    import jax.numpy as jnp

    from biased_mppi.paper.scenarios.thrown_box import EpisodeRecord

    throw = scenario.throw(spec.seed)
    states = np.asarray(episode["states"], np.float64)
    record = EpisodeRecord(states=states, controls=None, controller_states=None, box_position=None,
                           box_velocity=None, planned_states=None, shares=None,
                           fallback=jnp.zeros(scenario.num_steps, bool), throw=throw)
    metrics = scenario.metrics(record)
    metrics["fallbacks"] = int(summary["fallbacks"])
    loop = {k: summary[k] for k in LOOP_METRICS if k in summary}
    loop["watchdog_stops"] = int(episode["watchdog_stops"])
    loop = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in loop.items()}
    return {**spec._asdict(), **metrics, **loop, "config": scenario.describe(spec.method, spec.K),
            "version": __version__, "machine": machine(), "wall_s": round(wall, 4),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}


def _save_trajectory(path: Path, episode: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    commands = np.asarray(episode["commands"], np.float64).reshape(-1, 3)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, states=np.asarray(episode["states"], np.float64),
             trajectory=np.asarray(episode["trajectory"], np.float64), commands=commands)
    tmp.replace(path)


def run_thrown_box(out: str | Path, runs: int, methods: Sequence[str] = ("biased", "mppi"), num_samples: int = 300,
                   sampling: str = "white", rate_hz: float = 10.0, mocap_hz: float = 100.0, pose_noise: float = 0.0,
                   watchdog_s: float = 0.3, num_steps: int = 100, domain_id: int | None = None,
                   on_row: Callable[[dict, int, int], None] | None = None,
                   log: Callable[[str], None] = lambda s: None) -> list[dict]:
    """Run the missing throws (seeds 0..runs-1) of every method into ``out``; returns the rows written now.

    Raises ``ResultsError`` / ``SettingsMismatch`` (one line) before starting anything if ``out`` holds
    runs of other settings, ``ValueError`` for a method or K that cannot run, ``RuntimeError`` when a
    process does not come up or answer."""
    out = Path(out)
    scenario, options = thrown_box_scenario(sampling, rate_hz, mocap_hz, pose_noise, watchdog_s, num_steps)
    for method in methods:
        scenario.check(method, num_samples)
    specs = [RunSpec(scenario.name, m, num_samples, seed) for m in methods for seed in range(runs)]
    out.mkdir(parents=True, exist_ok=True)
    store = open_results(out / "results.jsonl", scenario, ThrownBoxScenario, options, specs)
    pending = [s for s in specs if not store.done(run_key(s._asdict()))]
    if not pending:
        return []
    domain = random_domain_id() if domain_id is None else int(domain_id)
    env = ros_environment(domain)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    written: list[dict] = []
    log(f"ROS_DOMAIN_ID {domain}; process logs in {logs}")
    simulator = Process(simulator_command(mocap_hz, pose_noise, watchdog_s), env, logs / "simulator.log").start()
    peer = Peer(domain, "thrown_box_campaign")
    try:
        episodes = _Episode(peer)
        from std_msgs.msg import String

        reset = peer.publisher(f"/{SIMULATOR}/reset", String)
        boxes = _Boxes(peer)
        if not peer.wait_for(lambda: reset.get_subscription_count() > 0, 60.0):
            raise RuntimeError(f"the simulator did not come up within 60 s (see {logs / 'simulator.log'})")
        for method in methods:
            todo = [s for s in pending if s.method == method]
            if not todo:
                continue
            name = f"thrown_box_{method}"
            node = Process(node_command(SPEC, name, {"method": method, "num_samples": num_samples,
                                                     "sampling": sampling},
                                        {"rate_hz": float(rate_hz)}), env, logs / f"{name}.log").start()
            try:
                summaries = _Summaries(peer, name)
                t0 = time.perf_counter()
                if not peer.transition(name, "configure", timeout=180.0):
                    raise RuntimeError(f"{name} did not configure (see {logs / (name + '.log')})")
                log(f"{name}: configured (compiled) in {time.perf_counter() - t0:.1f} s")
                for activation, spec in enumerate(todo, start=1):
                    t0 = time.perf_counter()
                    refused = [r for ok, r in peer.set_parameters(name, seed=int(spec.seed)) if not ok]
                    if refused:
                        raise RuntimeError(f"{name} refused seed {spec.seed}: {refused[0]}")
                    seen = len(episodes.received)
                    request = String(data=json.dumps({"seed": spec.seed, "num_steps": scenario.num_steps}))
                    start = np.asarray(scenario.throw(spec.seed).start, np.float64)
                    for _ in range(3):  # the reset is in once the box is seen at the new throw's start
                        if boxes.wait_near(start, 0.3 + 3 * pose_noise, 10.0, lambda: reset.publish(request)):
                            break
                    else:
                        raise RuntimeError(f"the simulator did not reset to seed {spec.seed}")
                    time.sleep(0.3)  # a few box estimator windows at rest: the node's box velocity settles
                    if not peer.transition(name, "activate"):
                        raise RuntimeError(f"{name} did not activate")
                    episode = episodes.wait(spec.seed, seen, scenario.num_steps * 0.1 + 30.0)
                    if not peer.transition(name, "deactivate"):
                        raise RuntimeError(f"{name} did not deactivate")
                    if episode is None:
                        raise RuntimeError(f"no episode from the simulator for seed {spec.seed}")
                    summary = summaries.wait(activation, 10.0)
                    if summary is None:
                        raise RuntimeError(f"{name} sent no loop summary after seed {spec.seed}")
                    # named as the folder names the method (``ResultsStore.spellings``)
                    _save_trajectory(trajectory_path(out, store.spellings.get(method, method), num_samples, spec.seed),
                                     episode)
                    row = _row(scenario, spec, episode, summary, time.perf_counter() - t0)
                    store.append(row)
                    written.append(row)
                    if on_row:
                        on_row(row, len(written), len(pending))
                    time.sleep(0.2)  # the deactivation's safe action is in before the next reset
            finally:
                node.stop()
    finally:
        peer.close()
        simulator.stop()
    return written
