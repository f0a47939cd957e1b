"""Where and why a canal episode fails (never part of the test suite): the stuck vessels of some seeds and
what their own planner cost says about the way out; with ``--closest``, the closest approach of two vessels
and what the planners expected of it.

Runs canal episodes (``CanalScenario.episode_fn``, the scenario's defaults, which are the Table II rerun's:
``hulls`` costs, trackers from the motion, planners unrolled, predictor v3) of one method and K for each seed.
For every vessel that never came within the arrival radius it prints, every 10 s: position, heading, body
velocities (surge u, sway v, yaw rate r), distance to its goal and to the nearest other vessel. Then, from its
state ``--at`` seconds in, the vessel's own planner cost (``ia_mppi.vessel_cost`` with the ``hulls`` weights
and the map's land term; the interaction terms are left out, so use it where the others are far away) summed
over one horizon (10 s) of three input sequences: the thrusts the method applied, the thrust off, and the
Go-to-Goal tracker's rollout (``ancillary.vessels.go_to_goal``, started from the motion). A tracker rollout
cheaper than what was applied means the planner's samples missed a better sequence that was there.

With ``--closest`` it prints instead, every 0.5 s over the 4 s before the closest approach of any two
vessels: their distance, surges and yaw rates, and for each of the two planners the two sources with the
largest share of its own vessel's weight and of the joint weight (``CanalRecord.own_shares`` / ``shares``)
and the closest approach of the pair in its plan.

  python benchmarks/canal_stall.py --seeds 3,11,20,23 [--method ia-mppi] [--samples 50] [--at 90]
  python benchmarks/canal_stall.py --closest --seeds 36 --method biased --samples 1000

Results: docs/vessels.md (Table II rerun, K = 50).
"""

from __future__ import annotations

import argparse
import sys
import types
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from biased_mppi.ancillary import vessels  # noqa: E402
from biased_mppi.models import roboat  # noqa: E402
from biased_mppi.paper.scenarios import ia_mppi  # noqa: E402
from biased_mppi.paper.scenarios.canal import ARRIVAL_RADIUS, CanalScenario  # noqa: E402


def horizon_cost(scenario: CanalScenario, start, goal, inputs, horizon: int) -> tuple[float, np.ndarray]:
    """The vessel's own planner cost of ``inputs(s, t, state) -> (f [4], state)`` over ``horizon`` steps from
    ``start`` [6] towards ``goal`` [2], thrusts clipped as the planners clip them; (cost, final state)."""
    weights, geometry = ia_mppi.cost_variant(scenario.costs)
    cost = ia_mppi.vessel_cost(weights, geometry, scenario.obstacle())
    params = types.SimpleNamespace(goals=jnp.asarray(goal, jnp.float32)[None])
    s, state, total = jnp.asarray(start, jnp.float32), None, 0.0
    for t in range(horizon):
        f, state = inputs(s, t, state, params)
        f = jnp.clip(f, -roboat.F_MAX, roboat.F_MAX)
        s = roboat.step(s, f)
        total += float(cost(s, f, t, 0, params))
    return total, np.asarray(s)


