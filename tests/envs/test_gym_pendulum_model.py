"""Our JAX Pendulum model against gymnasium's Pendulum-v1, and Biased-MPPI swinging the real env up."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.demos import gym_pendulum as scen
from biased_mppi.envs import pendulum
from biased_mppi.models import gym_pendulum as model


def gym_steps(states, inputs):
    """gymnasium's next states [N, 2] and rewards [N] from each state [N, 2] with each input [N, 1]."""
    env = gymnasium.make(pendulum.ENV_ID).unwrapped  # no time limit: one step from each state
    env.reset(seed=0)
    nxt, rewards = [], []
    for x, u in zip(states, inputs):
        env.state = x.copy()
        _, reward, *_ = env.step(u.astype(np.float32))
        nxt.append(np.asarray(env.state))
        rewards.append(reward)
    return np.array(nxt), np.array(rewards)


def random_cases(n=400, seed=0):
    """States over two turns and beyond the speed limit, inputs beyond the torque limit (both clip)."""
    rng = np.random.default_rng(seed)
    states = np.stack([rng.uniform(-2 * np.pi, 2 * np.pi, n), rng.uniform(-9.0, 9.0, n)], axis=1)
    inputs = rng.uniform(-3.0, 3.0, (n, 1))
    return states, inputs


def test_model_matches_gymnasium_step_to_float32_precision():
    states, inputs = random_cases()
    expected, _ = gym_steps(states, inputs)
    assert (np.abs(inputs) > model.MAX_TORQUE).sum() > 50  # the torque clip is exercised
    assert (np.abs(expected[:, 1]) == model.MAX_SPEED).sum() > 20  # and the speed clip
    ours = np.asarray(jax.vmap(model.dynamics)(jnp.asarray(states, jnp.float32), jnp.asarray(inputs, jnp.float32)))
    # float32 against gymnasium's float64: a few ulps of |theta| <= 2 pi + 0.4 (measured max 4.4e-7, 7.0e-7)
    np.testing.assert_allclose(ours, expected, rtol=0, atol=2e-6)


def test_running_cost_is_gymnasiums_cost_within_the_bounds():
    # gymnasium charges the state *before* the step; our planner charges the state reached: same formula.
    states, inputs = random_cases(seed=1)
    inputs = np.clip(inputs, -model.MAX_TORQUE, model.MAX_TORQUE)
    _, rewards = gym_steps(states, inputs)
    ours = jax.vmap(model.running_cost)(jnp.asarray(states, jnp.float32), jnp.asarray(inputs, jnp.float32))
    np.testing.assert_allclose(np.asarray(ours), -rewards, rtol=2e-6, atol=1e-5)


def test_biased_mppi_swings_the_real_pendulum_up():
    # The demo's setting (K = 8, T = 30, 200 steps = 10 s), seed 0, from hanging down; tolerance: the
    # swing-up criterion, |wrap(theta)| < 0.1 rad at every one of the last 20 steps.
    ctrl = scen.make_controller("biased", 8, 30)
    episodes = pendulum.run_seeds(ctrl, [0], 200)
    np.testing.assert_allclose(episodes.states[0, 0], scen.X0)  # started where the demo says
    m = scen.gym_metrics(episodes.states, episodes.rewards)
    assert m.swung_up.all(), m.final_angle
    assert not episodes.fallback.any()
    assert np.all(np.abs(episodes.actions) <= model.MAX_TORQUE)
