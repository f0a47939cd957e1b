"""The code of the tutorial docs/tutorials/closed_loop.md (its text is there), as a plain script:
`python docs/tutorials/closed_loop.py` writes its figures into the current folder."""

# %% controller
import time

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import Controller, EtaBand, MPPIConfig, run_episode
from biased_mppi.ancillary import dlqr_gain, linearize, lqr_policy, pendulum_energy_pumping
from biased_mppi.models import gym_pendulum as pendulum
from biased_mppi.numerics import wrap_angle

a, b = linearize(pendulum.dynamics, [0.0, 0.0], [0.0])
lqr = lqr_policy(dlqr_gain(a, b, [1.0, 0.1], [0.01]), [0.0, 0.0], [0.0], angle_indices=(0,), name="lqr")
band = EtaBand(eta_min=2.0, eta_max=5.0)
config = MPPIConfig(horizon=30, num_samples=16, state_dim=2, control_dim=1, noise_cov=1.0,
                    lower=-pendulum.MAX_TORQUE, upper=pendulum.MAX_TORQUE, temperature=1.0,
                    temperature_rule=band)
controller = Controller(config, pendulum.dynamics, pendulum.running_cost,
                        ancillary=(pendulum_energy_pumping(), lqr))

# %% one-step
x0 = jnp.array([np.pi, 0.0])  # hanging down
state = controller.init(jax.random.key(0))
u, next_state, info = controller.step(state, x0)
print("u =", u, " eta =", info.eta, " lambda =", info.temperature)
print({name: round(float(share), 3) for name, share in zip(controller.source_names, info.shares)})

# %% plant
heavier_pendulum = pendulum.dynamics_with_mass

# %% episode
steps = 100  # 5 s


@jax.jit
def episode(state, mass):
    return run_episode(controller, state, x0, steps, plant=heavier_pendulum, plant_params=mass)


for call in ("first call (trace, compile, run)", "second call (run)"):
    started = time.perf_counter()
    ep = jax.block_until_ready(episode(state, 1.3))
    print(f"{call}: {1e3 * (time.perf_counter() - started):.1f} ms")

angle = np.abs(np.asarray(wrap_angle(ep.states[:, 0])))
print("final |theta| =", round(float(angle[-1]), 4), "rad;  steps that fell back:", int(ep.fallback.sum()))
print("fields:", ", ".join(f"{name} {tuple(getattr(ep, name).shape)}" for name in ("states", "controls", "eta",
                                                                                 "temperature", "shares")))

# %% replay
k = 12
state_k = jax.tree.map(lambda leaf: leaf[k], ep.controller_states)
u_k, _, info_k = controller.recording().step(state_k, ep.states[k])
print("replayed input equals the episode's:", bool(np.allclose(u_k, ep.controls[k])))
print("sources of the samples:", [controller.source_names[s] for s in info_k.sources[:4]], "...")

# %% figure
t = np.arange(steps + 1) * pendulum.DT
fig, axes = plt.subplots(2, 2, figsize=(11, 6.2))
axes[0, 0].plot(t, np.asarray(wrap_angle(ep.states[:, 0])), label="theta [rad]")
axes[0, 0].step(t[:-1], np.asarray(ep.controls[:, 0]), where="post", label="u [N m]")
axes[0, 0].set(xlabel="time [s]", title="closed loop (plant 30 % heavier)")
axes[0, 0].legend()
axes[0, 1].plot(t[:-1], np.asarray(ep.eta), label="eta")
axes[0, 1].axhspan(band.eta_min, band.eta_max, color="tab:green", alpha=0.2, label="band")
axes[0, 1].set(xlabel="time [s]", title="eta", ylim=(0, config.num_samples))
axes[0, 1].legend()
axes[1, 0].semilogy(t[:-1], np.asarray(ep.temperature))
axes[1, 0].set(xlabel="time [s]", title="lambda (temperature)")
costs = np.asarray(info_k.costs)
order = np.argsort(-costs)
colours = plt.cm.viridis_r((costs - costs.min()) / (np.ptp(costs) + 1e-9))
horizon_t = np.arange(config.horizon + 1) * pendulum.DT
for i in order:
    axes[1, 1].plot(horizon_t, np.asarray(info_k.sampled_states[i, :, 0]), color=colours[i], lw=0.8)
for j, name in enumerate(controller.source_names[:2]):
    axes[1, 1].plot(horizon_t, np.asarray(info_k.sampled_states[j, :, 0]), lw=2.5, label=name)
axes[1, 1].set(xlabel="horizon [s]", ylabel="theta [rad]", title=f"the {config.num_samples} samples of step {k}")
axes[1, 1].legend()
fig.tight_layout()
fig.savefig("closed_loop.png", dpi=90)
plt.close(fig)
