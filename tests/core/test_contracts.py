"""Every implementation of the core's protocols keeps its contract, in both controllers where it plugs
into both (``Controller`` and ``TwoStageController`` share one step, ``core.stages``):

* weightings: the term treats samples independently, is charged on the sequences as applied, and the
  weights are those of S_k plus the term;
* temperature rules: conform, update traceably (jit == eager, dtype kept, clip range kept), and the
  next state carries ``update(lambda, eta)`` after a valid step;
* proposals: conform, and the sample at their index is their sequence as applied (open loop) or their
  closed loop on its own rollout (feedback), joint and per agent;
* plan filters: conform, and the new plan is the filtered weighted average, clipped again.

The samplers' contract: ``test_samplers.py``.
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.core import (AgentFeedbackPolicy, AgentOpenLoop, Controller, EtaBand, FeedbackPolicy,
                              FeedbackProposal, FixedTemperature, MPPIConfig, OpenLoop, OpenLoopProposal, PlanFilter,
                              SavitzkyGolay, TemperatureRule, TwoStageController, Weighting, agent_constant, coloured,
                              constant, for_each_agent)
from biased_mppi.core.proposals import is_open_loop
from biased_mppi.core.stepping import check_conforms
from test_extension_points import Halving, SquaredInputs  # a custom rule and weighting, from the protocols alone

DT = 0.1
T, K = 8, 16  # the joint problem: a double integrator, x = [position, velocity], u = [acceleration]
A, N_A, M_A, T2, K2 = 2, 2, 2, 6, 14  # the two-stage problem: two point masses in the plane, u_a = velocity
X0 = np.array([0.2, -0.1], np.float32)
XA0 = np.array([0.0, 0.0, 0.4, -0.2], np.float32)
GOALS = jnp.array([[0.8, 0.5], [-0.6, 0.3]])


def dynamics(x, u, params=None):
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, params=None):
    return (x[0] - 1.0) ** 2 + 0.1 * x[1] ** 2


def agent_dynamics(x, u, params):
    return x + DT * u


def agent_cost(x, u, t, agent, params):
    return jnp.sum((x - params["goals"][agent]) ** 2) + 0.01 * jnp.sum(u**2)


def joint(ancillary=(), **kw):
    kw = {"horizon": T, "num_samples": K, "state_dim": 2, "control_dim": 1, "noise_cov": 0.5, "lower": -1.0,
          "upper": 1.0, "record_samples": True, **kw}
    return Controller(MPPIConfig(**kw), dynamics, cost, ancillary=ancillary)


def two_stage(ancillary=(), **kw):
    kw = {"horizon": T2, "num_samples": K2, "state_dim": A * N_A, "control_dim": A * M_A, "noise_cov": 0.5,
          "lower": -1.0, "upper": 1.0, "record_samples": True, **kw}
    return TwoStageController(MPPIConfig(**kw), A, agent_dynamics, agent_cost, ancillary=ancillary)


BUILD = {"joint": (joint, X0, None), "two-stage": (two_stage, XA0, {"goals": GOALS})}


def second_step(controller, ancillary=(), **kw):
    """(controller, the plan the second step's samples are drawn around, its info): one step first, so
    that the plan is not the initial zeros."""
    build, x, params = BUILD[controller]
    ctrl = build(ancillary, **kw)
    _, state, _ = ctrl.step(ctrl.init(jax.random.key(3)), x, params)
    _, _, info = ctrl.step(state, x, params)
    return ctrl, jnp.asarray(state.plan), info


def applied(info):
    """V [T, m, K], the sequences as applied (from the recorded samples), float32."""
    return jnp.transpose(jnp.asarray(info.sampled_controls), (1, 2, 0))


# ---------------------------------------------------------------------------------------------- weightings
@dataclasses.dataclass(frozen=True)
class NoTerm:
    name = "no-term"

    def bind(self, config):
        return None


WEIGHTINGS = {
    "biased": ("biased", {}),
    "classic": ("classic", {}),
    "classic-natural-coloured": ("classic", {"natural_cov": 0.3, "sampler": coloured(1.0)}),
    "squared-inputs": (SquaredInputs(), {}),
    "no-term": (NoTerm(), {}),
}


@pytest.mark.parametrize("controller", list(BUILD))
@pytest.mark.parametrize("name", list(WEIGHTINGS))
def test_a_weighting_charges_its_term_on_the_applied_samples_in_both_controllers(controller, name):
    weighting, kw = WEIGHTINGS[name]
    ctrl, plan, info = second_step(controller, weighting=weighting, temperature=0.5, **kw)
    cfg = ctrl.config
    assert isinstance(cfg.weighting, Weighting)
    check_conforms(cfg.weighting, Weighting, "weighting")
    costs = np.asarray(info.costs, np.float64)
    assert np.isfinite(costs).all() and not info.fallback
    term = cfg.control_cost
    expected = np.zeros(costs.shape) if term is None else np.asarray(term(plan, applied(info), info.temperature))
    np.testing.assert_allclose(info.control_costs, expected, rtol=1e-5, atol=1e-5)
    if name in ("squared-inputs", "classic"):
        assert np.ptp(expected) > 0.1  # the term takes part in the weights
    total = costs + expected
    w = np.exp(-(total - total.min()) / float(info.temperature))
    np.testing.assert_allclose(info.weights, w / w.sum(), rtol=1e-3, atol=1e-6)
    assert int(info.best_index) == int(np.argmin(total))
    np.testing.assert_allclose(info.plan, np.einsum("k,ktm->tm", info.weights, info.sampled_controls), atol=1e-5)


@pytest.mark.parametrize("name", [n for n in WEIGHTINGS if n not in ("biased", "no-term")])
def test_a_weighting_term_treats_every_sample_on_its_own(name):
    weighting, kw = WEIGHTINGS[name]
    cfg = MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, noise_cov=0.5, weighting=weighting, **kw)
    rng = np.random.default_rng(0)
    plan = jnp.asarray(rng.normal(size=(T, 1)), jnp.float32)
    samples = jnp.asarray(rng.normal(size=(T, 1, 7)), jnp.float32)
    every = np.asarray(cfg.control_cost(plan, samples, jnp.float32(0.5)))
    some = np.asarray(cfg.control_cost(plan, samples[:, :, [5, 1]], jnp.float32(0.5)))
    np.testing.assert_allclose(some, every[[5, 1]], rtol=1e-5, atol=1e-6)
    jitted = jax.jit(cfg.control_cost)(plan, samples, jnp.float32(0.5))
    np.testing.assert_allclose(jitted, every, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------------------- temperature rules
RULES = {"fixed": FixedTemperature(), "eta-band": EtaBand(2.0, 5.0), "eta-band-auto": EtaBand(2.0, 5.0, initial="auto"),
         "eta-band-tight-clip": EtaBand(2.0, 3.0, min_temperature=0.05, max_temperature=0.6), "halving": Halving()}


@pytest.mark.parametrize("name", list(RULES))
def test_a_temperature_rule_updates_traceably_within_its_clip_range(name):
    rule = RULES[name]
    assert isinstance(rule, TemperatureRule)
    check_conforms(rule, TemperatureRule, "temperature_rule")
    rule.validate()
    lambdas = jnp.asarray([0.05, 0.1, 0.5, 0.6], jnp.float32)
    etas = jnp.asarray([1.0, 2.5, 4.0, 12.0], jnp.float32)
    eager = jnp.stack([rule.update(l, e) for l, e in zip(lambdas, etas)])
    traced = jax.jit(jax.vmap(rule.update))(lambdas, etas)
    np.testing.assert_allclose(traced, eager, rtol=1e-6)
    assert traced.dtype == jnp.float32 and np.all(np.asarray(traced) > 0)
    low, high = getattr(rule, "min_temperature", None), getattr(rule, "max_temperature", None)
    if low is not None:
        assert np.all(np.asarray(traced) >= np.float32(low)) and np.all(np.asarray(traced) <= np.float32(high))


@pytest.mark.parametrize("controller", list(BUILD))
@pytest.mark.parametrize("name", list(RULES))
def test_the_next_state_carries_the_rules_update_in_both_controllers(controller, name):
    rule = RULES[name]
    build, x, params = BUILD[controller]
    ctrl = build(temperature_rule=rule, temperature=0.5, record_samples=False)
    state = ctrl.init(jax.random.key(4))
    temperatures = []
    for i in range(3):
        _, nxt, info = ctrl.step(state, x, params)
        if i or getattr(rule, "initial", "given") != "auto":
            assert float(info.temperature) == float(state.temperature)  # the weights used the state's lambda
        assert not info.fallback and np.isfinite(info.temperature) and info.temperature > 0
        expected = rule.update(jnp.float32(info.temperature), jnp.float32(info.eta))
        assert float(nxt.temperature) == pytest.approx(float(expected), rel=1e-6)
        temperatures.append(float(info.temperature))
        state = nxt

    def scan(s):
        def body(s, _):
            _, s, info = ctrl.step(s, jnp.asarray(x), params)
            return s, info.temperature
        return jax.lax.scan(body, s, None, length=3)[1]

    np.testing.assert_allclose(jax.jit(scan)(ctrl.init(jax.random.key(4))), temperatures, rtol=1e-5)


@dataclasses.dataclass(frozen=True)
class Steering(Halving):
    steers_eta = True


@pytest.mark.parametrize("rule, warns", [(EtaBand(2, 5), True), (Steering(), True), (FixedTemperature(), False),
                                         (Halving(), False)])
def test_the_classic_weighting_warns_against_any_rule_that_steers_eta(rule, warns, recwarn):
    MPPIConfig(horizon=T, num_samples=K, state_dim=2, control_dim=1, weighting="classic", temperature_rule=rule)
    messages = [str(w.message) for w in recwarn if issubclass(w.category, UserWarning)]
    assert any("steers eta" in m and type(rule).__name__ in m for m in messages) == warns


# ---------------------------------------------------------------------------------------------- proposals
def pd(x, t, params):
    return jnp.array([2.0 * (1.0 - x[0]) - 1.5 * x[1]])


def pi(x, t, params, integral):
    err = 1.0 - x[0]
    integral = integral + DT * err
    return jnp.array([1.5 * err + 0.5 * integral]), integral


class Ramp:
    """An open-loop proposal written from the protocol alone (no core class): [T, m]."""

    name = "ramp"

    def sequence(self, x0, params):
        return jnp.linspace(-1.5, 1.5, T)[:, None] + 0.0 * x0[0]


class Damping:
    """A feedback proposal written from the protocol alone."""

    name = "damping"
    init = None

    def policy(self, x, t, params):
        return -3.0 * x[1:2]


JOINT_PROPOSALS = {
    "feedback": FeedbackPolicy(pd, "pd"),
    "feedback-stateful": FeedbackPolicy(pi, "pi", init=lambda x0, params: jnp.zeros(())),
    "open-loop": OpenLoop(lambda x0, params: jnp.linspace(-1.5, 1.5, T)[:, None], "line"),
    "constant": constant([0.3], "hold"),
    "custom-open-loop": Ramp(),
    "custom-feedback": Damping(),
}


def to_goal(x, t, agent, params):
    return 2.0 * (params["goals"][agent] - x)


def pi_to_goal(x, t, agent, params, integral):
    err = params["goals"][agent] - x
    integral = integral + DT * err
    return 1.5 * err + 0.5 * integral, integral


class AgentHold:
    """A per-agent open-loop proposal written from the protocol alone: agent a holds 0.4 (a + 1)."""

    name = "agent-hold"
    per_agent = True

    def sequence(self, x0, agent, params):
        return 0.4 * (agent + 1.0) * jnp.ones(M_A)


class Spring:
    """A joint feedback proposal for one point mass, written from the protocol alone: u = -2 x."""

    name = "spring"
    init = None

    def policy(self, x, t, params):
        return -2.0 * x


def goal_of(params, agent):
    """The params as a one-agent proposal sees them: its goal [2]."""
    return params["goals"][agent]


def pi_to(x, t, goal, integral):  # a joint PI controller for one point mass, towards ``goal``
    err = goal - x
    integral = integral + DT * err
    return 1.5 * err + 0.5 * integral, integral


AGENT_PROPOSALS = {
    "feedback": AgentFeedbackPolicy(to_goal, "to_goal"),
    "feedback-stateful": AgentFeedbackPolicy(pi_to_goal, "pi", init=lambda x0, agent, params: jnp.zeros(M_A)),
    "open-loop": AgentOpenLoop(lambda x0, agent, params: jnp.linspace(-1.5, 1.5, T2)[:, None] * jnp.ones(M_A), "line"),
    "constant": agent_constant([0.0, 0.5], "hold"),
    "custom-open-loop": AgentHold(),
    # derived from joint proposals built for one agent (for_each_agent)
    "derived-feedback": for_each_agent(FeedbackPolicy(lambda x, t, goal: 2.0 * (goal - x), "to_goal"), goal_of),
    "derived-feedback-stateful": for_each_agent(FeedbackPolicy(pi_to, "pi", init=lambda x0, goal: jnp.zeros(M_A)),
                                                goal_of),
    "derived-open-loop": for_each_agent(OpenLoop(lambda x0, goal: jnp.linspace(-1.5, 1.5, T2)[:, None] * goal, "line"),
                                        goal_of),
    "derived-constant": for_each_agent(constant([0.0, 0.5], "hold")),
    "derived-custom-feedback": for_each_agent(Spring()),  # a protocol-only joint proposal, params unchanged
}


def replay(proposal, x0, horizon, lo, hi, f, call_args):
    """(inputs [T, m], states [T + 1, n]) the proposal applies from x0: its sequence, or its policy closed
    loop on its own rollout; clipped to [lo, hi]. call_args: the arguments after x (or x0)."""
    xs, us = [jnp.asarray(x0)], []
    if is_open_loop(proposal):
        seq = jnp.asarray(proposal.sequence(jnp.asarray(x0), *call_args[1:]))
        seq = jnp.broadcast_to(seq.reshape(-1, lo.shape[0]), (horizon, lo.shape[0]))
    state = None if is_open_loop(proposal) or proposal.init is None else proposal.init(jnp.asarray(x0), *call_args[1:])
    for t in range(horizon):
        if is_open_loop(proposal):
            u = seq[t]
        elif state is None:
            u = proposal.policy(xs[-1], jnp.int32(t), *call_args[1:])
        else:
            u, state = proposal.policy(xs[-1], jnp.int32(t), *call_args[1:], state)
        us.append(jnp.clip(jnp.reshape(u, lo.shape), lo, hi))
        xs.append(f(xs[-1], us[-1]))
    return np.asarray(jnp.stack(us)), np.asarray(jnp.stack(xs))


@pytest.mark.parametrize("name", list(JOINT_PROPOSALS))
def test_a_joint_proposal_is_its_sample_as_applied(name):
    proposal = JOINT_PROPOSALS[name]
    assert isinstance(proposal, OpenLoopProposal if is_open_loop(proposal) else FeedbackProposal)
    ctrl = joint((proposal, constant([0.0], "brake")))
    assert ctrl.source_names[:2] == (proposal.name, "brake")
    _, _, info = ctrl.step(ctrl.init(jax.random.key(5)), X0)
    lo, hi = jnp.full(1, -1.0), jnp.full(1, 1.0)
    us, xs = replay(proposal, X0, T, lo, hi, dynamics, (None, None))
    np.testing.assert_allclose(info.sampled_controls[0], us, atol=1e-5)
    np.testing.assert_allclose(info.sampled_states[0], xs, atol=1e-5)
    assert info.sources[0] == 0 and np.isfinite(info.costs[0])
    assert np.abs(us).max() == 1.0 or name in ("constant", "custom-feedback")  # the bounds clip most of them
    np.testing.assert_allclose(info.shares[0], info.weights[0], rtol=1e-6)


@pytest.mark.parametrize("name", list(AGENT_PROPOSALS))
def test_a_per_agent_proposal_is_each_agents_pool_sample_as_applied(name):
    proposal = AGENT_PROPOSALS[name]
    assert isinstance(proposal, OpenLoopProposal if is_open_loop(proposal) else FeedbackProposal)
    ctrl = two_stage((proposal,))
    params = {"goals": GOALS}
    _, _, info = ctrl.step(ctrl.init(jax.random.key(6)), XA0, params)
    lo, hi = jnp.full(M_A, -1.0), jnp.full(M_A, 1.0)
    for a in range(A):
        x0 = XA0[a * N_A:(a + 1) * N_A]
        us, xs = replay(proposal, x0, T2, lo, hi, lambda x, u: agent_dynamics(x, u, params),
                        (None, jnp.int32(a), params))
        np.testing.assert_allclose(info.agent_controls[a, 0], us, atol=1e-5)
        np.testing.assert_allclose(info.agent_states[a, 0], xs, atol=1e-5)
        np.testing.assert_allclose(info.sampled_controls[0, :, a * M_A:(a + 1) * M_A], us, atol=1e-5)  # joint sample 0
    assert ctrl.source_names[0] == proposal.name and info.sources[0] == 0


class Nameless:
    policy = staticmethod(pd)
    init = None


@pytest.mark.parametrize("proposal, error, match", [
    (Nameless(), TypeError, r"ancillary controller .* lacks the FeedbackProposal attribute\(s\) \['name'\]"),
    (object(), TypeError, r"lacks the FeedbackProposal attribute\(s\) \['name', 'policy', 'init'\].*OpenLoopProposal"),
    (dataclasses.replace(FeedbackPolicy(pd, "pd"), init=3.0), TypeError,
     r"\['init'\]: it needs .*init: a callable or None"),
    (AgentHold(), TypeError, "per-agent AgentHold 'agent-hold': per-agent proposals serve a TwoStageController"),
])
def test_a_joint_controller_refuses_what_is_no_joint_proposal(proposal, error, match):
    with pytest.raises(error, match=match):
        joint((proposal,))


def test_a_two_stage_controller_refuses_joint_proposals():
    for proposal in (FeedbackPolicy(pd, "pd"), Ramp()):
        with pytest.raises(TypeError, match=f"got the joint {type(proposal).__name__} '{proposal.name}'"):
            two_stage((proposal,))


def test_a_derived_proposal_calls_the_joint_one_with_the_selected_params_and_refuses_a_per_agent_one():
    for name, reference in (("feedback", "to_goal"), ("feedback-stateful", "pi"), ("open-loop", "line")):
        derived = AGENT_PROPOSALS[f"derived-{name}"]
        assert derived.per_agent and derived.name == reference
        x0, agent, params = XA0[N_A:], jnp.int32(1), {"goals": GOALS}
        if is_open_loop(derived):
            np.testing.assert_array_equal(derived.sequence(x0, agent, params),
                                          jnp.linspace(-1.5, 1.5, T2)[:, None] * GOALS[1])
        elif derived.init is None:
            np.testing.assert_array_equal(derived.policy(x0, jnp.int32(0), agent, params), 2.0 * (GOALS[1] - x0))
        else:
            state = derived.init(x0, agent, params)
            np.testing.assert_array_equal(derived.policy(x0, jnp.int32(0), agent, params, state)[0],
                                          pi_to(x0, 0, GOALS[1], state)[0])
    with pytest.raises(TypeError, match="AgentHold 'agent-hold' already serves one agent"):
        for_each_agent(AgentHold())


# ---------------------------------------------------------------------------------------------- plan filters
@dataclasses.dataclass(frozen=True)
class Overshoot:
    """A filter written from the protocol alone: plan * 3 - 0.2 (leaves the bounds, so the clip shows)."""

    horizons: list = dataclasses.field(default_factory=list)

    def validate(self, horizon):
        self.horizons.append(horizon)

    def apply(self, plan):
        return 3.0 * plan - 0.2


FILTERS = {"savitzky-golay": lambda: SavitzkyGolay(5, 2), "overshoot": Overshoot}


@pytest.mark.parametrize("controller", list(BUILD))
@pytest.mark.parametrize("name", list(FILTERS))
def test_the_new_plan_is_the_filtered_average_clipped_again_in_both_controllers(controller, name):
    plan_filter = FILTERS[name]()
    assert isinstance(plan_filter, PlanFilter)
    check_conforms(plan_filter, PlanFilter, "plan_filter")
    ctrl, _, info = second_step(controller, plan_filter=plan_filter, lower=-0.5, upper=0.5, noise_cov=2.0)
    horizon = ctrl.config.horizon
    if isinstance(plan_filter, Overshoot):
        assert plan_filter.horizons == [horizon]  # validated once, against the config's horizon
    average = jnp.asarray(np.einsum("k,ktm->tm", info.weights, info.sampled_controls), jnp.float32)
    expected = np.clip(np.asarray(plan_filter.apply(average)), -0.5, 0.5)
    np.testing.assert_allclose(info.plan, expected, atol=1e-5)
    assert np.any(np.abs(expected) == 0.5)  # the clip after the filter matters here
    np.testing.assert_allclose(jax.jit(plan_filter.apply)(average), plan_filter.apply(average), rtol=1e-6, atol=1e-6)
