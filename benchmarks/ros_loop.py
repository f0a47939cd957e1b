"""The ROS 2 node's compute time per cycle against the same controller's step timed in-process.

In-process: the thrown-box controller exactly as the node builds it (``reconfigured`` with the node's
default settings: K, and sample recording for the rviz markers), stepped through a ``RobotLoop`` with
the node's deadline, paced at the node's rate (one step per period, as on the robot: a step timed
back-to-back runs with warm caches and reads lower), median and p99 after a warm-up.
Node: the compute times of a ROS 2 thrown-box results folder (``biased-mppi ros thrown-box``), its runs'
per-run medians (``compute_p50_ms``), for the same method and K.

    python benchmarks/ros_loop.py --results results-ros/thrown-box [--samples 300 --method biased --steps 200]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def in_process(method: str, num_samples: int, steps: int, rate_hz: float) -> np.ndarray:
    from biased_mppi.robot import RobotLoop
    from biased_mppi.ros.node import NodeSettings, reconfigured
    from biased_mppi.paper.ros.thrown_box import controller_spec
    from biased_mppi.paper.scenarios.thrown_box import X0, BoxEstimate

    spec = controller_spec(method, num_samples)
    settings = NodeSettings.of(spec.controller, rate_hz=rate_hz)
    ctrl = reconfigured(spec.controller, settings)
    loop = RobotLoop(ctrl, spec.example_state, spec.example_params, safe_action=spec.safe_action)
    box = BoxEstimate(np.array([0.3, 1.5], np.float32), np.array([0.0, -2.0], np.float32))
    x = np.asarray(X0, np.float32)
    period = 1.0 / rate_hz
    for _ in range(20):  # warm-up
        loop.command(x, box, deadline=settings.deadline_fraction * period)
    loop.reset_stats()
    next_tick = time.perf_counter()
    for _ in range(steps):
        next_tick += period
        loop.command(x, box, deadline=settings.deadline_fraction * period)
        time.sleep(max(0.0, next_tick - time.perf_counter()))
    loop.close()
    return np.asarray(loop.stats.compute_s) * 1e3


def node_figures(results: Path, method: str, num_samples: int) -> dict:
    rows = [json.loads(line) for line in (results / "results.jsonl").read_text().splitlines()[1:] if line.strip()]
    rows = [r for r in rows if r["method"] == method and r["K"] == num_samples]
    if not rows:
        raise SystemExit(f"{results} has no {method} runs at K = {num_samples}")
    return {"runs": len(rows), "compute_p50_ms": float(np.median([r["compute_p50_ms"] for r in rows])),
            "compute_p99_ms": float(np.max([r["compute_p99_ms"] for r in rows])),
            "compute_mean_ms": float(np.mean([r["compute_mean_ms"] for r in rows]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", type=Path, required=True, help="a ROS 2 thrown-box results folder")
    parser.add_argument("--method", default="biased")
    parser.add_argument("--samples", type=int, default=300)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--rate", type=float, default=10.0)
    args = parser.parse_args()
    node = node_figures(args.results, args.method, args.samples)
    times = in_process(args.method, args.samples, args.steps, args.rate)
    inproc = {"compute_p50_ms": float(np.median(times)), "compute_p99_ms": float(np.percentile(times, 99)),
              "compute_mean_ms": float(np.mean(times)), "steps": int(times.size)}
    ratio = node["compute_p50_ms"] / inproc["compute_p50_ms"]
    print(json.dumps({"method": args.method, "K": args.samples, "rate_hz": args.rate, "node": node,
                      "in_process": inproc, "node_over_in_process_p50": round(ratio, 3)}, indent=2))


if __name__ == "__main__":
    main()
