"""A whole closed loop as one `lax.scan`: `biased_mppi.run_episode` on the gym pendulum, with a plant
that is not the controller's model, and what the returned `Episode` lets you look at afterwards:
eta against its band, lambda, each proposal's share, the fallback flag, and any single step replayed
with every sample recorded.
"""

# %%
# ## The controller
#
# The shipped gym pendulum (`biased_mppi.models.gym_pendulum`: `x = [theta, theta_dot]`, 0 upright,
# torque bounded to 2) and two of the shipped ancillary controllers: energy pumping, and a discrete
# LQR at the top synthesised on the `jax.jacfwd` linearisation (`biased_mppi.ancillary`).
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

# %%
# ## One step, eagerly
#
# `init` builds the state pytree (plan, lambda, key, step counter); `step` returns the input, the
# next state and a `StepInfo`. Called eagerly it returns NumPy arrays.
x0 = jnp.array([np.pi, 0.0])  # hanging down
state = controller.init(jax.random.key(0))
u, next_state, info = controller.step(state, x0)
print("u =", u, " eta =", info.eta, " lambda =", info.temperature)
print({name: round(float(share), 3) for name, share in zip(controller.source_names, info.shares)})

# %%
# ## A plant that is not the model
#
# The controller plans with the nominal pendulum; the plant it drives is 30 % heavier. Any
# `plant(x, u, plant_params) -> x_next` will do; `plant_params` is traced, so it can be vmapped
# (next tutorial). Here: the model's equations with the rod's mass as the plant's parameter.

heavier_pendulum = pendulum.dynamics_with_mass


# %%
# ## The episode under `jit`
#
# `run_episode(controller, state, x0, num_steps, params=None, plant=None, plant_params=None)` is one
# `lax.scan` over the steps; under `jax.jit` it compiles once. The second call reuses the program.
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

# %%
# ## Replaying one step with every sample
#
# `Episode.controller_states` holds the state *before* each step, so step k can be replayed exactly.
# `controller.recording()` is the same controller with `record_samples=True`: its info also holds
# every sampled input sequence `[K, T, m]` and rollout `[K, T + 1, n]`.
k = 12
state_k = jax.tree.map(lambda leaf: leaf[k], ep.controller_states)
u_k, _, info_k = controller.recording().step(state_k, ep.states[k])
print("replayed input equals the episode's:", bool(np.allclose(u_k, ep.controls[k])))
print("sources of the samples:", [controller.source_names[s] for s in info_k.sources[:4]], "...")

# %%
# ## What the episode shows
#
# Top left: the angle, with the input. Top right: eta each step against the band [2, 5], which
# the rule keeps it near by moving lambda (bottom left, log scale). Bottom right: the samples of
# step 12 coloured by cost (darker is cheaper), the two ancillary rollouts drawn over them.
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
