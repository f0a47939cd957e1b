"""run_gym: our controller against a real gymnasium env (Pendulum-v1), its checks, replay and compilation."""

import dataclasses
import functools

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.core import Controller, MPPIConfig
from biased_mppi.demos import gym_pendulum as scen
from biased_mppi.envs import pendulum, run_gym, stack_episodes
from biased_mppi.loop import run_episode
from biased_mppi.models import gym_pendulum as model


def controller(**overrides):
    return scen.make_controller("biased", 8, 15, **overrides)


@functools.cache
def shared():
    """One controller for the tests that only run it: compiled once for the module."""
    return controller()


def test_it_runs_the_env_from_the_given_state_and_records_what_the_env_did():
    ctrl = shared()
    ep = run_gym(ctrl, pendulum.make_env(), 30, seed=3, initial_state=scen.X0)
    assert ep.num_steps == 30 and ep.states.shape == (31, 2)
    np.testing.assert_allclose(ep.states[0], scen.X0)
    # The rewards are the env's: gymnasium's cost of each state before the step.
    np.testing.assert_allclose(-ep.rewards, jax.vmap(model.running_cost)(ep.states[:-1], ep.actions), rtol=1e-5)
    shares = ep.shares.sum(axis=1)
    np.testing.assert_allclose(shares, 1.0, rtol=1e-5)
    assert not ep.terminated.any() and not ep.truncated.any()


def test_it_equals_our_own_loop_with_the_model_as_plant():
    # Same controller, key and start: the env and our model agree to float32, so the two loops take the
    # same steps until the rounding differences grow (the swing-up is unstable): 20 steps here.
    ctrl = shared()
    ep = run_gym(ctrl, pendulum.make_env(), 20, seed=0, initial_state=scen.X0)
    ours = run_episode(ctrl, ctrl.init(jax.random.key(0)), jnp.asarray(scen.X0, jnp.float32), 20)
    np.testing.assert_allclose(ep.states, ours.states, atol=1e-4)
    np.testing.assert_allclose(ep.actions, ours.controls, atol=1e-4)


def test_a_recorded_step_replays_exactly():
    ctrl = shared()
    ep = run_gym(ctrl, pendulum.make_env(), 15, seed=1, initial_state=scen.X0)
    for k in (0, 7, 14):
        state = jax.tree.map(lambda a, k=k: a[k], ep.controller_states)
        u, _, info = ctrl.recording().step(state, ep.states[k])
        np.testing.assert_allclose(u, ep.actions[k], rtol=1e-6)
        assert info.sampled_states.shape == (8, 16, 2)


def test_the_episode_stops_when_the_env_truncates():
    ep = run_gym(shared(), pendulum.make_env(max_episode_steps=12), 50, seed=0)
    assert ep.num_steps == 12 and ep.truncated[-1] and not ep.truncated[:-1].any()
    with pytest.raises(ValueError, match="equal length"):
        stack_episodes([ep, run_gym(shared(), pendulum.make_env(max_episode_steps=5), 50, seed=0)])


def test_a_second_run_does_not_recompile():
    traces = []

    def counting_cost(x, u, t=None, params=None):
        traces.append(1)  # runs only while JAX traces the step
        return model.running_cost(x, u, t, params)

    ctrl = dataclasses.replace(shared(), running_cost=counting_cost)
    run_gym(ctrl, pendulum.make_env(), 5, seed=0, initial_state=scen.X0)
    traced = len(traces)
    assert traced > 0
    run_gym(ctrl, pendulum.make_env(), 5, seed=1)  # another seed and start state (float64 from the env)
    assert len(traces) == traced


