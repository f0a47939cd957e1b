"""The code of the tutorial docs/tutorials/multiagent.md (its text is there), as a plain script:
`python docs/tutorials/multiagent.py` writes its figures into the current folder."""

# %% agents
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import EtaBand, MPPIConfig, knots, run_episode
from biased_mppi.core import AgentFeedbackPolicy, TwoStageController, agent_constant

AGENTS, DT, SPEED = 4, 0.1, 1.0
OBSTACLE, RADIUS = 0.4, 0.25  # m: the obstacle's radius (centred at the origin), each robot's radius
angles = np.arange(AGENTS) * 2 * np.pi / AGENTS + 0.1
starts = 3.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)  # [A, 2]
params = {"goals": jnp.asarray(-starts, jnp.float32)}  # every robot to the opposite side


def agent_dynamics(x_a, u_a, params):
    return x_a + DT * u_a


def agent_cost(x_a, u_a, t, agent, params):
    return jnp.sqrt(jnp.sum((x_a - params["goals"][agent]) ** 2) + 1e-6) + 0.01 * jnp.sum(u_a**2)


def in_obstacle(x_a, u_a, t, agent, params):  # a hard constraint: discards the agent's sample
    return jnp.sum(x_a**2) < (OBSTACLE + RADIUS) ** 2


def interaction_cost(x, t, params):  # on the joint state [A * 2]
    q = x.reshape(AGENTS, 2)
    gaps = [jnp.linalg.norm(q[i] - q[j]) for i in range(AGENTS) for j in range(i + 1, AGENTS)]
    return sum(100.0 * (gap < 2 * RADIUS + 0.1) for gap in gaps)

# %% ancillary
def to_goal(x_a, t, agent, params):
    return jnp.clip(2.0 * (params["goals"][agent] - x_a), -SPEED, SPEED)


def roundabout(x_a, t, agent, params):
    towards = params["goals"][agent] - x_a
    towards = towards / (jnp.linalg.norm(towards) + 1e-6)
    around = jnp.array([-x_a[1], x_a[0]]) / (jnp.linalg.norm(x_a) + 1e-6)  # counter-clockwise
    near = jnp.clip(2.0 - jnp.linalg.norm(x_a), 0.0, 1.0)  # within 2 m of the centre
    return jnp.clip(SPEED * (towards + 1.5 * near * around), -SPEED, SPEED)


ancillary = (AgentFeedbackPolicy(to_goal, "to_goal"), AgentFeedbackPolicy(roundabout, "roundabout"),
             agent_constant(jnp.zeros(2), "stop"))

# %% planners
config = MPPIConfig(horizon=30, num_samples=32, state_dim=2 * AGENTS, control_dim=2 * AGENTS, noise_cov=0.5,
                    lower=-SPEED, upper=SPEED, temperature=1.0, temperature_rule=EtaBand(5.0, 10.0),
                    sampler=knots(5))
planners = {
    "IA-MPPI": TwoStageController(config, AGENTS, agent_dynamics, agent_cost, interaction_cost,
                                  discard=in_obstacle),
    "Biased-IA-MPPI": TwoStageController(config, AGENTS, agent_dynamics, agent_cost, interaction_cost,
                                         discard=in_obstacle, ancillary=ancillary),
}
print(planners["Biased-IA-MPPI"].source_names)

# %% closed-loop
x0 = jnp.asarray(starts.reshape(-1), jnp.float32)
planner = planners["Biased-IA-MPPI"]
_, _, info = planner.step(planner.init(jax.random.key(0)), x0, params)
print("survivors per agent at the start:", np.asarray(info.agent_valid).sum(axis=1), f"of {config.num_samples}")

steps = 120
episodes = {name: jax.jit(lambda key, p=p: run_episode(p, p.init(key), x0, steps, params=params))(jax.random.key(1))
            for name, p in planners.items()}

goals = np.asarray(params["goals"])
for name, ep in episodes.items():
    q = np.asarray(ep.states).reshape(steps + 1, AGENTS, 2)
    arrived = np.linalg.norm(q - goals, axis=-1) < 0.2  # [N + 1, A]
    when = [f"{np.argmax(a) * DT:.1f}" if a.any() else "-" for a in arrived.T]
    pair = min(np.linalg.norm(q[:, i] - q[:, j], axis=-1).min() for i in range(AGENTS) for j in range(i + 1, AGENTS))
    print(f"{name:15s} within 0.2 m of the goal at [s]: {', '.join(when):22s} "
          f"farthest from its goal at the end: {np.linalg.norm(q[-1] - goals, axis=-1).max():.2f} m; "
          f"closest pair: {pair:.2f} m (touching: < {2 * RADIUS:.2f}); "
          f"closest to the obstacle's edge: {np.linalg.norm(q, axis=-1).min() - OBSTACLE:.2f} m")

# %% figure
fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
for ax, (name, ep) in zip(axes[:2], episodes.items()):
    q = np.asarray(ep.states).reshape(steps + 1, AGENTS, 2)
    ax.add_patch(plt.Circle((0, 0), OBSTACLE, color="grey", alpha=0.5))
    for a in range(AGENTS):
        ax.plot(q[:, a, 0], q[:, a, 1], lw=1.5)
        ax.plot(*starts[a], "o", color=f"C{a}")
        ax.plot(*goals[a], "x", color=f"C{a}", ms=9)
    ax.set(title=name, aspect="equal", xlim=(-3.6, 3.6), ylim=(-3.6, 3.6))
shares = np.asarray(episodes["Biased-IA-MPPI"].shares)
axes[2].stackplot(np.arange(steps) * DT, shares.T, labels=planners["Biased-IA-MPPI"].source_names)
axes[2].set(title="Biased-IA-MPPI: share of the weight", xlabel="time [s]", ylim=(0, 1))
axes[2].legend(loc="upper right", fontsize=8)
fig.tight_layout()
fig.savefig("multiagent.png", dpi=90)
plt.close(fig)
