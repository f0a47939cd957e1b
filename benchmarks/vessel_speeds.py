"""How fast our vessels sail (never part of the test suite): top and average speeds against the paper's.

The paper's Table I implies average speeds (distance travelled / time to arrival) of 1.08-1.70 m/s; this
script measures ours with the settings of a crossing campaign (``--costs``, ``--tracker-start``), for:
  alone:    one vessel in open water, from rest to a goal ``--distance`` m ahead (no other vessel, so no
            interaction term acts): the time to come within 0.5 m, the top speed and the average speed
            (path length / time); IA-MPPI's planner and Biased-IA-MPPI's (with the crossing's four
            ancillary controllers), the crossing's sampling and costs;
  crossing: ``--seeds`` crossing episodes per method at ``--samples``: per vessel, the top speed up to
            its arrival and its average speed (path length / its own arrival time), and the run's time to
            arrival (the later vessel).
The ideal for ``alone`` is the time at the cruise reference (1.8 m/s) over the distance, plus the
acceleration from rest at full thrust.

  python benchmarks/vessel_speeds.py [--samples 500] [--seeds 5] [--costs hulls] [--tracker-start motion]
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.loop import run_episode
from biased_mppi.models import roboat
from biased_mppi.paper.scenarios import crossing, ia_mppi
from biased_mppi.paper.scenarios.vessel_base import ancillary_recipe

ARRIVAL = 0.5  # m, the crossing's arrival radius


def _speeds(states: np.ndarray, goal: np.ndarray, dt: float) -> tuple[float, float, float]:
    """(time to arrival [s], top speed, average speed [m/s]) of one vessel's states [N + 1, 6]."""
    dist = np.linalg.norm(states[:, :2] - goal, axis=1)
    reached = np.flatnonzero(dist < ARRIVAL)
    end = int(reached[0]) if reached.size else len(states) - 1
    path = float(np.sum(np.linalg.norm(np.diff(states[: end + 1, :2], axis=0), axis=1)))
    speed = np.hypot(states[: end + 1, 3], states[: end + 1, 4])
    t = end * dt if reached.size else float("nan")
    return t, float(speed.max()), path / max(end * dt, dt)


def alone(num_samples: int, costs: str, start: str, distance: float, steps: int = 300) -> dict:
    scen = crossing.CrossingScenario(costs=costs, tracker_start=start)
    weights, geometry = scen.cost_settings()
    sampler, plan_filter = scen.sampler_and_filter()
    out = {}
    for method in ("ia-mppi", "biased"):
        anc = tuple(make() for make in ancillary_recipe("joint", 1, start=start, slow_radius=geometry.slow_radius)) \
            if method == "biased" else ()
        ctrl = ia_mppi.make_controller(1, num_samples, anc, weights=weights, geometry=geometry, sampler=sampler,
                                       plan_filter=plan_filter, temperature=scen.temperature, model=scen.model,
                                       sampling="joint")
        x0 = jnp.zeros(roboat.STATE_DIM, jnp.float32)
        goal = np.array([[distance, 0.0]], np.float32)
        params = ia_mppi.planner_params(x0, goal, 0, ctrl.config.horizon, geometry)
        ep = run_episode(ctrl, ctrl.init(jax.random.key(0)), x0, steps, params=params,
                         plant=lambda x, u, p: roboat.step(x, u, scen.model))
        out[method] = _speeds(np.asarray(ep.states, np.float64), goal[0], roboat.DT)
    return out


def crossings(num_samples: int, costs: str, start: str, seeds: int) -> dict:
    scen = crossing.CrossingScenario(costs=costs, tracker_start=start, planners="unrolled")
    out = {}
    for method in ("ia-mppi", "biased"):
        run = scen.episode_fn(method, num_samples)[1]
        rows = []
        for seed in range(seeds):
            rec = run(seed)
            states = np.asarray(rec.states, np.float64).reshape(len(rec.states), crossing.NUM_AGENTS, -1)
            goals = np.asarray(crossing.GOALS, np.float64)
            per = [_speeds(states[:, a], goals[a], roboat.DT) for a in range(crossing.NUM_AGENTS)]
            rows.append((max(p[0] for p in per), [p[1] for p in per], [p[2] for p in per]))
        out[method] = rows
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=500)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--costs", default="hulls")
    parser.add_argument("--tracker-start", default="motion")
    parser.add_argument("--distance", type=float, default=17.0)
    args = parser.parse_args(argv)
    print(f"K = {args.samples}, costs {args.costs}, trackers from {args.tracker_start}, jax {jax.__version__}")
    for method, (t, top, avg) in alone(args.samples, args.costs, args.tracker_start, args.distance).items():
        print(f"alone    {method:8s} {args.distance:.0f} m from rest: arrival {t:5.2f} s, top {top:.2f} m/s, "
              f"average {avg:.2f} m/s")
    for method, rows in crossings(args.samples, args.costs, args.tracker_start, args.seeds).items():
        times = [r[0] for r in rows]
        tops = [v for r in rows for v in r[1]]
        avgs = [v for r in rows for v in r[2]]
        print(f"crossing {method:8s} {len(rows)} seeds: arrival median {np.nanmedian(times):5.2f} s, top speed "
              f"median {np.median(tops):.2f} (max {np.max(tops):.2f}) m/s, average speed median {np.median(avgs):.2f} "
              f"[{np.min(avgs):.2f}, {np.max(avgs):.2f}] m/s")


if __name__ == "__main__":
    main()
