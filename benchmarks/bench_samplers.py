"""Noise samplers' cost where the controller pays it: a closed-loop episode of the gym pendulum in one
``lax.scan`` (``loop.run_episode``, as the campaigns run), each sampler beside white noise. One XLA
thread on one core; every episode compiled and run once first, then the median of the repeats, run
round-robin so that a machine's drift hits every sampler alike.

    .venv/bin/python benchmarks/bench_samplers.py [--samples 1024] [--horizon 50] [--steps 40] [--repeats 7]
"""

import argparse
import statistics
import time

from biased_mppi import benchmarking

benchmarking.single_thread_env()
benchmarking.pin_to_one_core()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from biased_mppi.core.samplers import coloured, knots, white  # noqa: E402
from biased_mppi.loop import run_episode  # noqa: E402
from biased_mppi.demos.gym_pendulum import X0, make_controller  # noqa: E402

SAMPLERS = {"white": white(), "coloured(1)": coloured(1.0), "coloured(2)": coloured(2.0), "knots(5)": knots(5)}
MODES = ("classic", "biased")


def episode(mode: str, sampler, num: int, horizon: int, steps: int):
    ctrl = make_controller(mode, num, horizon=horizon, sampler=sampler)
    x0 = jnp.asarray(X0, jnp.float32)
    return jax.jit(lambda key: run_episode(ctrl, ctrl.init(key), x0, steps).states)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1024)
    parser.add_argument("--horizon", type=int, default=50)
    parser.add_argument("--steps", type=int, default=40, help="closed-loop steps per episode")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    cases = {(mode, name): episode(mode, s, args.samples, args.horizon, args.steps)
             for mode in MODES for name, s in SAMPLERS.items()
             if not (mode == "classic" and name.startswith("knots"))}  # no density: classic refuses knots
    key = jax.random.key(0)
    for run in cases.values():
        jax.block_until_ready(run(key))  # compile and warm up
    times = {case: [] for case in cases}
    for i in range(args.repeats):
        for case, run in cases.items():
            t0 = time.perf_counter()
            jax.block_until_ready(run(jax.random.fold_in(key, i)))
            times[case].append((time.perf_counter() - t0) / args.steps * 1e3)
    print(f"K = {args.samples}, T = {args.horizon}, {args.steps}-step episodes in one lax.scan, one thread "
          f"(jax {jax.__version__}); ms per closed-loop step, median of {args.repeats}")
    print("| sampler | " + " | ".join(f"{m} ms | {m} / white" for m in MODES) + " |")
    print("|---|" + "---|---|" * len(MODES))
    for name in SAMPLERS:
        cells = []
        for mode in MODES:
            if (mode, name) not in cases:
                cells += ["-", "-"]
                continue
            ms = statistics.median(times[(mode, name)])
            cells += [f"{ms:.3f}", f"{ms / statistics.median(times[(mode, 'white')]):.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
