"""RobotLoop: the control cycle on a robot. It plans as the controller does, compiles before the first
cycle, and answers every cycle with a finite input inside the bounds: the safe action on a fallback,
a stale, missing or non-finite state, params that do not fit; the previous plan's next input on an
overrun (then the safe action); and delay compensation through the model."""

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from biased_mppi.core import Controller, EtaBand, FeedbackPolicy, MPPIConfig
from biased_mppi.robot import RobotLoop, SafeAction

DT = 0.1
X0 = np.array([0.0, 0.0], np.float32)


def dynamics(x, u, params=None):
    """Double integrator: x = [position, velocity], u = [acceleration]."""
    return jnp.stack([x[0] + DT * x[1], x[1] + DT * u[0]])


def cost(x, u, t, goal):
    return (x[0] - goal) ** 2 + 0.1 * x[1] ** 2


def pd(x, t, goal):
    return jnp.array([2.0 * (goal - x[0]) - 1.5 * x[1]])


def make(cost=cost, **overrides):
    cfg = MPPIConfig(**{**dict(horizon=12, num_samples=16, state_dim=2, control_dim=1, noise_cov=0.5, lower=-1.0,
                                upper=1.0, temperature_rule=EtaBand(2, 5)), **overrides})
    return Controller(cfg, dynamics, cost, ancillary=[FeedbackPolicy(pd, "pd")])


GOAL = np.float32(1.0)


class Slow:
    """A controller whose step takes ``delay`` seconds longer (an overrunning planner)."""

    def __init__(self, inner, delay):
        self.inner, self.delay = inner, delay

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def step(self, state, x, params=None):
        time.sleep(self.delay)
        return self.inner.step(state, x, params)


def test_it_plans_as_the_controller_does_and_holds_its_state():
    ctrl = make()
    loop = RobotLoop(ctrl, X0, GOAL, key=jax.random.key(3))
    state, x = ctrl.init(jax.random.key(3)), X0
    for _ in range(8):
        cmd = loop.command(x, GOAL)
        u, state, _ = ctrl.step(state, x, GOAL)
        assert cmd.source == "plan"
        np.testing.assert_allclose(cmd.control, u, rtol=1e-6)
        x = np.asarray(dynamics(x, u), np.float32)
    np.testing.assert_allclose(loop.state.plan, state.plan, rtol=1e-6)
    assert loop.stats.planned == loop.stats.cycles == 8 and len(loop.stats.compute_s) == 8


def test_it_compiles_on_construction_and_no_cycle_compiles_again():
    traces = []

    def counting(x, u, t, goal):
        traces.append(1)  # runs only while JAX traces the step
        return cost(x, u, t, goal)

    loop = RobotLoop(make(cost=counting), X0, GOAL)
    traced = len(traces)
    assert traced > 0 and loop.compile_s > 0
    for x, goal in ((X0, GOAL), (np.zeros(2), 2.0), (np.array([0.5, 0.1], np.float64), np.float64(0.3))):
        loop.command(x, goal)  # float64 states and params are cast to what was compiled
    assert len(traces) == traced


@pytest.mark.parametrize("x", [np.array([np.nan, 0.0]), np.array([0.0, np.inf]), np.zeros(3), "garbage"])
def test_a_non_finite_or_malformed_state_is_never_planned_on(x):
    safe = SafeAction("hold", lambda x, goal: np.array([0.25]))
    loop = RobotLoop(make(), X0, GOAL, safe_action=safe)
    plan = np.asarray(loop.state.plan)
    cmd = loop.command(x, GOAL)
    assert cmd.source == "invalid" and cmd.info is None
    np.testing.assert_allclose(cmd.control, [0.25])
    assert loop.stats.invalid == 1 and loop.stats.planned == 0 and loop.stats.safe_actions == 1
    np.testing.assert_allclose(loop.state.plan[:-1], plan[1:])  # time went on: the held plan shifted


def test_no_state_or_a_stale_one_gives_the_safe_action():
    loop = RobotLoop(make(), X0, GOAL, safe_action=SafeAction.zero("braking"), max_age=0.3)
    assert loop.command(None, GOAL).source == "stale"
    assert loop.command(X0, GOAL, age=0.31).source == "stale"
    assert loop.command(X0, GOAL, age=math.nan).source == "stale"
    fresh = loop.command(X0, GOAL, age=0.29)
    assert fresh.source == "plan" and loop.stats.stale == 3


def test_params_that_do_not_fit_the_compiled_step_are_not_planned_on():
    loop = RobotLoop(make(), X0, GOAL)
    assert loop.command(X0, (GOAL, GOAL)).source == "invalid"
    assert loop.command(X0, np.ones(3)).source == "invalid"
    assert loop.command(X0, GOAL).source == "plan"


def test_a_step_that_falls_back_gives_the_safe_action():
    def impossible(x, u, t, goal):
        return jnp.inf + 0.0 * x[0]  # a hard constraint that rules out every sample

    loop = RobotLoop(make(cost=impossible), X0, GOAL, safe_action=SafeAction("brake", lambda x, g: -x[1:2]))
    cmd = loop.command(np.array([0.0, 0.4]), GOAL)
    assert cmd.source == "fallback" and bool(cmd.info.fallback)
    np.testing.assert_allclose(cmd.control, [-0.4], rtol=1e-6)
    assert loop.stats.fallbacks == 1


