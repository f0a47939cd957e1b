"""Two-stage multi-agent sampling (core.multiagent): stage-2 samples are stacks of stage-1 rollouts,
discards, the no-survivor rule, ancillary joint samples and recombinations, the joint cost, the weighted
average, transformations, errors; and the vessel planner built on it (scenarios.ia_mppi)."""

import functools
import pathlib
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi import FeedbackPolicy, MPPIConfig, run_episode
from biased_mppi.core import AgentFeedbackPolicy, AgentOpenLoop, TwoStageController, agent_constant

DT = 0.1
A, N_A, M_A = 3, 2, 2  # three point masses in the plane: x_a = position, u_a = velocity
T = 12
WALL = 1.0  # x > WALL is a forbidden region (samples entering it are discarded)
RADIUS = 0.5  # agents closer than this collide
COLLISION = 5.0
GOALS = np.array([[0.8, 1.0], [-1.0, 0.5], [0.0, -1.0]], np.float32)
X0 = np.array([0.0, 0.0, 0.4, 0.0, -0.3, 0.3], np.float32)


def dynamics(x, u, params):
    return x + DT * u


def own_cost(x, u, t, agent, params):
    return jnp.sum((x - params["goals"][agent]) ** 2) + 0.01 * jnp.sum(u**2)


def own_cost_np(xs, us, goal):
    """xs [T + 1, 2] (x_0 first), us [T, 2]."""
    return float(np.sum((xs[1:] - goal) ** 2) + 0.01 * np.sum(us**2))


def interaction(x, t, params):
    q = x.reshape(A, N_A)
    total = 0.0
    for i in range(A):
        for j in range(i + 1, A):
            total = total + COLLISION * (jnp.sum((q[i] - q[j]) ** 2) < RADIUS**2)
    return total


def interaction_np(x):
    q = np.asarray(x, np.float64).reshape(A, N_A)
    return sum(COLLISION * float(np.sum((q[i] - q[j]) ** 2) < RADIUS**2) for i in range(A) for j in range(i + 1, A))


def wall(x, u, t, agent, params):
    return x[0] > WALL


def to_goal(x, t, agent, params):
    return jnp.clip(2.0 * (params["goals"][agent] - x), -1.0, 1.0)


def pi_to_goal(x, t, agent, params, integral):
    err = params["goals"][agent] - x
    integral = integral + DT * err
    return 1.5 * err + 0.5 * integral, integral


ANCILLARY = (
    AgentFeedbackPolicy(to_goal, "to_goal"),
    agent_constant([0.0, 0.0], "stop"),
    AgentFeedbackPolicy(pi_to_goal, "pi", init=lambda x0, agent, params: jnp.zeros(2)),
    AgentOpenLoop(lambda x0, agent, params: jnp.linspace(-1.0, 1.0, T)[:, None] * jnp.ones(2), "ramp"),
)
J = len(ANCILLARY)


def make(K=48, ancillary=ANCILLARY, inter=interaction, discard=wall, discard_threshold=np.inf, **kw):
    kw.setdefault("lower", -1.0)
    kw.setdefault("upper", 1.0)
    kw.setdefault("noise_cov", 0.5)
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=A * N_A, control_dim=A * M_A, **kw)
    return TwoStageController(cfg, A, dynamics, own_cost, inter, discard=discard, discard_threshold=discard_threshold,
                              ancillary=ancillary)


@functools.cache
def default():
    """One default planner shared by the tests that only call it (its eager step compiles once)."""
    return make()


def params(goals=GOALS):
    return {"goals": jnp.asarray(goals)}


def rollout_np(x0, us):
    xs = [np.asarray(x0, np.float64)]
    for u in us:
        xs.append(xs[-1] + DT * np.asarray(u, np.float64))
    return np.array(xs)


@pytest.fixture(scope="module")
def recorded():
    ctrl = make(record_samples=True)
    u, state, info = ctrl.step(ctrl.init(jax.random.key(0)), X0, params())
    return ctrl, u, state, info


