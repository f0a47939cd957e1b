"""Our JAX mountain-car model against gymnasium's MountainCarContinuous-v0, the energy-pumping ancillary,
and the two controllers of examples/mountain_car.py against the real env."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from biased_mppi.envs import mountain_car as mc
from biased_mppi.envs import run_gym


def random_cases(n=400, seed=0):
    """States [n, 2] float32 (the env keeps its state in float32) and inputs [n, 1] beyond +-1 (clipped):
    a tenth of the states against the left wall moving left, a tenth at the right end moving right, the
    rest anywhere, at any speed up to the limit."""
    rng = np.random.default_rng(seed)
    states = np.stack([rng.uniform(mc.MIN_POSITION, mc.MAX_POSITION, n), rng.uniform(-mc.MAX_SPEED, mc.MAX_SPEED, n)],
                      axis=1)
    tenth = n // 10
    states[:tenth] = np.stack([mc.MIN_POSITION + rng.uniform(0, 0.02, tenth), np.full(tenth, -mc.MAX_SPEED)], 1)
    states[tenth:2 * tenth] = np.stack([mc.MAX_POSITION - rng.uniform(0, 0.02, tenth), np.full(tenth, mc.MAX_SPEED)], 1)
    return states.astype(np.float32), rng.uniform(-2.0, 2.0, (n, 1)).astype(np.float32)


def test_model_matches_gymnasium_step_to_float32_precision():
    states, inputs = random_cases()
    env = gymnasium.make(mc.ENV_ID).unwrapped  # no time limit: one step from each state
    env.reset(seed=0)
    expected, terminated = [], []
    for x, u in zip(states, inputs):
        env.state = x.copy()
        _, _, term, _, _ = env.step(u)
        expected.append(np.asarray(env.state))
        terminated.append(term)
    expected = np.array(expected)
    # every clip is exercised: the force, the speed limit, the left wall (velocity zeroed), the right end
    assert (np.abs(inputs) > mc.MAX_FORCE).sum() > 100
    assert (np.abs(expected[:, 1]) == np.float32(mc.MAX_SPEED)).sum() > 10
    assert ((expected[:, 0] == np.float32(mc.MIN_POSITION)) & (expected[:, 1] == 0)).sum() > 20
    assert (expected[:, 0] == np.float32(mc.MAX_POSITION)).sum() > 20
    ours = np.asarray(jax.vmap(mc.dynamics)(jnp.asarray(states), jnp.asarray(inputs)))
    # float32 against gymnasium's float64 arithmetic rounded to float32: about an ulp (measured 6.0e-8, 7.5e-9)
    np.testing.assert_allclose(ours[:, 0], expected[:, 0], rtol=0, atol=2e-7)
    np.testing.assert_allclose(ours[:, 1], expected[:, 1], rtol=0, atol=2e-8)
    np.testing.assert_array_equal(np.asarray(mc.at_goal(jnp.asarray(expected))), terminated)


def test_energy_pumping_alone_reaches_the_flag():
    policy = mc.energy_pumping().policy
    env = gymnasium.make(mc.ENV_ID)
    for seed in range(3):
        env.reset(seed=seed)
        for step in range(150):
            u = np.asarray(policy(jnp.asarray(env.unwrapped.state), step, None), np.float32)
            _, _, terminated, _, _ = env.step(u)
            if terminated:
                break
        assert terminated and step < 120, (seed, step)


def test_the_pumping_ancillary_is_what_reaches_the_flag_at_a_small_k():
    # K = 16, T = 100, seed 0, the real env: Biased-MPPI reaches the flag well within the env's 999 steps;
    # classic MPPI with the same samples finds no rollout that reaches it and stays in the valley.
    ctrl = mc.make_controller("biased", 16)
    biased = run_gym(ctrl, gymnasium.make(mc.ENV_ID), 300, seed=0)
    assert biased.terminated[-1] and biased.num_steps < 200, biased.num_steps
    assert mc.at_goal(biased.states[-1])
    # Early on the pump's rollout is the one that reaches the flag: it carries much of the weight (measured:
    # all of it at step 1, 0.47 on average over the first 10 steps; the plan, which follows it, most of the rest).
    assert biased.shares[:10, ctrl.source_names.index("pump")].mean() > 0.3
    classic = run_gym(mc.make_controller("classic", 16), gymnasium.make(mc.ENV_ID), 300, seed=0)
    assert classic.num_steps == 300 and not classic.terminated.any()
    assert classic.states[:, 0].max() < 0.0