def test_a_safe_action_that_fails_is_replaced_by_zero_and_clipped_into_the_bounds():
    for policy, expected in ((lambda x, g: 1 / 0, 0.0), (lambda x, g: np.array([np.nan]), 0.0),
                             (lambda x, g: np.array([5.0]), 1.0), (lambda x, g: np.ones(4), 0.0)):
        loop = RobotLoop(make(lower=-1.0, upper=1.0), X0, GOAL, safe_action=SafeAction("p", policy), warm_up=False)
        np.testing.assert_allclose(loop.command(None, GOAL).control, [expected])
    # The zero input, clipped into bounds that exclude zero.
    loop = RobotLoop(make(lower=0.2, upper=1.0), X0, GOAL, warm_up=False)
    np.testing.assert_allclose(loop.command(None, GOAL).control, [0.2])


def test_an_overrun_sends_the_previous_plans_next_input_then_the_safe_action():
    ctrl = make()
    slow = Slow(ctrl, delay=0.0)
    loop = RobotLoop(slow, X0, GOAL, safe_action=SafeAction("stop", lambda x, g: np.array([-0.5])), overrun_hold=2)
    for _ in range(3):
        assert loop.command(X0, GOAL, deadline=1.0).source == "plan"
    slow.delay = 0.3
    sources, controls, plans = [], [], []
    for _ in range(4):
        plans.append(np.asarray(loop.state.plan))
        cmd = loop.command(X0, GOAL, deadline=0.02)
        sources.append(cmd.source)
        controls.append(cmd.control)
    # The first overrun starts a step that goes on in the worker; the next cycles find it still busy.
    assert sources == ["overrun", "overrun", "overrun-safe", "overrun-safe"]
    np.testing.assert_allclose(controls[0], plans[0][0], rtol=1e-6)
    np.testing.assert_allclose(controls[1], plans[1][0], rtol=1e-6)
    np.testing.assert_allclose(plans[1][:-1], plans[0][1:], rtol=1e-6)  # each overrun shifted the held plan
    np.testing.assert_allclose(controls[2], [-0.5])
    assert loop.stats.missed_deadlines == 4
    slow.delay = 0.0
    assert loop.busy
    time.sleep(0.35)  # the abandoned step ends; its result is dropped
    assert loop.command(X0, GOAL, deadline=1.0).source == "plan"
    loop.close()


def test_a_step_within_its_deadline_is_the_same_as_without_one():
    a, b = RobotLoop(make(), X0, GOAL), RobotLoop(make(), X0, GOAL)
    for _ in range(4):
        ca, cb = a.command(X0, GOAL), b.command(X0, GOAL, deadline=5.0)
        assert cb.source == "plan"
        np.testing.assert_allclose(ca.control, cb.control, rtol=1e-6)
    b.close()


def test_delay_compensation_rolls_the_state_forward_through_the_inputs_sent():
    loop = RobotLoop(make(), X0, GOAL, period=DT, delay_compensation=True)
    sent = [loop.command(X0, GOAL).control for _ in range(3)]
    x = np.array([0.2, 0.1], np.float32)
    cmd = loop.command(x, GOAL, age=2 * DT + 0.01)  # two periods old: the last two inputs sent since
    expected = x
    for u in sent[-2:]:
        expected = np.asarray(dynamics(expected, np.asarray(u, np.float32)))
    np.testing.assert_allclose(cmd.x, expected, rtol=1e-6)
    assert loop.command(x, GOAL, age=0.02).x.tolist() == pytest.approx(x.tolist())  # under half a period: as is


def test_reset_starts_a_new_run():
    loop = RobotLoop(make(), X0, GOAL, key=jax.random.key(1))
    first = [loop.command(X0, GOAL).control for _ in range(3)]
    loop.reset(jax.random.key(1))
    assert loop.stats.cycles == 0 and int(loop.state.step) == 0
    again = [loop.command(X0, GOAL).control for _ in range(3)]
    np.testing.assert_allclose(first, again, rtol=1e-6)


def test_bad_settings_are_refused_at_construction():
    ctrl = make()
    with pytest.raises(ValueError, match="max_age must be positive"):
        RobotLoop(ctrl, X0, GOAL, max_age=0.0, warm_up=False)
    with pytest.raises(ValueError, match="delay_compensation needs the control period"):
        RobotLoop(ctrl, X0, GOAL, delay_compensation=True, warm_up=False)
    with pytest.raises(ValueError, match="example_state must be a finite state of shape"):
        RobotLoop(ctrl, np.zeros(3), GOAL, warm_up=False)
    with pytest.raises(ValueError, match="overrun_hold"):
        RobotLoop(ctrl, X0, GOAL, overrun_hold=-1, warm_up=False)
    with pytest.raises(TypeError, match="safe_action must be a SafeAction"):
        RobotLoop(ctrl, X0, GOAL, safe_action=lambda x, p: 0.0, warm_up=False)
    with pytest.raises(ValueError, match="non-empty name"):
        SafeAction("")


def test_a_two_stage_controller_runs_in_the_loop_too():
    from biased_mppi.core import TwoStageController

    cfg = MPPIConfig(horizon=8, num_samples=12, state_dim=4, control_dim=2, noise_cov=0.5, lower=-1.0, upper=1.0)
    ctrl = TwoStageController(cfg, 2, dynamics, lambda x, u, t, a, goal: (x[0] - goal) ** 2)
    loop = RobotLoop(ctrl, np.zeros(4), GOAL, safe_action=SafeAction.zero())
    cmd = loop.command(np.zeros(4), GOAL)
    assert cmd.source == "plan" and cmd.control.shape == (2,) and np.all(np.isfinite(cmd.control))
    assert dataclasses.is_dataclass(ctrl)
