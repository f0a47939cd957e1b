"""The Python API in five minutes, on the smallest problem there is: a double integrator (a cart on a
line, pushed by a bounded force) driven to a goal.
"""

# %%
# ## 1. A model and a cost
#
# The model is any `dynamics(x, u, params) -> x_next` for one state `x [n]` and one input `u [m]`;
# the cost is `running_cost(x_next, u, t, params) -> []`, charged on the state that `u` leads to
# (t is the horizon step, 0..T-1). `params` is whatever you pass to `step`: here the goal. The
# library vectorises both over the samples.
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import Controller, EtaBand, FeedbackPolicy, MPPIConfig, run_episode


def dynamics(x, u, params):  # x = [position, velocity], u = [force]
    return jnp.stack([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]])


def running_cost(x, u, t, params):  # params: the goal position
    return (x[0] - params) ** 2 + 0.1 * x[1] ** 2


# %%
# ## 2. The configuration
#
# `MPPIConfig` holds everything static (shapes, counts, bounds, the rules): T inputs per plan, K
# samples per step, the sampling covariance Sigma_s, the input bounds, the initial temperature
# lambda and the rule that adapts it. It is validated when it is built, and its errors say what
# to change.
config = MPPIConfig(horizon=30, num_samples=64, state_dim=2, control_dim=1, noise_cov=0.5,
                    lower=-1.0, upper=1.0, temperature=1.0, temperature_rule=EtaBand(eta_min=2, eta_max=5))
try:
    MPPIConfig(horizon=30, num_samples=64, state_dim=2, control_dim=1, lower=1.0, upper=-1.0)
except ValueError as error:
    print("ValueError:", error)

# %%
# ## 3. An ancillary controller
#
# An ancillary controller proposes one of the K samples every step. A `FeedbackPolicy` is a
# closed-loop policy `policy(x, t, params) -> u`, evaluated on its own rollout at every horizon
# step: here a PD controller towards the goal. Any mix of proposals is fine: the "biased" weighting
# (the default) needs no density for them.


def pd(x, t, params):
    return jnp.array([2.0 * (params - x[0]) - 1.5 * x[1]])


controller = Controller(config, dynamics, running_cost, ancillary=[FeedbackPolicy(pd, name="pd")])
print(controller.source_names)  # sample 0: pd, sample 1: the shifted plan, the rest Gaussian

# %%
# ## 4. `init` and `step`
#
# `init(key)` builds the controller state (a pytree: plan, temperature, key, step counter). `step`
# is pure: it returns the input to apply, the next state and a `StepInfo` with what a user debugs
# with (costs, weights, eta, lambda, each sample's proposal, each proposal's share of the weight,
# the new plan and its predicted states, a fallback flag).
state = controller.init(jax.random.key(0))
x = jnp.zeros(2)
u, state, info = controller.step(state, x, 1.0)  # params = goal 1.0
print("u =", u)
print("eta =", info.eta, " lambda =", info.temperature, " fallback =", info.fallback)
print("shares:", {name: round(float(share), 3) for name, share in zip(controller.source_names, info.shares)})
print("plan", info.plan.shape, " predicted states", info.planned_states.shape)

# %%
# ## 5. A closed loop with `run_episode`
#
# `run_episode(controller, state, x0, num_steps, params)` runs the whole loop as one `lax.scan`
# (here the plant is the model itself); under `jax.jit` it compiles once.
episode = jax.jit(lambda s: run_episode(controller, s, x, 60, params=1.0))(controller.init(jax.random.key(0)))
print("final state:", np.round(np.asarray(episode.states[-1]), 3))
print("mean eta:", round(float(episode.eta.mean()), 2), " pd's mean share:", round(float(episode.shares[:, 0].mean()), 3))

fig, ax = plt.subplots(figsize=(6, 2.8))
t = np.arange(61) * 0.1
ax.plot(t, np.asarray(episode.states[:, 0]), label="position")
ax.step(t[:-1], np.asarray(episode.controls[:, 0]), where="post", label="force")
ax.axhline(1.0, color="grey", ls=":", label="goal")
ax.set(xlabel="time [s]")
ax.legend()
fig.tight_layout()
fig.savefig("quickstart.png", dpi=90)
plt.close(fig)
