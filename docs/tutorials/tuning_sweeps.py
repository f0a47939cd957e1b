"""The code of the tuning guide's sweep (docs/tuning.md, its last section, holds the text), as a plain
script: `python docs/tutorials/tuning_sweeps.py` writes its table and figure into the current folder."""

# %% setup
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import (Controller, EtaBand, FeedbackPolicy, FixedTemperature, MPPIConfig, coloured, knots,
                         run_episode, white)
from biased_mppi.ancillary import pendulum_energy_pumping
from biased_mppi.models import gym_pendulum as pendulum
from biased_mppi.numerics import wrap_angle
from biased_mppi.demos import gym_pendulum as demo

SEEDS, STEPS = 8, 140
BASE = {"horizon": 30, "num_samples": 16, "state_dim": 2, "control_dim": 1, "noise_cov": 1.0, "lower": -pendulum.MAX_TORQUE,
            "upper": pendulum.MAX_TORQUE, "temperature": 1.0, "temperature_rule": EtaBand(2.0, 5.0), "sampler": white()}
# flags (energy, lqr): both on, both off, each alone
FLAGS = {"both": (1.0, 1.0), "none": (0.0, 0.0), "energy": (1.0, 0.0), "lqr": (0.0, 1.0)}


def switchable(policy: FeedbackPolicy, index: int, name: str) -> FeedbackPolicy:
    def switched(x, t, flags):  # flags [2]: 1.0 = this ancillary controller is on
        return jnp.where(flags[index] > 0.0, policy.policy(x, t, None), jnp.nan)

    return FeedbackPolicy(switched, name=name)


ANCILLARY = (switchable(pendulum_energy_pumping(), 0, "energy"), switchable(demo.pendulum_lqr(), 1, "lqr"))


def measure(temperatures=None, **overrides):
    """Run every flag setting x SEEDS seeds (x temperatures, if given: a fixed-lambda sweep) for one config.

    Returns {flag name: metrics dict} (or {(flag name, index of the temperature): ...})."""
    config = MPPIConfig(**{**BASE, **overrides})
    controller = Controller(config, pendulum.dynamics, pendulum.running_cost, ancillary=ANCILLARY)
    keys = jnp.stack([jax.random.key(seed) for seed in range(SEEDS)])
    flags = jnp.asarray(list(FLAGS.values()))
    temps = jnp.asarray([config.temperature] if temperatures is None else temperatures, jnp.float32)

    def one(temperature, flag, key):
        state = controller.init(key)._replace(temperature=temperature)
        return run_episode(controller, state, jnp.asarray(demo.X0, jnp.float32), STEPS, params=flag)

    batched = jax.vmap(jax.vmap(jax.vmap(one, (None, None, 0)), (None, 0, None)), (0, None, None))
    episodes = jax.jit(batched)(temps, flags, keys)  # fields [L, F, S, ...]
    out = {}
    for li, temperature in enumerate(np.asarray(temps)):
        for fi, flag in enumerate(FLAGS):
            ep = jax.tree.map(lambda leaf, li=li, fi=fi: leaf[li, fi], episodes)
            m = demo.metrics(ep)
            u = np.asarray(ep.controls[..., 0])
            upright = np.abs(np.asarray(wrap_angle(ep.states[:, :, 0]))) < demo.UPRIGHT_TOLERANCE
            first = np.where(upright.any(axis=1), upright.argmax(axis=1) * pendulum.DT, np.inf)
            row = {"swung_up": int(m.swung_up.sum()), "cost": float(np.median(m.total_cost)),
                   "t_up": float(np.median(first)),
                   "chatter": float(np.abs(np.diff(u, axis=1)).mean()), "eta": float(np.asarray(ep.eta).mean()),
                   "lambda": float(np.median(np.asarray(ep.temperature))),
                   "share": float(np.asarray(ep.shares[..., :2]).sum(-1).mean())}
            out[flag if temperatures is None else (flag, li)] = row
    return out