def test_an_env_that_does_not_match_the_controller_is_refused_before_any_step():
    env = pendulum.make_env()
    with pytest.raises(ValueError, match="not inside the env's action space"):
        run_gym(controller(lower=-3.0, upper=3.0), env, 5, seed=0)
    with pytest.raises(ValueError, match="not inside the env's action space"):
        run_gym(controller(lower=None, upper=None), env, 5, seed=0)
    two_inputs = MPPIConfig(horizon=5, num_samples=4, state_dim=2, control_dim=2, noise_cov=1.0, lower=-1.0, upper=1.0)
    with pytest.raises(ValueError, match=r"shape \(1,\) but the controller's control_dim is 2"):
        run_gym(Controller(two_inputs, lambda x, u, p: x + u, lambda x, u, t, p: jnp.sum(x**2)), env, 5, seed=0)
    with pytest.raises(ValueError, match="continuous Box"):
        run_gym(shared(), gymnasium.make("CartPole-v1"), 5, seed=0)
    # The observation [cos, sin, theta_dot] is not the state the model takes.
    with pytest.raises(ValueError, match=r"state_of\(env\) returned shape \(3,\)"):
        run_gym(shared(), env, 5, seed=0, state_of=lambda e: e.unwrapped._get_obs())
    # A narrower range than the env's is fine: the env never clips it.
    ep = run_gym(controller(lower=-1.0, upper=1.0), env, 3, seed=0)
    assert np.all(np.abs(ep.actions) <= 1.0)


def test_episodes_of_new_lengths_compile_nothing():
    # 100-, 101- and 102-step episodes (gymnasium's TimeLimit ends them) with one tiny controller: after the
    # first episode nothing is traced or compiled, neither the step nor the end-of-episode stacking.
    traces, compiles = [], []

    def counting_cost(x, u, t=None, params=None):
        traces.append(1)  # runs only while JAX traces the step
        return model.running_cost(x, u, t, params)

    def on_event(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(event)

    ctrl = dataclasses.replace(scen.make_controller("biased", 8, 10), running_cost=counting_cost)
    jax.monitoring.register_event_duration_secs_listener(on_event)
    try:
        lengths = []
        for k, steps in enumerate((100, 101, 102)):
            ep = run_gym(ctrl, pendulum.make_env(max_episode_steps=steps), 200, seed=k)
            lengths.append(ep.num_steps)
            if k == 0:
                traced, compiled = len(traces), len(compiles)
    finally:
        jax.monitoring.unregister_event_duration_listener(on_event)
    assert lengths == [100, 101, 102]
    assert traced > 0 and compiled > 0
    assert len(traces) == traced and len(compiles) == compiled


def test_a_custom_env_or_a_bad_seed_is_told_what_to_pass():
    class Custom(gymnasium.Env):
        action_space = gymnasium.spaces.Box(-2.0, 2.0, (1,), np.float32)
        observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (2,), np.float32)

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            return np.zeros(2, np.float32), {}

    with pytest.raises(ValueError, match=r"Custom has no env.unwrapped.state .*state_of="):
        run_gym(shared(), Custom(), 5, seed=0)
    with pytest.raises(ValueError, match="set_state="):
        run_gym(shared(), Custom(), 5, seed=0, state_of=lambda e: np.zeros(2), initial_state=scen.X0)
    for seed in (None, -1, 1.5, True):
        with pytest.raises(ValueError, match="run_gym: seed must be a non-negative integer"):
            run_gym(shared(), pendulum.make_env(), 5, seed=seed)
    with pytest.raises(ValueError, match="num_steps must be a non-negative integer"):
        run_gym(shared(), pendulum.make_env(), -5, seed=0)


def test_a_state_that_is_not_finite_sends_the_safe_action_and_the_episode_goes_on():
    # A sensor glitch: state_of reads NaN at step 3. The loop refuses the state (no step runs), sends the
    # safe action (zero), records no weights, and plans again on the next finite state.
    reads = []

    def glitchy(env):
        reads.append(None)
        x = np.asarray(env.unwrapped.state, np.float64)
        return np.full_like(x, np.nan) if len(reads) == 4 else x

    ep = run_gym(shared(), pendulum.make_env(), 8, seed=0, state_of=glitchy, initial_state=scen.X0)
    assert ep.num_steps == 8
    np.testing.assert_array_equal(ep.fallback, [False, False, False, True, False, False, False, False])
    np.testing.assert_array_equal(ep.actions[3], [0.0])
    assert ep.eta[3] == 0.0 and np.isnan(ep.best_cost[3]) and np.all(ep.shares[3] == 0.0)
    assert np.all(np.isfinite(ep.actions)) and np.all(np.isfinite(ep.temperature))
