"""What one control period of the canal campaign costs (never part of the test suite): the settings of the
first Table II against the rerun's, in CPU time per simulated step.

A canal episode (``CanalScenario.episode_fn``, four vessels, every planner of a period compiled into one
program) of ``--steps`` steps from seed ``--seed``, for each setting and method, timed ``--repeats``
times after a first (compiling) run, the settings interleaved so that other load on the machine falls on
all of them alike; one XLA thread, the process pinned to one core (``benchmarking.pin_to_one_core``), so
CPU time is the core-time a campaign worker spends. Settings:
  from-rest:  the settings of the first Table II (our costs, trackers from rest, planners vmapped, predictor
              v2): what ``results/canal-from-rest`` ran;
  rerun-vmap: the rerun's costs, trackers and predictor (``hulls``, ``motion``, ``v3``), planners vmapped;
  rerun:      the scenario's defaults, the same with the planners traced one by one (``unrolled``): what
              ``results/canal`` ran.
An episode stops early when every vessel has arrived, so the number is per step actually simulated.

  python benchmarks/canal_period.py [--samples 200] [--steps 200] [--repeats 3] [--methods biased,ia-mppi]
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
CORE = pin_to_one_core()

from biased_mppi.paper.scenarios.canal import CHUNK, CanalScenario  # noqa: E402

SETTINGS = {
    "from-rest": {"costs": "ours", "tracker_start": "rest", "planners": "vmap", "predictor": "v2"},
    "rerun-vmap": {"planners": "vmap"},
    "rerun": {},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200)
    parser.add_argument("--steps", type=int, default=200, help=f"a multiple of the chunk ({CHUNK} steps)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--methods", default="biased,ia-mppi")
    parser.add_argument("--settings", default=",".join(SETTINGS))
    args = parser.parse_args()
    if args.steps % CHUNK:
        parser.error(f"--steps must be a multiple of {CHUNK}")
    methods = args.methods.split(",")
    names = args.settings.split(",")
    runs, times = {}, {}
    for name in names:
        scenario = CanalScenario(num_steps=args.steps, **SETTINGS[name])
        for method in methods:
            t0 = time.process_time()
            _, run = scenario.episode_fn(method, args.samples)
            record = run(args.seed)  # compiles
            runs[name, method] = (run, len(record.controls))
            times[name, method] = []
            print(f"{name:>10} {method:>8}: compiled and ran once in {time.process_time() - t0:.1f} s CPU, "
                  f"{len(record.controls)} steps", flush=True)
    for _ in range(args.repeats):
        for key, (run, steps) in runs.items():
            c0, w0 = time.process_time(), time.perf_counter()
            run(args.seed)
            times[key].append((1000 * (time.process_time() - c0) / steps, 1000 * (time.perf_counter() - w0) / steps))
    print(f"\ncanal, K = {args.samples}, seed {args.seed}, {args.steps} steps at most, core {CORE}, median of "
          f"{args.repeats}: ms per simulated step (all four vessels' planners), CPU (wall)")
    for method in methods:
        base = statistics.median(c for c, _ in times["from-rest", method]) if "from-rest" in names else None
        for name in names:
            cpu = statistics.median(c for c, _ in times[name, method])
            wall = statistics.median(w for _, w in times[name, method])
            ratio = f"  x{cpu / base:.2f} from rest" if base else ""
            print(f"  {method:>8} {name:>10}: {cpu:7.1f} ({wall:7.1f}){ratio}")


if __name__ == "__main__":
    main()
