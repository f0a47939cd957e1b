"""EtaBand's ``initial="auto"`` against a fixed lambda_0: eta at the first step, the steps lambda spends
climbing or falling into the band (steps whose eta was outside it), and each task's outcome, on the gym
pendulum, the cart-pole tutorial and the thrown box (a unicycle whose costs are in the hundreds).

Run: ``python benchmarks/temperature_start.py [--seeds 10]`` (a few minutes on two cores). Prints one
row per (problem, start)."""

from __future__ import annotations

import argparse
import dataclasses
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi import EtaBand, run_episode
from biased_mppi.demos import gym_pendulum, thrown_box

ROOT = pathlib.Path(__file__).resolve().parents[1]


def with_rule(ctrl, **rule):
    cfg = ctrl.config
    return dataclasses.replace(ctrl, config=dataclasses.replace(
        cfg, temperature_rule=dataclasses.replace(cfg.temperature_rule, **rule)))


def outside(eta, band):
    """Steps [S] with eta outside the band, per episode (eta [S, N])."""
    eta = np.asarray(eta)
    return ((eta < band[0]) | (eta > band[1])).sum(axis=1)


def pendulum(seeds):
    base = gym_pendulum.make_controller("biased", 16, 30)  # lambda_0 = 1, eta in [2, 5]
    for start in ("given", "auto"):
        ctrl = with_rule(base, initial=start)
        ep = gym_pendulum.run_seeds(ctrl, range(seeds), 100)
        m = gym_pendulum.metrics(ep)
        yield ("pendulum K=16 T=30", start, ep.eta[:, 0], outside(ep.eta, (2, 5)),
               f"swung up {int(m.swung_up.sum())}/{seeds}, median cost {np.median(m.total_cost):.0f}")


def cartpole(seeds):
    source = (ROOT / "docs/tutorials/cartpole.py").read_text()
    namespace = {"__name__": "cartpole"}
    exec(compile(source[: source.index("\nbatch = ")], "cartpole.py", "exec"), namespace)  # up to its episodes
    base, x0, steps = namespace["controller"], namespace["x0"], namespace["steps"]
    wrap, cost = namespace["wrap_angle"], namespace["running_cost"]
    for start in ("given", "auto"):
        ctrl = with_rule(base, initial=start)
        keys = jnp.stack([jax.random.key(s) for s in range(seeds)])
        ep = jax.jit(jax.vmap(lambda k: run_episode(ctrl, ctrl.init(k), x0, steps, params=jnp.ones(2))))(keys)
        angle = np.abs(np.asarray(wrap(ep.states[:, :, 2])))
        upright = int((angle[:, -20:] < 0.1).all(axis=1).sum())
        total = np.asarray(jax.vmap(jax.vmap(lambda x, u: cost(x, u, 0, None)))(ep.states[:, 1:], ep.controls))
        yield ("cart-pole K=32 T=30", start, ep.eta[:, 0], outside(ep.eta, (2, 5)),
               f"upright {upright}/{seeds}, median cost {np.median(total.sum(axis=1)):.0f}")


def box(seeds, num_samples=16):
    scenario = thrown_box.ThrownBoxScenario()  # lambda_0 = 0.1, eta in [5, 10]
    base = scenario.controller("biased", num_samples)
    for start in ("given", "auto"):
        ctrl = with_rule(base, initial=start)

        @jax.jit
        def episode(key, throw, ctrl=ctrl):
            record = scenario.episode(ctrl, ctrl.init(jax.random.fold_in(key, 1)), throw)
            # eta of every step, replayed from the recorded controller states (the record keeps no eta)
            estimates = thrown_box.BoxEstimate(record.box_position, record.box_velocity)
            _, _, info = jax.vmap(ctrl.step)(record.controller_states, record.states[:-1], estimates)
            return record, info.eta

        runs = [episode(jax.random.key(s), scenario.throw(s)) for s in range(seeds)]
        eta = np.stack([np.asarray(e) for _, e in runs])
        collisions = sum(scenario.metrics(r)["collision"] for r, _ in runs)
        reached = sum(scenario.metrics(r)["reached"] for r, _ in runs)
        yield (f"thrown box K={num_samples} T=50", start, eta[:, 0], outside(eta, (5, 10)),
               f"collisions {collisions}/{seeds}, reached {reached}/{seeds}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    print(f"{'problem':22s} {'start':6s} {'eta at step 1':>18s} {'steps outside band':>20s}  outcome")
    for problem in (pendulum, cartpole, box):
        for name, start, eta1, off, outcome in problem(args.seeds):
            eta1 = np.asarray(eta1)
            print(f"{name:22s} {start:6s} {np.median(eta1):8.2f} [{eta1.min():.2f}, {eta1.max():.2f}] "
                  f"{np.median(off):10.0f} (max {off.max():3d})  {outcome}", flush=True)


if __name__ == "__main__":
    main()
