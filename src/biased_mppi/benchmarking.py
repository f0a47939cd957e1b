"""Controller step timing on the peer benchmark's problem (``shared/bench/peers``).

Problem: gym Pendulum-v1 from hanging down, u in [-2, 2], dt 0.05, cost wrap(theta)^2 +
0.1 theta_dot^2 + 0.001 u^2, T = 50, lambda = 1, noise std 1. Closed loop: the plant is stepped in
NumPy between calls, untimed. Reported: median wall ms of one ``step`` call after ``warmup`` calls,
with the process CPU time (robust to other processes) and p10/p90.

Modes timed:
  classic: MPPI with the classic weighting, no ancillary samples (what the peers run).
  biased:  Biased-MPPI with two closed-loop ancillary policies (energy pumping, LQR) inside the rollout.
Samplers (``SAMPLERS``): white noise (the peers' setting) and knot noise (a knot every 5 steps, linear);
the classic weighting refuses knots (no density), so knots are timed with the biased mode only.

One thread: ``single_thread_env`` sets the XLA flags, which only act before JAX's CPU backend starts
(importing JAX does not start it; the first computation does), and ``pin_to_one_core`` restricts the
process to one core, so that any thread XLA starts anyway shares it (what the peer harness does with
taskset, done from inside the process). Each row records the CPU/wall ratio as a check.
"""

from __future__ import annotations

import os
import statistics
import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from biased_mppi.core import Controller

__all__ = ["single_thread_env", "pin_to_one_core", "backend_started", "SAMPLERS", "time_controller",
           "BenchmarkCase", "benchmark_cases", "run_benchmark", "peer_json"]

HORIZON = 50
WARMUP = 30
TIMED = 50


def single_thread_env() -> None:
    """Ask XLA for one CPU thread (must run before ``import jax``)."""
    os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def backend_started() -> bool:
    """Whether JAX's backend already runs (then the XLA flags set now are ignored)."""
    import sys

    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def pin_to_one_core(cpu: int | None = None) -> int | None:
    """Restrict this process to one core (default: the lowest it may run on); returns it (None where the
    platform cannot pin)."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    if cpu is None:
        cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def _sampler(name: str):
    from biased_mppi.core.samplers import knots, white

    return {"white": white(), "knots": knots(5)}[name]


SAMPLERS = ("white", "knots")


def _plant_step(x, u):
    u = float(np.clip(np.asarray(u).reshape(-1)[0], -2.0, 2.0))
    theta_dot = np.clip(x[1] + (3 * 10.0 / 2 * np.sin(x[0]) + 3.0 * u) * 0.05, -8.0, 8.0)
    return np.array([x[0] + theta_dot * 0.05, theta_dot])


def _gym_cost(x, u):
    u = float(np.clip(np.asarray(u).reshape(-1)[0], -2.0, 2.0))
    return (((x[0] + np.pi) % (2 * np.pi)) - np.pi) ** 2 + 0.1 * x[1] ** 2 + 0.001 * u * u


def time_controller(controller, warmup: int = WARMUP, timed: int = TIMED, seed: int = 0, plant=None, x0=None,
                    cost=None) -> dict:
    """Time ``controller.step`` in closed loop. By default the plant is the gym pendulum from hanging
    down (the peer benchmark); ``plant(x, u) -> x_next`` (NumPy) and ``x0`` replace it, ``cost(x, u)``
    accumulates a closed-loop cost."""
    import jax

    if plant is None:
        plant, x0, cost = _plant_step, np.array([np.pi, 0.0]), _gym_cost
    state = controller.init(jax.random.key(seed))
    x = np.asarray(x0, np.float64)
    total = 0.0
    walls, cpus = [], []
    for i in range(warmup + timed):
        c0, t0 = time.process_time(), time.perf_counter()
        u, state, _ = controller.step(state, x)
        u = np.asarray(u)  # blocks until ready
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if i >= warmup:
            walls.append(wall * 1e3)
            cpus.append(cpu * 1e3)
        x = np.asarray(plant(x, u), np.float64)
        if cost is not None:
            total += float(cost(x, u))
    walls.sort()
    return {
        "median_ms": statistics.median(walls),
        "cpu_per_wall": float(sum(cpus) / max(sum(walls), 1e-12)),
        "cpu_median_ms": statistics.median(cpus),
        "p10_ms": walls[int(0.1 * (len(walls) - 1))],
        "p90_ms": walls[int(0.9 * (len(walls) - 1))],
        "n": len(walls),
        "closed_loop_cost": float(total),
        "final_abs_th": abs(float(((x[0] + np.pi) % (2 * np.pi)) - np.pi)),
    }


class BenchmarkCase(NamedTuple):
    mode: str  # the row's mode: classic, biased, or tagged with a non-white sampler (biased+knots)
    sampler: str
    K: int
    controller: "Controller"


def benchmark_cases(samples=(100, 1000, 4000), modes=("classic", "biased"), samplers=("white",)) -> list[BenchmarkCase]:
    """One case per (mode, sampler, K), its controller built (ValueError for a K a mode cannot take, before
    anything is timed). The classic weighting has no density for knot noise: those combinations are skipped."""
    from biased_mppi.demos.gym_pendulum import make_controller

    cases = []
    for sampler in samplers:
        for mode in modes:
            if mode == "classic" and sampler != "white":
                continue
            for k in samples:
                ctrl = make_controller(mode, int(k), horizon=HORIZON, sampler=_sampler(sampler))
                cases.append(BenchmarkCase(mode if sampler == "white" else f"{mode}+{sampler}", sampler, int(k), ctrl))
    return cases


def run_benchmark(cases: list[BenchmarkCase], warmup=WARMUP, timed=TIMED, progress=None) -> list[dict]:
    """One row per case (``benchmark_cases``), timed in order; ``progress(row)`` after each."""
    rows = []
    for case in cases:
        row = {"mode": case.mode, "sampler": case.sampler, "K": case.K,
               **time_controller(case.controller, warmup, timed)}
        rows.append(row)
        if progress is not None:
            progress(row)
    return rows


def peer_json(rows: list[dict]) -> dict:
    """The rows in the peer harness's results format (``common.report``)."""
    import platform
    import sys

    import jax

    from biased_mppi._version import __version__

    return {
        "lib": "biased_mppi",
        "version": __version__,
        "jax": jax.__version__,
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "device": str(jax.devices()[0]),
        "horizon": HORIZON,
        "rows": rows,
    }
