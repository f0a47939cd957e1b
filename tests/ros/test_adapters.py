"""Adapters read real ROS 2 messages into states (poses with velocities estimated from their stamps,
odometry, arrays) and refuse what cannot be planned on (NaN, inf, wrong lengths, missing fields); command
adapters write inputs into messages."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray

from biased_mppi.ros import adapters


def stamped_pose(t, x, y, yaw):
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    _, _, msg.pose.orientation.z, msg.pose.orientation.w = adapters.quaternion_of_yaw(yaw)
    return msg


def test_a_pose_gives_its_state_and_velocities_from_successive_poses():
    read = adapters.pose(("x", "y", "yaw", "v", "vx", "vy", "wz"), window=0.1)
    for k in range(20):  # 100 Hz, 1.5 m/s along the heading 0.5 rad, turning at 0.2 rad/s
        t = 100.0 + 0.01 * k
        yaw = 0.5 + 0.2 * 0.01 * k
        r = read(stamped_pose(t, 1.5 * math.cos(0.5) * 0.01 * k, 1.5 * math.sin(0.5) * 0.01 * k, yaw), received=0.0)
    x, y, yaw, v, vx, vy, wz = r.x
    assert r.stamp == pytest.approx(100.19, abs=1e-6)
    assert yaw == pytest.approx(0.5 + 0.2 * 0.19, abs=1e-6)
    assert (vx, vy) == pytest.approx((1.5 * math.cos(0.5), 1.5 * math.sin(0.5)), abs=1e-6)
    assert v == pytest.approx(1.5, abs=1e-2) and wz == pytest.approx(0.2, abs=1e-4)


def test_a_pose_with_nan_or_inf_is_refused():
    read = adapters.pose()
    assert read(stamped_pose(1.0, math.nan, 0.0, 0.0), 0.0) is None
    bad = stamped_pose(1.0, 0.0, 0.0, 0.0)
    bad.pose.orientation.z = math.inf
    assert read(bad, 0.0) is None
    unset = stamped_pose(1.0, 0.0, 0.0, 0.0)
    unset.pose.orientation.w = 0.0  # all-zero quaternion: an orientation never filled in
    assert read(unset, 0.0) is None
    assert read(stamped_pose(1.0, 0.5, 0.25, 0.1), 0.0).x == pytest.approx([0.5, 0.25, 0.1])


def test_odometry_reads_the_pose_and_the_child_frame_twist():
    msg = Odometry()
    msg.header.stamp.sec = 7
    msg.pose.pose.position.x, msg.pose.pose.position.y = 1.0, -2.0
    _, _, msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = adapters.quaternion_of_yaw(-3.0)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = 0.7, 0.1
    r = adapters.odometry(("x", "y", "yaw", "v", "wz"))(msg, 0.0)
    assert r.x == pytest.approx([1.0, -2.0, -3.0, 0.7, 0.1]) and r.stamp == 7.0


def test_an_array_of_the_wrong_length_or_with_nan_is_refused():
    read = adapters.array(3)
    assert read(Float64MultiArray(data=[1.0, 2.0]), 5.0) is None
    assert read(Float64MultiArray(data=[1.0, math.nan, 2.0]), 5.0) is None
    r = read(Float64MultiArray(data=[1.0, 2.0, 3.0]), 5.0)
    assert r.x.tolist() == [1.0, 2.0, 3.0] and r.stamp == 5.0  # no header: the receive time


def test_a_user_adapter_that_raises_or_returns_none_drops_the_message():
    read = adapters.state_function(Float64MultiArray, lambda m: (m.data[0], m.data[1]), dim=1)
    assert read(Float64MultiArray(data=[]), 0.0) is None  # IndexError inside: malformed
    assert adapters.state_function(Float64MultiArray, lambda m: None)(Float64MultiArray(), 0.0) is None
    r = read(Float64MultiArray(data=[4.0, 12.5]), 0.0)
    assert r.x.tolist() == [4.0] and r.stamp == 12.5


def test_unknown_fields_are_refused_when_the_adapter_is_built():
    with pytest.raises(ValueError, match="unknown state fields"):
        adapters.pose(("x", "speed"))
    with pytest.raises(ValueError, match="twist axes"):
        adapters.twist(("forward",))


def test_command_adapters_write_the_inputs():
    msg = adapters.twist(("x", "y"), ("z",)).write(np.array([0.5, -0.25, 0.75]))
    assert isinstance(msg, Twist)
    assert (msg.linear.x, msg.linear.y, msg.angular.z) == (0.5, -0.25, 0.75)
    assert list(adapters.array_command().write(np.array([1.0, 2.0])).data) == [1.0, 2.0]


def test_yaw_and_quaternion_round_trip():
    for yaw in np.linspace(-3.1, 3.1, 13):
        q = adapters.quaternion_of_yaw(yaw)
        msg = PoseStamped().pose.orientation
        msg.x, msg.y, msg.z, msg.w = q
        assert adapters.yaw_of(msg) == pytest.approx(yaw, abs=1e-12)


def test_the_simulators_box_is_the_scenarios_box():
    # The simulator's NumPy kinematics (no JAX per 100 Hz message) agree with scenarios.thrown_box.box_state.
    from biased_mppi.paper.ros.thrown_box import box_at
    from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario, box_state

    throw = ThrownBoxScenario().throw(4)
    for t in np.linspace(0.0, 4.0, 41):
        np.testing.assert_allclose(box_at(throw, t), np.asarray(box_state(throw, t).position), atol=1e-5)