def closest(scenario: CanalScenario, rec, seed: int, args) -> None:
    """The closest approach of two vessels in ``rec`` (module docstring)."""
    m = scenario.metrics(rec)
    states = np.asarray(rec.states).reshape(len(rec.states), 4, 6)
    gaps = np.linalg.norm(states[:, :, None, :2] - states[:, None, :, :2], axis=-1)  # [N + 1, A, A]
    gaps[:, np.arange(4), np.arange(4)] = np.inf
    k, i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
    print(f"seed {seed} {args.method} K={args.samples}: collision {m['collision']}, smallest centre distance "
          f"{m['min_distance']:.2f} m: vessels {i} and {j} at {k * roboat.DT:.1f} s")
    own, joint = np.asarray(rec.own_shares), np.asarray(rec.shares)  # [N, ego, sources]
    planned = np.asarray(rec.planned_states)  # [N, ego, T + 1, A * 6]
    for t in range(max(0, k - 40), min(len(own), k + 1), 5):
        line = (f"  t {t * roboat.DT:5.1f} s  distance {gaps[t, i, j]:5.2f} m  u {states[t, i, 3]:.2f} / "
                f"{states[t, j, 3]:.2f}  r {states[t, i, 5]:5.2f} / {states[t, j, 5]:5.2f}")
        for ego in (i, j):
            plan = planned[t, ego].reshape(planned.shape[2], 4, 6)
            expected = np.linalg.norm(plan[:, i, :2] - plan[:, j, :2], axis=1).min()
            top = ", ".join(f"{rec.own_source_names[q]} {own[t, ego, q]:.2f}" for q in np.argsort(-own[t, ego])[:2])
            topj = ", ".join(f"{rec.source_names[q]} {joint[t, ego, q]:.2f}" for q in np.argsort(-joint[t, ego])[:2])
            line += f" | planner {ego}: own {top}; joint {topj}; in its plan {expected:.2f} m"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="3,11,20,23")
    ap.add_argument("--method", default="ia-mppi")
    ap.add_argument("--samples", type=int, default=50)
    ap.add_argument("--at", type=float, default=90.0, help="seconds into the episode the costs start from")
    ap.add_argument("--closest", action="store_true", help="the closest approach of two vessels instead")
    args = ap.parse_args()

    scenario = CanalScenario()
    if args.closest:
        _, run = scenario.episode_fn(args.method, args.samples, record_plans=True)
        for seed in (int(s) for s in args.seeds.split(",")):
            closest(scenario, run(seed), seed, args)
        return
    _, run = scenario.episode_fn(args.method, args.samples)
    go_to_goal = vessels.go_to_goal(1, start=scenario.tracker_start)

    def tracker(s, t, state, params):
        state = go_to_goal.init(s, params) if state is None else state
        return go_to_goal.policy(s, jnp.int32(t), params, state)

    for seed in (int(s) for s in args.seeds.split(",")):
        rec = run(seed)
        m = scenario.metrics(rec)
        states = np.asarray(rec.states).reshape(len(rec.states), 4, 6)
        controls = np.asarray(rec.controls).reshape(len(rec.controls), 4, 4)
        goals = np.asarray(rec.layout.goals)
        to_goal = np.linalg.norm(states[:, :, :2] - goals[None], axis=-1)
        print(f"seed {seed} {args.method} K={args.samples}: success {m['success']}, deadlock {m['deadlock']}, "
              f"{m['arrived_count']} of 4 arrived, {len(states) - 1} steps")
        for a in np.flatnonzero(~(to_goal < ARRIVAL_RADIUS).any(axis=0)):
            print(f"  vessel {a} ({m['branches'][a]}), never arrived; {to_goal[-1, a]:.1f} m from its goal at the end")
            for t in range(0, len(states), 100):
                s = states[t, a]
                nearest = min(np.linalg.norm(s[:2] - states[t, b, :2]) for b in range(4) if b != a)
                print(f"    t {t * 0.1:5.1f} s  ({s[0]:6.1f}, {s[1]:5.1f})  heading {s[2]:7.2f}  u {s[3]:5.2f}  "
                      f"v {s[4]:5.2f}  r {s[5]:5.2f}  goal {to_goal[t, a]:5.1f} m  nearest {nearest:5.1f} m")
            k = int(round(args.at / roboat.DT))
            horizon = min(scenario.horizon, len(controls) - k)
            if horizon <= 0:
                continue
            sequences = {
                "applied": lambda s, t, state, params, k=k, a=a: (jnp.asarray(controls[k + t, a]), state),
                "thrust off": lambda s, t, state, params: (jnp.zeros(4), state),
                "go-to-goal": tracker,
            }
            for name, inputs in sequences.items():
                total, end = horizon_cost(scenario, states[k, a], goals[a], inputs, horizon)
                print(f"    from {args.at:.0f} s, {horizon} steps, {name:10s}: cost {total:7.0f}, then "
                      f"{np.linalg.norm(end[:2] - goals[a]):5.1f} m from the goal")


if __name__ == "__main__":
    main()