def test_stage2_samples_are_exact_stacks_of_stage1_rollouts(recorded):
    ctrl, _, _, info = recorded
    K = ctrl.config.num_samples
    assert info.choices.shape == (K, A)
    for k in range(K):
        for a in range(A):
            c = info.choices[k, a]
            np.testing.assert_array_equal(info.sampled_states[k, :, a * N_A:(a + 1) * N_A], info.agent_states[a, c])
            np.testing.assert_array_equal(info.sampled_controls[k, :, a * M_A:(a + 1) * M_A], info.agent_controls[a, c])
    # The stored stage-1 rollouts are each agent alone under its own inputs, charged its own cost.
    for a in range(A):
        for k in (0, 2, J, J + 1, K - 1):
            xs = rollout_np(X0[a * N_A:(a + 1) * N_A], info.agent_controls[a, k])
            np.testing.assert_allclose(info.agent_states[a, k], xs, atol=1e-5)
            if info.agent_valid[a, k]:
                np.testing.assert_allclose(info.agent_costs[a, k], own_cost_np(xs, info.agent_controls[a, k], GOALS[a]),
                                           rtol=1e-5)


def test_joint_cost_is_the_chosen_own_costs_plus_the_interaction(recorded):
    info = recorded[3]
    finite = np.flatnonzero(np.isfinite(info.costs))
    assert finite.size > 10
    for k in finite[:: max(1, finite.size // 8)]:
        own = sum(info.agent_costs[a, info.choices[k, a]] for a in range(A))
        inter = sum(interaction_np(info.sampled_states[k, t + 1]) for t in range(T))
        np.testing.assert_allclose(info.interaction_costs[k], inter, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(info.costs[k], own + inter, rtol=1e-5)
    assert np.any(info.interaction_costs > 0)  # the start is crowded: the collision term does fire


def test_discarded_samples_never_enter_stage_2():
    ctrl = make(K=64, noise_cov=4.0, record_samples=True)
    x0 = np.array([0.7, 0.0, 0.5, 0.8, -0.3, 0.3], np.float32)  # agents 0 and 1 close to the wall
    info = ctrl.step(ctrl.init(jax.random.key(1)), x0, params())[2]
    # Discarded: exactly the pool samples whose own rollout enters the wall.
    entered = np.any(info.agent_states[:, :, 1:, 0] > WALL, axis=2)
    np.testing.assert_array_equal(info.agent_valid, ~entered)
    assert entered[0].sum() > 5 and entered[1].sum() > 5 and info.survivors.min() > 0
    np.testing.assert_array_equal(info.survivors, (~entered).sum(axis=1))
    recombined = info.choices[J + 1:]
    assert np.all(info.agent_valid[np.arange(A)[None, :], recombined])
    # A fixed joint sample (ancillary j or the plan for every agent) with a discarded part is invalid.
    for j in range(J + 1):
        broken = not info.agent_valid[:, j].all()
        assert np.isinf(info.costs[j]) == broken
        if broken:
            assert info.weights[j] == 0.0
    assert np.all(np.isfinite(info.plan)) and not info.fallback


def test_discard_threshold_on_the_own_cost():
    ctrl = make(K=64, discard=None, discard_threshold=22.0, record_samples=True)
    info = ctrl.step(ctrl.init(jax.random.key(2)), X0, params())[2]
    np.testing.assert_array_equal(info.agent_valid, info.agent_costs < 22.0)
    assert info.agent_valid.sum(axis=1).min() > 5 and (~info.agent_valid).sum(axis=1).min() > 5
    assert np.all(info.agent_costs[np.arange(A)[None, :], info.choices[J + 1:]] < 22.0)


def test_an_agent_without_survivors_is_pinned_to_its_plan():
    ctrl = make(K=64, record_samples=True)
    x0 = np.array([1.5, 0.0, 0.4, 0.0, -0.3, 0.3], np.float32)  # agent 0 starts inside the wall
    state = ctrl.init(jax.random.key(3), plan=np.full((T, A * M_A), 0.3, np.float32))
    u, _, info = ctrl.step(state, x0, params())
    assert info.survivors[0] == 0 and info.survivors[1:].min() > 0
    np.testing.assert_array_equal(info.agent_fallback, [True, False, False])
    assert not info.fallback
    # Agent 0 plays its shifted plan (pool index J) in the plan sample and every recombination ...
    np.testing.assert_array_equal(info.choices[J:, 0], J)
    np.testing.assert_allclose(info.agent_controls[0, J], 0.3, atol=1e-7)
    # ... its ancillary joint samples are out, and its own cost is one constant in all the others.
    assert np.all(np.isinf(info.costs[:J])) and np.all(info.weights[:J] == 0.0)
    valid = np.isfinite(info.costs)
    own0 = info.agent_costs[0, J]
    for k in np.flatnonzero(valid)[:5]:
        rest = sum(info.agent_costs[a, info.choices[k, a]] for a in (1, 2)) + info.interaction_costs[k]
        np.testing.assert_allclose(info.costs[k], rest + own0, rtol=1e-5)
    np.testing.assert_allclose(info.plan[:, :M_A], 0.3, atol=1e-6)  # agent 0 keeps its plan
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(info.costs[valid]))


def test_every_agent_without_survivors_keeps_the_plan():
    ctrl = make(K=32)
    x0 = np.array([1.5, 0.0, 1.6, 0.5, 2.0, 0.3], np.float32)
    plan = np.tile(np.linspace(-0.5, 0.5, T)[:, None], (1, A * M_A)).astype(np.float32)
    u, _, info = ctrl.step(ctrl.init(jax.random.key(4), plan=plan), x0, params())
    assert info.agent_fallback.all() and not info.fallback
    np.testing.assert_allclose(info.plan, plan, atol=1e-6)
    np.testing.assert_allclose(u, plan[0], atol=1e-6)


def test_no_finite_joint_sample_falls_back_to_the_plan():
    ctrl = make(K=16, ancillary=(), inter=lambda x, t, p: jnp.where(t == 3, jnp.nan, jnp.inf))
    plan = np.full((T, A * M_A), 0.2, np.float32)
    u, state, info = ctrl.step(ctrl.init(jax.random.key(13), plan=plan), X0, params())
    assert info.fallback and not info.agent_fallback.any()
    assert np.all(np.isinf(info.costs)) and np.all(info.weights == 0.0) and info.eta == 0.0
    np.testing.assert_allclose(info.plan, plan)
    np.testing.assert_allclose(u, plan[0])
    np.testing.assert_allclose(state.temperature, ctrl.config.temperature)


def test_nan_from_an_ancillary_excludes_only_that_agents_part():
    def nan_for_agent_1(x, t, agent, params):
        return jnp.where(agent == 1, jnp.nan, 0.5) * jnp.ones(2)

    def state_nan_for_agent_2(x, t, agent, params, s):  # finite inputs, a state that goes NaN
        return jnp.zeros(2), jnp.where((agent == 2) & (t > 3), jnp.nan, s + 1.0)

    anc = (AgentFeedbackPolicy(nan_for_agent_1, "flaky"), agent_constant([jnp.inf, 0.0], "bad"),
           AgentFeedbackPolicy(state_nan_for_agent_2, "unstable", init=lambda x0, agent, params: jnp.zeros(3)))
    ctrl = make(K=32, ancillary=anc, record_samples=True)
    u, _, info = ctrl.step(ctrl.init(jax.random.key(5)), X0, params())
    np.testing.assert_array_equal(info.agent_valid[:, 0], [True, False, True])
    np.testing.assert_array_equal(info.agent_valid[:, 1], [False, False, False])
    np.testing.assert_array_equal(info.agent_valid[:, 2], [True, True, False])
    assert np.all(np.isinf(info.costs[:3]))
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(info.plan)) and np.all(np.isfinite(info.agent_controls))
    assert not info.fallback


def test_ancillary_joint_samples_appear_whole(recorded):
    ctrl, _, _, info = recorded
    np.testing.assert_array_equal(info.choices[: J + 1], np.repeat(np.arange(J + 1)[:, None], A, axis=1))
    np.testing.assert_array_equal(info.sources[: J + 1], np.arange(J + 1))
    assert ctrl.source_names == ("to_goal", "stop", "pi", "ramp", "plan", "recombined")
    # Sample 0: every agent on the goal-seeking feedback policy, closed loop on its own rollout.
    for a in range(A):
        x, us = X0[a * N_A:(a + 1) * N_A].astype(np.float64), []
        for t in range(T):
            u = np.clip(2.0 * (GOALS[a] - x), -1.0, 1.0)
            us.append(u)
            x = x + DT * u
        np.testing.assert_allclose(info.sampled_controls[0, :, a * M_A:(a + 1) * M_A], np.array(us), atol=1e-5)
    np.testing.assert_allclose(info.sampled_controls[1], 0.0)  # "stop" for everyone
    np.testing.assert_allclose(info.sampled_controls[3, :, 0], np.linspace(-1.0, 1.0, T), atol=1e-6)
    np.testing.assert_allclose(info.sampled_controls[J], 0.0)  # the (zero) initial plan


def test_recombinations_pair_different_agents_ancillary_parts():
    ctrl = make(K=10)  # pools of 10 per agent: an ancillary part is drawn with probability ~ 4/10
    keys = jax.random.split(jax.random.key(6), 20)
    step = jax.jit(jax.vmap(lambda k: ctrl.step(ctrl.init(k), X0, params())[2].choices))
    choices = np.asarray(step(keys))[:, J + 1:]  # [keys, recombined, A]
    a0, a1 = choices[..., 0], choices[..., 1]
    mixed = (a0 < J) & (a1 < J) & (a0 != a1)
    assert mixed.sum() > 3


def test_recombination_draws_are_uniform_over_survivors():
    ctrl = make(K=40, noise_cov=4.0, inter=None)
    x0 = np.array([0.7, 0.0, 0.5, 0.8, -0.3, 0.3], np.float32)
    keys = jax.random.split(jax.random.key(7), 60)

    def one(k):
        info = ctrl.step(ctrl.init(k), x0, params())[2]
        return info.choices, info.agent_valid

    choices, valid = (np.asarray(v) for v in jax.jit(jax.vmap(one))(keys))
    for a in range(A):
        hits = np.zeros(40)
        expected = np.zeros(40)
        for s in range(len(keys)):
            np.add.at(hits, choices[s, J + 1:, a], 1.0)
            expected += valid[s, a] * (40 - J - 1) / valid[s, a].sum()
        assert np.all(hits[expected == 0] == 0)
        chi2 = np.sum((hits - expected)[expected > 0] ** 2 / expected[expected > 0])
        assert chi2 < 3 * (expected > 0).sum()  # mean ~ number of cells for uniform draws


def test_without_interaction_or_discards_the_plan_is_a_weighted_average():
    ctrl = make(K=64, inter=None, discard=None, record_samples=True)
    x0 = np.array([0.2, -0.1, 0.4, 0.3, -0.3, 0.3], np.float32)
    u, state, info = ctrl.step(ctrl.init(jax.random.key(8)), x0, params())
    assert info.agent_valid.all() and not info.fallback
    assert np.all(info.weights >= 0) and np.isclose(info.weights.sum(), 1.0, atol=1e-6)
    np.testing.assert_allclose(info.plan, np.einsum("k,ktm->tm", info.weights, info.sampled_controls), atol=1e-5)
    assert np.all(info.plan >= -1.0) and np.all(info.plan <= 1.0)
    np.testing.assert_allclose(u, info.plan[0])
    np.testing.assert_allclose(info.shares.sum(), 1.0, atol=1e-6)
    np.testing.assert_allclose(info.agent_shares.sum(axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(state.plan[:-1], info.plan[1:])
    # Each agent's shares: the weight of the joint samples by the source of that agent's part.
    source = np.where(info.choices < J + 1, info.choices, J + 1)  # [K, A]
    for a in range(A):
        np.testing.assert_allclose(info.agent_shares[a], np.bincount(source[:, a], info.weights, J + 2), atol=1e-6)


def test_jit_equals_eager_and_same_key_same_result():
    ctrl = default()
    state = ctrl.init(jax.random.key(9))
    u_e, s_e, i_e = ctrl.step(state, X0, params())
    u_j, s_j, i_j = jax.jit(ctrl.step)(state, jnp.asarray(X0), params())
    np.testing.assert_allclose(u_j, u_e, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(i_j.choices), i_e.choices)
    np.testing.assert_allclose(np.asarray(i_j.costs), i_e.costs, rtol=1e-5)
    np.testing.assert_allclose(s_j.plan, s_e.plan, rtol=1e-5, atol=1e-6)
    assert isinstance(i_e.costs, np.ndarray) and i_e.agent_valid.dtype == bool
    u_again, _, i_again = ctrl.step(ctrl.init(jax.random.key(9)), X0, params())
    np.testing.assert_array_equal(u_again, u_e)
    np.testing.assert_array_equal(i_again.choices, i_e.choices)
    _, _, i_other = ctrl.step(ctrl.init(jax.random.key(10)), X0, params())
    assert not np.array_equal(i_other.choices, i_e.choices)


def test_vmap_equals_a_loop():
    ctrl = default()
    keys = jax.random.split(jax.random.key(11), 3)
    states = jax.vmap(ctrl.init)(keys)
    xs = jnp.asarray(X0) + jnp.array([0.0, 0.1, -0.2])[:, None]
    goals = jnp.asarray(GOALS)[None] * jnp.array([1.0, 0.5, -1.0])[:, None, None]
    # Keys only, then keys, states and params (as plan_all batches the egos' planners).
    u_k, _, i_k = jax.jit(jax.vmap(lambda s: ctrl.step(s, jnp.asarray(X0), params())))(states)
    u_v, s_v, i_v = jax.jit(jax.vmap(lambda s, x, g: ctrl.step(s, x, params(g))))(states, xs, goals)
    for i in range(3):
        u, _, info = ctrl.step(ctrl.init(keys[i]), X0, params())
        np.testing.assert_allclose(u_k[i], u, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(i_k.choices[i]), info.choices)
        u, s, info = ctrl.step(ctrl.init(keys[i]), np.asarray(xs[i]), params(goals[i]))
        np.testing.assert_allclose(u_v[i], u, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(np.asarray(i_v.choices[i]), info.choices)
        np.testing.assert_allclose(i_v.weights[i], info.weights, rtol=1e-4, atol=1e-7)
        np.testing.assert_allclose(i_v.interaction_costs[i], info.interaction_costs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(s_v.plan[i], s.plan, rtol=1e-5, atol=1e-6)


def test_no_recompilation_on_later_calls():
    traces = []

    def counting_cost(x, u, t, agent, p):
        traces.append(1)  # runs only while JAX traces the step
        return own_cost(x, u, t, agent, p)

    cfg = make().config
    ctrl = TwoStageController(cfg, A, dynamics, counting_cost, interaction, discard=wall, ancillary=ANCILLARY)
    _, state, _ = ctrl.step(ctrl.init(jax.random.key(0)), X0, params())
    traced = len(traces)
    assert traced > 0
    for x, g in ((X0 + 0.1, GOALS * 0.5), (jnp.asarray(X0), GOALS + 1.0), (X0.astype(np.float64), GOALS)):
        _, state, _ = ctrl.step(state, x, params(g))
    assert len(traces) == traced


def test_closed_loop_episode_reaches_the_goals():
    ctrl = make(K=64, temperature=0.05)
    episode = jax.jit(lambda s: run_episode(ctrl, s, X0, 60, params()))(ctrl.init(jax.random.key(12)))
    final = np.asarray(episode.states[-1]).reshape(A, N_A)
    assert np.all(np.isfinite(np.asarray(episode.states)))
    assert not np.asarray(episode.fallback).any()
    np.testing.assert_array_less(np.linalg.norm(final - GOALS, axis=1), 0.2)
    assert np.all(np.asarray(episode.states)[:, 0::2] <= WALL + 1e-6)  # nobody crossed the wall


def test_errors():
    cfg = make().config
    with pytest.raises(ValueError, match="J \\+ 1"):
        make(K=J)
    with pytest.raises(ValueError, match="divide evenly"):
        TwoStageController(MPPIConfig(horizon=T, num_samples=16, state_dim=7, control_dim=6), A, dynamics, own_cost)
    with pytest.raises(ValueError, match="divide evenly"):
        TwoStageController(MPPIConfig(horizon=T, num_samples=16, state_dim=6, control_dim=4), A, dynamics, own_cost)
    with pytest.raises(ValueError, match="include_plan"):
        make(include_plan=False)
    cov = np.eye(A * M_A) * 0.5
    cov[0, 2] = cov[2, 0] = 0.1
    with pytest.raises(ValueError, match="block-diagonal"):
        make(noise_cov=cov)
    with pytest.raises(TypeError, match="AgentFeedbackPolicy"):
        make(ancillary=(FeedbackPolicy(lambda x, t, p: x, "joint"),))
    with pytest.raises(ValueError, match="unique"):
        make(ancillary=(agent_constant([0.0, 0.0], "plan"),))
    with pytest.raises(ValueError, match="discard_threshold"):
        make(discard_threshold=float("nan"))
    with pytest.raises(ValueError, match="num_agents"):
        TwoStageController(cfg, 0, dynamics, own_cost)
    bad = TwoStageController(cfg, A, lambda x, u, p: jnp.concatenate([x, x]), own_cost)
    with pytest.raises(ValueError, match="agent_dynamics"):
        bad.step(bad.init(jax.random.key(0)), X0, params())
    ctrl = default()
    with pytest.raises(ValueError, match="shape"):
        ctrl.step(ctrl.init(jax.random.key(0)), X0[:4], params())
    with pytest.raises(ValueError, match="NaN"):
        ctrl.step(ctrl.init(jax.random.key(0)), np.full(6, np.nan, np.float32), params())


# ---------------------------------------------------------------------------------------------- vessels
def test_vessel_cost_split_equals_the_joint_cost():
    from biased_mppi.paper.scenarios import ia_mppi

    num = 3
    rng = np.random.default_rng(0)
    x0 = rng.normal(0.0, 3.0, num * 6).astype(np.float32)
    priority = np.zeros((num, num), np.float32)
    priority[0, 1] = 1.0
    p = ia_mppi.planner_params(jnp.asarray(x0), rng.normal(0, 5, (num, 2)), 0, 100, priority=priority)

    def land(q):
        return (q[0] > 2.0).astype(q.dtype)

    joint = ia_mppi.running_cost(num, obstacle=land)
    own, inter = ia_mppi.vessel_cost(obstacle=land), ia_mppi.interaction_cost(num)
    xs = jnp.asarray(rng.normal(0.0, 2.0, (64, num * 6)), jnp.float32)
    a = jax.vmap(lambda x: joint(x, None, 0, p))(xs)
    b = jax.vmap(lambda x: inter(x, 0, p) + sum(own(x[6 * i:6 * i + 6], None, 0, i, p) for i in range(num)))(xs)
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-3)
    assert set(ia_mppi.VESSEL_TERMS) | set(ia_mppi.INTERACTION_TERMS) == set(ia_mppi.TERMS)


def test_per_vessel_ancillaries_match_the_joint_ones():
    from biased_mppi.ancillary import vessels
    from biased_mppi.paper.scenarios import ia_mppi

    num = 2
    x = jnp.asarray([0.0, 0.0, 0.3, 1.0, 0.1, 0.05, 5.0, -3.0, 2.0, 0.5, 0.0, -0.1], jnp.float32)
    p = ia_mppi.planner_params(x, np.array([[8.0, 2.0], [-4.0, 1.0]]), 0, 100)
    t = jnp.int32(3)
    for joint, per in zip(vessels.vessel_ancillaries(num), vessels.agent_ancillaries()):
        assert joint.name == per.name
        if isinstance(per, AgentOpenLoop):
            seq = np.concatenate([np.broadcast_to(per.sequence(x[6 * a:6 * a + 6], a, p), (4,)) for a in range(num)])
            np.testing.assert_allclose(seq, np.broadcast_to(joint.sequence(x, p), (4 * num,)))
            continue
        u_joint, _ = joint.policy(x, t, p, joint.init(x, p))
        for a in range(num):
            s = x[6 * a:6 * a + 6]
            u, _ = per.policy(s, t, jnp.int32(a), p, per.init(s, a, p))
            np.testing.assert_allclose(u, u_joint[4 * a:4 * a + 4], rtol=1e-5, atol=1e-5)


def test_vessel_two_stage_planner_closed_loop_step():
    from biased_mppi.ancillary import vessels
    from biased_mppi.models import roboat
    from biased_mppi.paper.scenarios import ia_mppi

    num = 2

    def land(q):  # land beyond y = 5.05
        return (q[1] > 5.05).astype(q.dtype)

    ctrl = ia_mppi.make_controller(num, 64, vessels.agent_ancillaries(), horizon=30, obstacle=land,
                                   sampling="two-stage")
    assert isinstance(ctrl, TwoStageController) and ctrl.config.horizon == 30
    x = np.zeros((num, 6), np.float32)
    x[0, :2], x[1, :2], x[1, 2] = (-5.0, 5.0), (0.0, -5.0), np.pi / 2
    x[:, 3] = 1.0
    x = jnp.asarray(x.reshape(-1))
    goals = jnp.asarray([[5.0, 5.0], [0.0, 5.0]])
    cstates = jax.vmap(lambda a: ctrl.init(jax.random.fold_in(jax.random.key(0), a)))(jnp.arange(num))
    u, cstates, infos, _ = jax.jit(lambda cs: ia_mppi.plan_all(ctrl, cs, x, goals))(cstates)
    assert u.shape == (num * roboat.INPUT_DIM,) and np.all(np.isfinite(np.asarray(u)))
    assert not np.asarray(infos.fallback).any()
    assert np.all(np.isfinite(np.asarray(infos.planned_states)))
    # Vessel 0 sails along y = 5, 5 cm from land: some of its samples are discarded; vessel 1 (in open
    # water for the horizon) loses none.
    survivors = np.asarray(infos.survivors)  # [ego, vessel]
    assert survivors[:, 0].max() < 64 and survivors.min() > 0
    np.testing.assert_array_equal(survivors[:, 1], 64)
    with pytest.raises(ValueError, match="batch_size"):
        ia_mppi.plan_all(ctrl, cstates, x, goals, batch_size=0)
    with pytest.raises(TypeError, match="agent_ancillaries"):
        ia_mppi.make_controller(num, 64, vessels.vessel_ancillaries(num), horizon=20, sampling="two-stage")
    with pytest.raises(ValueError, match="sampling"):
        ia_mppi.make_controller(num, 64, horizon=20, sampling="staged")


def test_the_planners_one_after_the_other_or_traced_one_by_one_plan_what_the_vmapped_ones_plan():
    # plan_all's three forms, on a two-stage planner with land samples discarded and a stateful (tracker)
    # proposal, so that every planner's policy states go through each form; up to float rounding
    from biased_mppi.ancillary import vessels
    from biased_mppi.paper.scenarios import ia_mppi

    num = 2
    ctrl = ia_mppi.make_controller(num, 32, (vessels.agent_go_to_goal(),), horizon=20,
                                   obstacle=lambda q: (q[1] > 5.05).astype(q.dtype), sampling="two-stage")
    x = np.zeros((num, 6), np.float32)
    x[0, :2], x[1, :2], x[1, 2] = (-5.0, 5.0), (0.0, -5.0), np.pi / 2
    x[:, 3] = 1.0
    x = jnp.asarray(x.reshape(-1))
    goals = jnp.asarray([[5.0, 5.0], [0.0, 5.0]])

    def fresh():
        return jax.vmap(lambda a: ctrl.init(jax.random.fold_in(jax.random.key(0), a)))(jnp.arange(num))

    u, cstates, infos, _ = jax.jit(lambda cs: ia_mppi.plan_all(ctrl, cs, x, goals))(fresh())
    assert np.asarray(infos.survivors)[:, 0].max() < 32  # vessel 0 by the land: some samples discarded
    for form in ({"batch_size": 1}, {"unroll": True}):
        u_b, cs_b, infos_b, _ = jax.jit(lambda cs, form=form: ia_mppi.plan_all(ctrl, cs, x, goals, **form))(fresh())
        np.testing.assert_allclose(np.asarray(u_b), np.asarray(u), rtol=1e-4, atol=1e-4)
        np.testing.assert_array_equal(np.asarray(infos_b.survivors), np.asarray(infos.survivors))
        assert jax.tree.structure(cs_b) == jax.tree.structure(cstates)
        np.testing.assert_allclose(np.asarray(cs_b.plan), np.asarray(cstates.plan), rtol=1e-4, atol=1e-4)


def test_float64_matches_float32():
    code = textwrap.dedent(
        """
        import sys
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        sys.path.insert(0, TESTS_DIR)
        from test_multiagent import X0, make, params
        out = {}
        for dtype in ("float32", "float64"):
            ctrl = make(K=16, dtype=dtype)
            u, state, info = ctrl.step(ctrl.init(jax.random.key(0)), X0, params())
            assert u.dtype == state.plan.dtype == info.costs.dtype == np.dtype(dtype)
            out[dtype] = info
        np.testing.assert_array_equal(out["float32"].choices, out["float64"].choices)
        finite = np.isfinite(out["float32"].costs)
        np.testing.assert_allclose(out["float32"].costs[finite], out["float64"].costs[finite], rtol=1e-4)
        print("ok")
        """
    ).replace("TESTS_DIR", repr(str(pathlib.Path(__file__).parent)))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().endswith("ok")
