"""Biased-MPPI step time on the rotary pendulum (QUBE-Servo 2, T = 50, RK4 with 4 substeps, 3 closed-loop
ancillary policies) against the 20 ms budget of 50 Hz. One XLA thread, closed loop on the nominal
plant from hanging down, median of 50 calls after 30 warm-up calls.

    .venv/bin/python benchmarks/bench_qube.py [K ...]     (default: 100 1000 4000)
"""

import sys

from biased_mppi import benchmarking

benchmarking.single_thread_env()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.models import qube  # noqa: E402
from biased_mppi.paper.scenarios.qube import X0, QubeScenario  # noqa: E402


def main():
    ks = [int(k) for k in sys.argv[1:]] or [100, 1000, 4000]
    plant = jax.jit(lambda x, u: qube.dynamics(x, u, qube.NOMINAL))
    scenario = QubeScenario()
    print(f"| method | K | median ms | p10-p90 ms | share of the 20 ms budget | (jax {jax.__version__})")
    print("|---|---|---|---|---|")
    for method in ("biased", "mppi"):
        for k in ks:
            ctrl = scenario.controller(method, k)
            r = benchmarking.time_controller(ctrl, plant=lambda x, u: np.asarray(plant(x, u)), x0=X0)
            print(f"| {method} | {k} | {r['median_ms']:.2f} | {r['p10_ms']:.2f}-{r['p90_ms']:.2f} | "
                  f"{100 * r['median_ms'] / 20:.0f}% |", flush=True)


if __name__ == "__main__":
    main()
