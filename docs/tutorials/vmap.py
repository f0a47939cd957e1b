"""The code of the tutorial docs/tutorials/vmap.md (its text is there), as a plain script:
`python docs/tutorials/vmap.py` writes its figures into the current folder."""

# %% seeds
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import Controller, FixedTemperature, MPPIConfig, run_episode
from biased_mppi.models import gym_pendulum as pendulum
from biased_mppi.numerics import wrap_angle
from biased_mppi.demos import gym_pendulum as demo

config = MPPIConfig(horizon=30, num_samples=32, state_dim=2, control_dim=1, noise_cov=1.0,
                    lower=-pendulum.MAX_TORQUE, upper=pendulum.MAX_TORQUE, temperature=1.0,
                    temperature_rule=FixedTemperature(), weighting="classic")
classic = Controller(config, pendulum.dynamics, pendulum.running_cost)
x0 = jnp.array([np.pi, 0.0])
steps, seeds = 100, 8
keys = jax.random.split(jax.random.key(0), seeds)


def swung_up(states):
    """[..., N + 1, 2] -> [...] bool: |theta| < 0.1 rad during the whole last second."""
    return (np.abs(np.asarray(wrap_angle(states[..., -20:, 0]))) < 0.1).all(axis=-1)


def total_cost(states, controls):
    """[..., N + 1, 2], [..., N, 1] -> [...] the episode's gym cost."""
    per_step = jnp.vectorize(lambda x, u: pendulum.running_cost(x, u), signature="(n),(m)->()")
    return np.asarray(per_step(states[..., 1:, :], controls).sum(axis=-1))


by_seed = jax.jit(jax.vmap(lambda key: run_episode(classic, classic.init(key), x0, steps)))(keys)
print("states", by_seed.states.shape, " swung up:", int(swung_up(by_seed.states).sum()), f"/ {seeds}")

# %% vmap-equals-loop
alone = jax.jit(lambda key: run_episode(classic, classic.init(key), x0, steps))(keys[2])
print("vmap == loop:", bool(np.allclose(alone.states, by_seed.states[2], atol=1e-5)))

# %% lambda-sweep
lambdas = jnp.logspace(-2, 2, 9)


def with_temperature(temperature, key):
    state = classic.init(key)._replace(temperature=temperature.astype(jnp.float32))
    return run_episode(classic, state, x0, steps)


sweep = jax.jit(jax.vmap(jax.vmap(with_temperature, in_axes=(None, 0)), in_axes=(0, None)))
started = time.perf_counter()
by_lambda = jax.block_until_ready(sweep(lambdas, keys))
print(f"{by_lambda.states.shape[0] * by_lambda.states.shape[1]} episodes in {time.perf_counter() - started:.1f} s "
      "(compilation included)")
lambda_up = swung_up(by_lambda.states).mean(axis=1)
lambda_cost = np.median(total_cost(by_lambda.states, by_lambda.controls), axis=1)
for lam, up, cost in zip(np.asarray(lambdas), lambda_up, lambda_cost):
    print(f"lambda = {lam:8.3f}: swung up {up:4.0%}, median cost {cost:6.0f}")

# %% plant-sweep
biased = demo.make_controller("biased", num_samples=16)
masses = jnp.linspace(0.5, 2.0, 7)
long_steps = 160


plant = pendulum.dynamics_with_mass  # the model's equations, the rod's mass as the plant's parameter


def with_mass(mass, key):
    return run_episode(biased, biased.init(key), x0, long_steps, plant=plant, plant_params=mass)


by_mass = jax.jit(jax.vmap(jax.vmap(with_mass, in_axes=(None, 0)), in_axes=(0, None)))(masses, keys)
mass_up = swung_up(by_mass.states).mean(axis=1)
mass_cost = np.median(total_cost(by_mass.states, by_mass.controls), axis=1)
for mass, up, cost in zip(np.asarray(masses), mass_up, mass_cost):
    print(f"plant mass {mass:4.2f} kg: swung up {up:4.0%}, median cost {cost:6.0f}")

# %% figure
fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
axes[0].semilogx(np.asarray(lambdas), lambda_cost, "o-")
axes[0].set(xlabel="lambda", ylabel="median episode cost", title=f"classic MPPI, K = {config.num_samples}")
ax = axes[0].twinx()
ax.semilogx(np.asarray(lambdas), lambda_up, "s--", color="tab:orange")
ax.set(ylabel="swung up (fraction)", ylim=(-0.05, 1.05))
axes[1].plot(np.asarray(masses), mass_cost, "o-")
axes[1].axvline(pendulum.MASS, color="grey", ls=":", label="model's mass")
axes[1].set(xlabel="plant mass [kg]", ylabel="median episode cost", title="Biased-MPPI, K = 16, plant mismatch")
axes[1].legend()
fig.tight_layout()
fig.savefig("vmap.png", dpi=90)
plt.close(fig)
