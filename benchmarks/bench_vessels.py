"""Planner-step timing for the multi-vessel experiments (never part of the test suite).

One IA-MPPI planner step over the joint state of A vessels, T = 100, one XLA thread, median of
``--timed`` calls after ``--warmup`` calls (blocked until ready), for:
  biased:  Biased-IA-MPPI with the four vessel ancillary controllers (two of them H-infinity trackers
           stepped inside the rollout);
  ia-mppi: IA-MPPI, Gaussian samples only;
  all:     every vessel's planner at once (``ia_mppi.plan_all``, vmapped over the A egos, biased),
           i.e. one closed-loop control period of the whole decentralised system on one core;
  map:     the same period with the planners one after the other (``plan_all(batch_size=1)``,
           ``jax.lax.map`` inside the one compiled program);
  unrolled: the same period with the planners traced one by one into the program
           (``plan_all(unroll=True)``: no loop, no batching).
Sampling (``--sampling``): ``joint`` (the single joint stage, ``Controller``) and/or ``two-stage``
(IA-MPPI's per-vessel stage 1 and recombined stage 2, ``core.multiagent.TwoStageController``, with the
per-vessel ancillary controllers ``vessels.agent_ancillaries``).
The process is pinned to one core (``benchmarking.pin_to_one_core``).
Targets (the issue): 2 vessels at K = 2000 well inside the 100 ms of a 10 Hz period; 4 vessels at
K = 2000 within 50 ms; two-stage: 2 vessels within 25 ms, 4 within 50 ms. Wall and process CPU time
are both printed (CPU time is robust to other processes on a shared machine).

  python benchmarks/bench_vessels.py [--samples 2000] [--agents 2,4] [--sampling joint,two-stage]
                                     [--warmup 5] [--timed 30]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from biased_mppi.benchmarking import pin_to_one_core, single_thread_env  # noqa: E402

single_thread_env()
# XLA's CPU runtime splits large loops over the cores it sees whatever the flags say (measured: CPU time
# 1.8x wall on 2 cores); pinned before JAX starts, every thread it creates shares this one core.
CORE = pin_to_one_core()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.ancillary import vessels  # noqa: E402
from biased_mppi.paper.scenarios import ia_mppi  # noqa: E402

TARGET_MS = {2: 100.0, 4: 50.0}
TARGET_TWO_STAGE_MS = {2: 25.0, 4: 50.0}


def _encounter(num_agents: int, seed: int = 0):
    """A joint state [A*6] of vessels on a 10 m ring heading across it at 1.5 m/s, and their goals [A, 2]."""
    angles = 2 * np.pi * np.arange(num_agents) / num_agents + 0.1
    x = np.zeros((num_agents, 6), np.float32)
    x[:, 0], x[:, 1] = 5 * np.cos(angles), 5 * np.sin(angles)
    x[:, 2] = angles + np.pi
    x[:, 3] = 1.5
    goals = -x[:, :2].copy()
    return x.reshape(-1), goals


def _time(fn, warmup: int, timed: int):
    for _ in range(warmup):
        jax.block_until_ready(fn())
    walls, cpus = [], []
    for _ in range(timed):
        c0, t0 = time.process_time(), time.perf_counter()
        jax.block_until_ready(fn())
        walls.append(1e3 * (time.perf_counter() - t0))
        cpus.append(1e3 * (time.process_time() - c0))
    walls.sort()
    p10, p90 = walls[int(0.1 * (timed - 1))], walls[int(0.9 * (timed - 1))]
    return statistics.median(walls), statistics.median(cpus), p10, p90


def bench(num_agents: int, num_samples: int, mode: str, warmup: int, timed: int, sampling: str = "joint") -> dict:
    if mode not in ("biased", "all", "map", "unrolled"):
        anc = ()
    elif sampling == "two-stage":
        anc = vessels.agent_ancillaries()
    else:
        anc = vessels.vessel_ancillaries(num_agents)
    ctrl = ia_mppi.make_controller(num_agents, num_samples, anc, sampling=sampling)
    x, goals = _encounter(num_agents)
    xj = jnp.asarray(x)
    if mode in ("all", "map", "unrolled"):
        cstates = jax.vmap(lambda a: ctrl.init(jax.random.fold_in(jax.random.key(0), a)))(jnp.arange(num_agents))
        batch = 1 if mode == "map" else None
        unroll = mode == "unrolled"
        step = jax.jit(lambda cs: ia_mppi.plan_all(ctrl, cs, xj, jnp.asarray(goals), batch_size=batch, unroll=unroll)[:2])
        holder = {"cs": cstates}

        def call():
            u, holder["cs"] = step(holder["cs"])
            return u
    else:
        params = ia_mppi.planner_params(xj, goals, 0, ctrl.config.horizon)
        holder = {"cs": ctrl.init(jax.random.key(0))}

        def call():
            u, holder["cs"], _ = ctrl.step(holder["cs"], x, params)
            return u

    t0 = time.perf_counter()
    jax.block_until_ready(call())
    compile_s = time.perf_counter() - t0
    wall, cpu, p10, p90 = _time(call, warmup, timed)
    return dict(A=num_agents, K=num_samples, mode=mode, sampling=sampling, wall=wall, cpu=cpu, p10=p10, p90=p90,
                compile=compile_s)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", default="2000")
    parser.add_argument("--agents", default="2,4")
    parser.add_argument("--modes", default="biased,ia-mppi,all")
    parser.add_argument("--sampling", default="joint", help="comma-separated: joint, two-stage")
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--timed", type=int, default=30)
    args = parser.parse_args(argv)
    rows = []
    print(f"IA-MPPI planner step, T = 100, one XLA thread, pinned to core {CORE}, jax {jax.__version__}")
    print(f"{'A':>2} {'K':>6} {'sampling':>9} {'mode':>8} {'median ms':>10} {'CPU ms':>8} {'p10-p90 ms':>14} "
          f"{'target':>8} {'compile s':>10}")
    for a in (int(v) for v in args.agents.split(",")):
        for k in (int(v) for v in args.samples.split(",")):
            for sampling in args.sampling.split(","):
                for mode in args.modes.split(","):
                    r = bench(a, k, mode, args.warmup, args.timed, sampling)
                    rows.append(r)
                    targets = TARGET_TWO_STAGE_MS if sampling == "two-stage" else TARGET_MS
                    target = targets.get(a) if mode not in ("all", "map", "unrolled") else None
                    tgt = f"{target:.0f} ms" if target else "-"
                    print(f"{a:>2} {k:>6} {sampling:>9} {mode:>8} {r['wall']:>10.1f} {r['cpu']:>8.1f} "
                          f"{r['p10']:>6.1f}-{r['p90']:<7.1f} {tgt:>8} {r['compile']:>10.1f}", flush=True)
    return rows


if __name__ == "__main__":
    main()
