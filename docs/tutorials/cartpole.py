"""The code of the tutorial docs/tutorials/cartpole.md (its text is there), as a plain script:
`python docs/tutorials/cartpole.py` writes its figures into the current folder."""

# %% model
import control
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from biased_mppi import Controller, EtaBand, FeedbackPolicy, MPPIConfig, run_episode
from biased_mppi.models import rk4
from biased_mppi.numerics import wrap_angle

CART_MASS, POLE_MASS, LENGTH, G = 1.0, 0.3, 0.5, 9.81  # kg, kg, m, m/s^2
DT, F_MAX = 0.05, 10.0  # s, N


def acceleration(x, force):
    """The cart's acceleration a [] for one state x [4] and force []."""
    s, c = jnp.sin(x[2]), jnp.cos(x[2])
    return (force + POLE_MASS * s * (LENGTH * x[3] ** 2 - G * c)) / (CART_MASS + POLE_MASS * s**2)


def derivative(x, u, params):
    """x [4], u [1] -> dx/dt [4]."""
    del params
    a = acceleration(x, u[0])
    alpha = (G * jnp.sin(x[2]) - a * jnp.cos(x[2])) / LENGTH
    return jnp.stack([x[1], a, x[3], alpha])


dynamics = rk4(derivative, DT)  # f(x [4], u [1], params) -> x_next [4]
print(dynamics(jnp.array([0.0, 0.0, jnp.pi, 0.0]), jnp.array([1.0]), None))

# %% cost
def running_cost(x, u, t, params):
    del t, params
    return (5.0 * wrap_angle(x[2]) ** 2 + 0.5 * x[0] ** 2 + 0.1 * x[1] ** 2 + 0.1 * x[3] ** 2
            + 1e-3 * u[0] ** 2)

# %% lqr
upright = jnp.zeros(4)
A = np.asarray(jax.jacfwd(derivative, argnums=0)(upright, jnp.zeros(1), None), np.float64)
B = np.asarray(jax.jacfwd(derivative, argnums=1)(upright, jnp.zeros(1), None), np.float64)
gain, _, poles = control.lqr(A, B, np.diag([1.0, 1.0, 10.0, 1.0]), np.array([[0.1]]))
print("K =", np.round(gain, 2), " closed-loop poles:", np.round(poles, 2))
gain = jnp.asarray(gain, jnp.float32)


def lqr(x, t, params):
    del t, params
    error = x.at[2].set(wrap_angle(x[2]))
    return -gain @ error  # [1]

# %% swing-up
def pole_energy(x):
    return 0.5 * POLE_MASS * LENGTH**2 * x[3] ** 2 + POLE_MASS * G * LENGTH * (jnp.cos(x[2]) - 1.0)


def swing_up(x, t, params, energy_gain=8.0):
    del t, params
    s, c = jnp.sin(x[2]), jnp.cos(x[2])
    direction = jnp.where(x[3] * c >= 0.0, 1.0, -1.0)  # at rest, push anyway
    wanted = energy_gain * pole_energy(x) * direction - 1.0 * x[0] - 1.0 * x[1]
    force = wanted * (CART_MASS + POLE_MASS * s**2) - POLE_MASS * s * (LENGTH * x[3] ** 2 - G * c)
    return force[None]

# %% config
config = MPPIConfig(horizon=30, num_samples=32, state_dim=4, control_dim=1, noise_cov=25.0,
                    lower=-F_MAX, upper=F_MAX, temperature=1.0, temperature_rule=EtaBand(2.0, 5.0))

# %% variants
def switchable(policy, index):
    def switched(x, t, params):  # params: [2] flags, 1.0 = on
        return jnp.where(params[index] > 0.0, policy(x, t, params), jnp.nan)

    return switched


controller = Controller(config, dynamics, running_cost, ancillary=(
    FeedbackPolicy(switchable(swing_up, 0), name="energy"), FeedbackPolicy(switchable(lqr, 1), name="lqr")))
variants = {"MPPI": [0.0, 0.0], "energy only": [1.0, 0.0], "lqr only": [0.0, 1.0], "Biased-MPPI": [1.0, 1.0]}
print(controller.source_names)

# %% closed-loop
x0 = jnp.array([0.0, 0.0, jnp.pi, 0.0])
keys = jnp.stack([jax.random.key(seed) for seed in range(6)])
flags = jnp.array(list(variants.values()))  # [4, 2]
steps = 120  # 6 s


def episode(flag, key):
    return run_episode(controller, controller.init(key), x0, steps, params=flag)


batch = jax.jit(jax.vmap(jax.vmap(episode, in_axes=(None, 0)), in_axes=(0, None)))(flags, keys)
episodes = {name: jax.tree.map(lambda leaf, i=i: leaf[i], batch) for i, name in enumerate(variants)}

episode_cost = jax.vmap(jax.vmap(lambda x, u: running_cost(x, u, 0, None)))
print(f"{'ancillary':12s} {'upright':>8s} {'median cost':>12s} {'max |p| [m]':>12s}")
for name, ep in episodes.items():
    angle = np.abs(np.asarray(wrap_angle(ep.states[:, :, 2])))
    upright = int((angle[:, -20:] < 0.1).all(axis=1).sum())
    cost = np.median(np.asarray(episode_cost(ep.states[:, 1:], ep.controls)).sum(axis=1))
    reach = np.abs(np.asarray(ep.states[:, :, 0])).max()
    print(f"{name:12s} {upright:>6d}/6 {cost:12.0f} {reach:12.1f}")

# %% figure
t = np.arange(steps + 1) * DT
fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
for ax, name in zip(axes[:2], ("MPPI", "Biased-MPPI")):
    ax.plot(t, np.asarray(wrap_angle(episodes[name].states[:, :, 2])).T, lw=1)
    ax.set(title=name, xlabel="time [s]", ylabel="theta [rad] (0 = upright)", ylim=(-3.3, 3.3))
shares = np.asarray(episodes["Biased-MPPI"].shares).mean(axis=0)
names = controller.source_names
axes[2].stackplot(t[:-1], shares.T, labels=names)
axes[2].set(title="Biased-MPPI: share of the weight", xlabel="time [s]", ylim=(0, 1))
axes[2].legend(loc="upper right", fontsize=8)
fig.tight_layout()
fig.savefig("cartpole.png", dpi=90)
plt.close(fig)
