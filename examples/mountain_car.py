"""MountainCarContinuous-v0 with a small K: classic MPPI vs Biased-MPPI with an energy-pumping ancillary.

Both methods plan with our JAX model of the car (``biased_mppi.envs.mountain_car``) and drive gymnasium's
own env (``biased_mppi.envs.run_gym``): same K, horizon, noise and bounds; Biased-MPPI spends one of its K
samples on the pumping controller (full force in the direction of the velocity). The running cost is
the time spent short of the flag plus gymnasium's action penalty, so a planner whose samples never reach
the flag within the horizon sees no reason to move. Prints, per method, how many seeds reach the flag
and in how many steps, and writes the positions over time to ``mountain_car.png`` beside this file.

    python examples/mountain_car.py [--samples 16] [--seeds 5] [--steps 999] [--out PATH]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.envs import mountain_car, run_gym  # noqa: E402

LABELS = {"classic": "classic MPPI (no ancillary)", "biased": "Biased-MPPI (energy pumping)"}
COLOURS = {"classic": "tab:red", "biased": "tab:blue"}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=16, help="K, samples per step (both methods)")
    parser.add_argument("--horizon", type=int, default=100, help="T, planning horizon in steps")
    parser.add_argument("--seeds", type=int, default=5, help="episodes per method, seeds 0..N-1")
    parser.add_argument("--steps", type=int, default=999, help="step limit per episode (the env's own: 999)")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("mountain_car.png"))
    args = parser.parse_args()

    positions, reached = {}, {}
    print(f"{mountain_car.ENV_ID}, K = {args.samples}, T = {args.horizon}, seeds 0..{args.seeds - 1}, "
          f"at most {args.steps} steps")
    for method in mountain_car.METHODS:
        ctrl = mountain_car.make_controller(method, args.samples, args.horizon)
        t0 = time.perf_counter()
        episodes = [run_gym(ctrl, gymnasium.make(mountain_car.ENV_ID, max_episode_steps=args.steps), args.steps,
                            seed) for seed in range(args.seeds)]
        positions[method] = [ep.states[:, 0] for ep in episodes]
        reached[method] = [bool(ep.terminated.any()) for ep in episodes]  # terminated = at the flag
        steps = [ep.num_steps if ok else None for ep, ok in zip(episodes, reached[method])]
        returns = [ep.rewards.sum() for ep in episodes]
        done = [s for s in steps if s is not None]
        print(f"  {LABELS[method]:<30} reached the flag {sum(reached[method])}/{args.seeds}; steps per seed "
              f"{['-' if s is None else s for s in steps]}"
              + (f" (median {np.median(done):.0f})" if done else "")
              + f"; median return {np.median(returns):.1f}; {time.perf_counter() - t0:.1f} s")

    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    for method, runs in positions.items():
        for s, p in enumerate(runs):
            ax.plot(np.arange(len(p)), p, color=COLOURS[method], alpha=0.8, lw=1.1,
                    label=f"{LABELS[method]}: {sum(reached[method])}/{len(runs)} reach the flag" if s == 0 else None)
    ax.axhline(mountain_car.GOAL_POSITION, color="green", ls="--", lw=1, label="flag (p = 0.45)")
    ax.set_xlabel("step")
    ax.set_ylabel("position")
    ax.set_ylim(mountain_car.MIN_POSITION - 0.05, mountain_car.MAX_POSITION + 0.05)
    ax.set_title(f"gymnasium {mountain_car.ENV_ID}, K = {args.samples}, T = {args.horizon}")
    ax.legend(loc="lower right", fontsize=8)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"figure written to {args.out}")


if __name__ == "__main__":
    main()
