"""The per-vessel ancillary controllers are the joint ones for one vessel (``core.proposals.for_each_agent``),
and they give exactly what the per-vessel controllers written by hand gave (reproduced here)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.ancillary import hinf, vessels
from biased_mppi.core import AgentFeedbackPolicy, AgentOpenLoop, agent_constant
from biased_mppi.paper.scenarios import ia_mppi

NUM, T = 3, 30


# ---------------------------------------------------------------------- the hand-written per-vessel versions
def written_velocity_tracking(reference, name, start):
    tracker = hinf.synthesize()

    def init(s0, agent, params):
        error = jnp.asarray(reference(s0, jnp.zeros((), jnp.int32), agent, params), s0.dtype) - s0[3:]
        return hinf.start_state(tracker, start, s0[3:], error)

    def policy(s, t, agent, params, xc):
        error = jnp.asarray(reference(s, t, agent, params), s.dtype) - s[3:]
        return hinf.tracker_update(tracker, xc, error)

    return AgentFeedbackPolicy(policy=policy, name=name, init=init)


def written(start):
    def braking(s, t, agent, params):
        return jnp.zeros((3,), s.dtype)

    def to_goal(s, t, agent, params):
        goal = jnp.asarray(params.goals, s.dtype)[agent]
        return vessels.goal_reference(s, goal[None])[0]

    def learned(s, t, agent, params):
        predicted = jnp.asarray(params.predicted, s.dtype)[agent]
        return vessels.prediction_reference(s, t, predicted[None])[0]

    surge = np.asarray([1.0, 1.0, 0.0, 0.0], np.float32)
    return (agent_constant(jnp.asarray(surge * vessels.GO_SLOW_THRUST), name="go_slow"),
            agent_constant(jnp.asarray(surge * vessels.GO_FAST_THRUST), name="go_fast"),
            written_velocity_tracking(braking, "braking", start),
            written_velocity_tracking(to_goal, "go_to_goal", start),
            written_velocity_tracking(learned, "learned", start))


def derived(start):
    return (vessels.agent_go_slow(), vessels.agent_go_fast(), vessels.agent_braking(start),
            vessels.agent_go_to_goal(start=start), vessels.agent_track_prediction(start=start))


def problem():
    """(joint state [A*6], the ego planner's params with predictions) of three vessels."""
    rng = np.random.default_rng(0)
    s = np.zeros((NUM, 6), np.float32)
    s[:, :2] = rng.uniform(-8, 8, (NUM, 2))
    s[:, 2] = rng.uniform(-3, 3, NUM)
    s[:, 3:] = rng.uniform(-0.5, 1.5, (NUM, 3))
    predicted = np.cumsum(rng.normal(0, 0.1, (NUM, T + 1, 2)), axis=1) + s[:, None, :2]
    x = jnp.asarray(s.reshape(-1))
    goals = np.array([[8.0, 2.0], [-4.0, 1.0], [3.0, -6.0]])
    return x, ia_mppi.planner_params(x, goals, 0, T, predicted=jnp.asarray(predicted, jnp.float32))


@pytest.mark.parametrize("start", hinf.STARTS)
def test_the_derived_per_vessel_controllers_give_the_written_ones_outputs_exactly(start):
    x, params = problem()
    for old, new in zip(written(start), derived(start)):
        assert (old.name, type(old), getattr(old, "init", None) is None) == (new.name, type(new),
                                                                             getattr(new, "init", None) is None)
        for agent in range(NUM):
            s0, a = x[6 * agent:6 * agent + 6], jnp.int32(agent)
            if isinstance(old, AgentOpenLoop):
                np.testing.assert_array_equal(old.sequence(s0, a, params), new.sequence(s0, a, params))
                continue
            xc_old, xc_new = old.init(s0, a, params), new.init(s0, a, params)
            assert xc_old.shape == (hinf.synthesize().order,) and xc_new.shape == (1, xc_old.shape[0])
            np.testing.assert_array_equal(xc_new[0], xc_old)
            s = s0
            for t in range(0, T, 3):
                u_old, xc_old = old.policy(s, jnp.int32(t), a, params, xc_old)
                u_new, xc_new = new.policy(s, jnp.int32(t), a, params, xc_new)
                np.testing.assert_array_equal(u_new, u_old)
                np.testing.assert_array_equal(xc_new[0], xc_old)
                s = s.at[:2].add(0.1 * s[3:5])


def test_the_derived_controllers_match_the_written_ones_jitted_and_vmapped_over_vessels():
    x, params = problem()
    states, agents = x.reshape(NUM, 6), jnp.arange(NUM, dtype=jnp.int32)
    t = jnp.int32(4)
    for old, new in zip(written("motion")[2:], derived("motion")[2:]):
        def step(p, states):
            xc = jax.vmap(p.init, in_axes=(0, 0, None))(states, agents, params)
            return jax.vmap(p.policy, in_axes=(0, None, 0, None, 0))(states, t, agents, params, xc)

        u_old, xc_old = jax.jit(lambda s, p=old: step(p, s))(states)
        u_new, xc_new = jax.jit(lambda s, p=new: step(p, s))(states)
        np.testing.assert_array_equal(u_new, u_old)
        np.testing.assert_array_equal(xc_new[:, 0], xc_old)


def test_any_reference_is_tracked_as_written():
    x, params = problem()

    def reference(s, t, agent, params):
        return jnp.stack([0.5 + 0.1 * agent, -0.05 * s[1], 0.02 * t])

    old = written_velocity_tracking(reference, "custom", "motion")
    new = vessels.agent_velocity_tracking(reference, "custom")
    assert new.name == "custom"
    for agent in range(NUM):
        s, a = x[6 * agent:6 * agent + 6], jnp.int32(agent)
        xc_old, xc_new = old.init(s, a, params), new.init(s, a, params)
        for t in range(5):
            u_old, xc_old = old.policy(s, jnp.int32(t), a, params, xc_old)
            u_new, xc_new = new.policy(s, jnp.int32(t), a, params, xc_new)
            np.testing.assert_array_equal(u_new, u_old)
