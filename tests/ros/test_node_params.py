"""A ControllerNode in this process (its own context and domain): a parameter that passes the checks but
does not compile (an open-loop proposal of a fixed length meets a new horizon) leaves the previous
controller in control and the parameter restored; one that compiles takes over at the next cycle."""

import threading
import time

import jax.numpy as jnp
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from biased_mppi.core import Controller, MPPIConfig, OpenLoop
from biased_mppi.ros import adapters
from biased_mppi.ros.launch import random_domain_id
from biased_mppi.ros.node import ControllerNode, ControllerSpec

T = 12


def make_spec():
    cfg = MPPIConfig(horizon=T, num_samples=16, state_dim=2, control_dim=1, noise_cov=0.5, lower=-1.0, upper=1.0)
    ramp = OpenLoop(lambda x, p: jnp.linspace(0.0, 1.0, T)[:, None], "ramp")  # a [T, 1] sequence: T is fixed
    ctrl = Controller(cfg, lambda x, u, p: jnp.stack([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]]),
                      lambda x, u, t, p: x[0] ** 2, ancillary=[ramp])
    return ControllerSpec(controller=ctrl, state=adapters.array(2), command=adapters.array_command(),
                          example_state=np.zeros(2, np.float32))


@pytest.fixture
def node():
    context = Context()
    rclpy.init(context=context, domain_id=random_domain_id())
    node = ControllerNode(make_spec(), "params_node", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    node.trigger_configure()
    yield node
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    context.try_shutdown()


def wait_for(condition, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return False


def test_a_value_that_does_not_compile_is_rolled_back_and_the_old_controller_stays(node):
    before = node.loop
    result, = node.set_parameters([Parameter("horizon", value=T + 8)])
    assert result.successful  # the settings' checks pass; the ramp's fixed length fails only when traced
    assert wait_for(lambda: node.get_parameter("horizon").value == T)
    assert node.settings.horizon == T
    node._adopt_swap()
    assert node.loop is before and node.loop.controller.config.horizon == T


def test_a_value_that_compiles_takes_over_at_the_next_cycle(node):
    before = node.loop
    result, = node.set_parameters([Parameter("num_samples", value=24)])
    assert result.successful
    assert wait_for(lambda: node._swap is not None)
    node._adopt_swap()
    assert node.loop is not before and node.loop.controller.config.num_samples == 24
    assert node.loop.state.plan.shape == (T, 1)


def test_values_no_controller_takes_are_refused_with_the_reason(node):
    result, = node.set_parameters([Parameter("num_samples", value=1)])
    assert not result.successful and "K must be at least J + 1 = 2" in result.reason
    result, = node.set_parameters([Parameter("rate_hz", value=-5.0)])
    assert not result.successful and "rate_hz" in result.reason
    result, = node.set_parameters([Parameter("stale_periods", value=0)])
    assert not result.successful and "stale_periods" in result.reason
    assert node.get_parameter("num_samples").value == 16


def test_a_two_stage_controller_runs_in_the_node():
    from std_msgs.msg import Float64MultiArray

    from biased_mppi.core import TwoStageController

    cfg = MPPIConfig(horizon=8, num_samples=12, state_dim=4, control_dim=2, noise_cov=0.5, lower=-1.0, upper=1.0)
    ctrl = TwoStageController(cfg, 2, lambda x, u, p: jnp.stack([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]]),
                              lambda x, u, t, a, p: (x[0] - 1.0) ** 2)
    spec = ControllerSpec(controller=ctrl, state=adapters.array(4), command=adapters.array_command(),
                          example_state=np.zeros(4, np.float32))
    context = Context()
    rclpy.init(context=context, domain_id=random_domain_id())
    node = ControllerNode(spec, "two_stage_node", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        node.trigger_configure()
        node.trigger_activate()
        state = Float64MultiArray(data=[0.0, 0.0, 0.5, 0.0])

        def fed_and_planned():  # a fresh reading every poll: a reading older than 3 periods is stale
            node._on_state(state)
            return node.loop.stats.planned >= 3

        assert wait_for(fed_and_planned, 30.0)
        assert node.loop.controller.config.num_samples == 12 and node.dropped == 0
        node._on_state(Float64MultiArray(data=[0.0, 0.0, 0.5]))  # wrong length: dropped
        assert node.dropped == 1
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
