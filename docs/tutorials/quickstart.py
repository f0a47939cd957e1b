"""The code of the getting-started page docs/getting-started.md (its text is there), as a plain script:
`python docs/tutorials/quickstart.py` writes its figures into the current folder."""

# %% model-cost
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import Controller, EtaBand, FeedbackPolicy, MPPIConfig, run_episode


def dynamics(x, u, params):  # x = [position, velocity], u = [force]
    return jnp.stack([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]])


def running_cost(x, u, t, params):  # params: the goal position
    return (x[0] - params) ** 2 + 0.1 * x[1] ** 2

# %% config
config = MPPIConfig(horizon=30, num_samples=64, state_dim=2, control_dim=1, noise_cov=0.5,
                    lower=-1.0, upper=1.0, temperature=1.0, temperature_rule=EtaBand(eta_min=2, eta_max=5))
try:
    MPPIConfig(horizon=30, num_samples=64, state_dim=2, control_dim=1, lower=1.0, upper=-1.0)
except ValueError as error:
    print("ValueError:", error)

# %% ancillary
def pd(x, t, params):
    return jnp.array([2.0 * (params - x[0]) - 1.5 * x[1]])


controller = Controller(config, dynamics, running_cost, ancillary=[FeedbackPolicy(pd, name="pd")])
print(controller.source_names)  # sample 0: pd, sample 1: the shifted plan, the rest Gaussian

# %% init-step
state = controller.init(jax.random.key(0))
x = jnp.zeros(2)
u, state, info = controller.step(state, x, 1.0)  # params = goal 1.0
print("u =", u)
print("eta =", info.eta, " lambda =", info.temperature, " fallback =", info.fallback)
print("shares:", {name: round(float(share), 3) for name, share in zip(controller.source_names, info.shares)})
print("plan", info.plan.shape, " predicted states", info.planned_states.shape)

# %% episode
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