# %% sweeps
SWEEPS = [
    ("K", "4", {"num_samples": 4}),
    ("K", "16 (base)", {}),
    ("K", "64", {"num_samples": 64}),
    ("T", "10", {"horizon": 10}),
    ("T", "60", {"horizon": 60}),
    ("Sigma_s", "0.05", {"noise_cov": 0.05}),
    ("Sigma_s", "4", {"noise_cov": 4.0}),
    ("eta band", "[1, 1.2]", {"temperature_rule": EtaBand(1.0, 1.2)}),
    ("eta band", "[8, 12]", {"temperature_rule": EtaBand(8.0, 12.0)}),
    ("sampler", "knots(5)", {"sampler": knots(5)}),
    ("sampler", "coloured(1)", {"sampler": coloured(1.0)}),
]
rows = []
base = None
for parameter, value, overrides in SWEEPS:
    started = time.perf_counter()
    result = measure(**overrides)
    elapsed = time.perf_counter() - started
    if not overrides:
        base = result
    rows.append((parameter, value, result))
    print(f"{parameter} = {value}: swung up {result['both']['swung_up']}/{SEEDS} with, "
          f"{result['none']['swung_up']}/{SEEDS} without the ancillary samples ({elapsed:.1f} s)")
LAMBDAS = (0.01, 1.0, 100.0)
fixed = measure(temperatures=LAMBDAS, temperature_rule=FixedTemperature())
for i, lam in enumerate(LAMBDAS):
    rows.append(("fixed lambda", f"{lam:g}", {flag: fixed[(flag, i)] for flag in FLAGS}))

# %% table
def seconds(value):
    return f"{value:.2f}" if np.isfinite(value) else "-"


header = ("| parameter | value | swung up, with ancillary | time to upright [s], with | median cost, with | "
          "swung up, without | time to upright, without | median cost, without | chatter, with / without | "
          "mean eta, with | median lambda, with | ancillary share |\n" + "|---" * 12 + "|\n")
lines = []
for parameter, value, result in rows:
    w, n = result["both"], result["none"]
    lines.append(f"| {parameter} | {value} | {w['swung_up']}/{SEEDS} | {seconds(w['t_up'])} | {w['cost']:.0f} | "
                 f"{n['swung_up']}/{SEEDS} | {seconds(n['t_up'])} | {n['cost']:.0f} | "
                 f"{w['chatter']:.2f} / {n['chatter']:.2f} | {w['eta']:.1f} | {w['lambda']:.3g} | {w['share']:.2f} |")
ablation = ("\n\nWhich ancillary sample does the work (base setting, same seeds):\n\n"
            "| ancillary samples | swung up | time to upright [s] | median cost | chatter |\n|---|---|---|---|---|\n"
            + "\n".join(f"| {flag} | {base[flag]['swung_up']}/{SEEDS} | {seconds(base[flag]['t_up'])} | "
                        f"{base[flag]['cost']:.0f} | {base[flag]['chatter']:.2f} |"
                        for flag in ("both", "energy", "lqr", "none")))
table = header + "\n".join(lines) + ablation + "\n"
with open("tuning_sweeps.md", "w") as f:
    f.write(table)
print(table)

# %% figure
groups = list(dict.fromkeys(parameter for parameter, _, _ in rows))
fig, axes = plt.subplots(1, len(groups), figsize=(2.6 * len(groups), 3.0), sharey=True)
for ax, group in zip(axes, groups):
    mine = [(value, result) for parameter, value, result in rows if parameter == group]
    if group not in ("K", "fixed lambda"):
        mine = [("base", base)] + mine
    labels = [value.replace(" (base)", "") for value, _ in mine]
    x = np.arange(len(mine))
    ax.bar(x - 0.2, [r["both"]["swung_up"] for _, r in mine], 0.4, label="with ancillary")
    ax.bar(x + 0.2, [r["none"]["swung_up"] for _, r in mine], 0.4, label="without")
    ax.set_xticks(x, labels, rotation=30, fontsize=8)
    ax.set_title(group, fontsize=10)
axes[0].set_ylabel(f"swung up (of {SEEDS})")
axes[0].legend(fontsize=7, loc="lower right")
fig.tight_layout()
fig.savefig("tuning_sweeps.png", dpi=90)
plt.close(fig)
