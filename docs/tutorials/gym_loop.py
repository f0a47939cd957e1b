"""The code of the page docs/gymnasium.md (its text is there), as a plain script:
`python docs/tutorials/gym_loop.py` writes its table and figure into the current folder."""

# %% controllers
import gymnasium
import jax
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi.envs import run_gym, stack_episodes, unwrapped_state
from biased_mppi.numerics import wrap_angle
from biased_mppi.robot import SafeAction
from biased_mppi.demos import gym_pendulum as scenario

K, T = 8, 30  # the demo's: 8 samples, a 1.5 s horizon
controllers = {method: scenario.make_controller(method, K, T) for method in scenario.METHODS}
for method, controller in controllers.items():
    print(f"{method:8s} weighting {controller.config.weighting_name}, samples {controller.source_names}")

# %% one-run
env = gymnasium.make("Pendulum-v1")  # gymnasium's TimeLimit: 200 steps
biased = controllers["biased"]
episode = run_gym(biased, env, 200, seed=0, state_of=unwrapped_state, initial_state=scenario.X0)
env.close()
print("steps:", episode.num_steps, " truncated at the end:", bool(episode.truncated[-1]))
print("states", episode.states.shape, " actions", episode.actions.shape, episode.actions.dtype,
      " rewards", episode.rewards.shape)
print("final |theta| =", round(float(abs(wrap_angle(episode.states[-1, 0]))), 4), "rad; gymnasium's return:",
      round(float(episode.rewards.sum()), 1))

# %% info
names = biased.source_names
print("eta:  first", round(float(episode.eta[0]), 2), " median", round(float(np.median(episode.eta)), 2))
print("lambda: first", round(float(episode.temperature[0]), 3), " last", round(float(episode.temperature[-1]), 3))
shares = episode.shares.mean(axis=0)  # [P], one per proposal
print("mean share of the weight:", {name: round(float(share), 3) for name, share in zip(names, shares)})
print("steps that fell back:", int(episode.fallback.sum()), " best sample's cost at step 0:",
      round(float(episode.best_cost[0]), 1))

k = 12  # replay step k with every sample recorded
state_k = jax.tree.map(lambda leaf: leaf[k], episode.controller_states)  # the state before step k
u, _, info = biased.recording().step(state_k, episode.states[k])
print(f"step {k} replayed: the same action {bool(np.allclose(u, episode.actions[k], atol=1e-5))}; "
      f"sampled rollouts {info.sampled_states.shape}")

# %% state-of
rng = np.random.default_rng(0)


def noisy_state(env):  # a state estimate with 0.01 rad and 0.01 rad/s of sensor noise
    return unwrapped_state(env) + rng.normal(0.0, 0.01, size=2)


env = gymnasium.make("Pendulum-v1")
noisy = run_gym(biased, env, 200, seed=0, state_of=noisy_state, initial_state=scenario.X0,
                safe_action=SafeAction.zero("no torque"))
env.close()
print("with a noisy state: final |theta| =", round(float(abs(wrap_angle(noisy.states[-1, 0]))), 4), "rad")

# %% seeds
SEEDS, STEPS = range(10), 200  # the demo's: 10 runs of 10 s
runs = {}
for method, controller in controllers.items():
    episodes = []
    for seed in SEEDS:
        env = gymnasium.make("Pendulum-v1", max_episode_steps=STEPS)
        episodes.append(run_gym(controller, env, STEPS, seed, initial_state=scenario.X0))
        env.close()
    runs[method] = stack_episodes(episodes)  # fields [S, ...]

labels = {"classic": "classic MPPI (fixed lambda, no ancillary)", "biased": "Biased-MPPI (energy + LQR, eta band)"}
lines = ["| method | swung up | median total cost | median final abs(theta) [rad] |", "|---|---|---|---|"]
for method, ep in runs.items():
    m = scenario.gym_metrics(ep.states, ep.rewards)
    lines.append(f"| {labels[method]} | {int(m.swung_up.sum())}/{len(SEEDS)} | {np.median(m.total_cost):.1f} | "
                 f"{np.median(m.final_angle):.3f} |")
with open("gym_loop_demo.md", "w") as f:
    f.write("\n".join(lines) + "\n")  # the page includes it
print(f"{len(runs)} methods x {len(SEEDS)} seeds x {STEPS} steps; the table: gym_loop_demo.md")

# %% figure
t = np.arange(STEPS + 1) * 0.05
fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
for ax, method in zip(axes[:2], runs):
    ax.plot(t, np.asarray(wrap_angle(runs[method].states[:, :, 0])).T, lw=1)
    ax.axhspan(-scenario.UPRIGHT_TOLERANCE, scenario.UPRIGHT_TOLERANCE, color="tab:green", alpha=0.2)
    ax.set(title=labels[method], xlabel="time [s]", ylabel="theta [rad] (0 = upright)", ylim=(-3.3, 3.3))
axes[2].stackplot(t[:-1], runs["biased"].shares.mean(axis=0).T, labels=names)
axes[2].set(title="Biased-MPPI: share of the weight", xlabel="time [s]", ylim=(0, 1))
axes[2].legend(loc="upper right", fontsize=8)
fig.tight_layout()
fig.savefig("gym_loop.png", dpi=90)
plt.close(fig)
