"""The controller node over real DDS, as separate processes on loopback (a random ROS_DOMAIN_ID): the
thrown-box node (Biased-MPPI, K = 32) and the simulated base with its motion capture.

It publishes finite commands at its rate with the plan and the samples for rviz; a bad parameter is
refused and it keeps running (a good one is compiled in the background and taken over); NaN and
malformed state messages are dropped, never planned on; deactivation sends the safe action; the
simulator killed: the node sends the safe action within its stale limit, and recovers when the
simulator is back; the node killed: the base stops within its command watchdog."""

import json
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Path
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from biased_mppi.paper.ros.thrown_box import BOX_TOPIC, COMMAND_TOPIC, ROBOT_TOPIC
from biased_mppi.paper.scenarios.thrown_box import ThrownBoxScenario
from biased_mppi.ros.launch import Peer, Process, node_command, random_domain_id, ros_environment, simulator_command

pytestmark = [pytest.mark.xdist_group("ros-node"), pytest.mark.integration]  # ROS processes

NODE = "thrown_box_controller"
RATE, STALE_PERIODS, WATCHDOG = 10.0, 3, 0.3
SPEC = "biased_mppi.paper.ros.thrown_box:controller_spec"
# The sources of a cycle that planned on its state: an overrun (the previous plan's next input) is timing,
# which a loaded machine (the suite shares two cores) may cause; it is measured by the campaign, not here.
PLANNING = {"plan", "overrun"}
LIMIT_MS = STALE_PERIODS * 1000 / RATE


def assert_cycles_planned_on_fresh_states(diags):
    """Every cycle planned unless the state it read was older than the stale limit, or a reading was missing
    (age "nan"; then the safe action): the rule on the node's own clock, whatever a loaded machine does to
    when the cycles and the messages come."""
    assert diags
    for d in diags:
        stale = not float(d["state_age_ms"]) <= LIMIT_MS
        assert (d["source"] == "stale") if stale else (d["source"] in PLANNING), d


class Lab:
    def __init__(self, logs):
        self.domain = random_domain_id()
        self.env = ros_environment(self.domain)
        self.logs = logs
        self.sim = self.start_simulator()
        self.node = Process(node_command(SPEC, NODE, {"method": "biased", "num_samples": 32},
                                         {"rate_hz": RATE, "stale_periods": STALE_PERIODS}),
                            self.env, logs / "node.log").start()
        self.peer = Peer(self.domain, "test_peer")
        diag = lambda m: {kv.key: kv.value for kv in m.status[0].values}  # noqa: E731
        self.commands = self.peer.collect(COMMAND_TOPIC, Twist, keep=lambda m: (m.linear.x, m.angular.z))
        self.diagnostics = self.peer.collect(f"/{NODE}/diagnostics", DiagnosticArray, keep=diag)
        self.robot = self.peer.collect(ROBOT_TOPIC, PoseStamped, keep=lambda m: (
            m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.pose.position.x, m.pose.position.y))
        self.boxes = self.peer.collect(BOX_TOPIC, PoseStamped, keep=lambda m: (m.pose.position.x, m.pose.position.y))
        self.plans = self.peer.collect(f"/{NODE}/plan", Path, keep=lambda m: len(m.poses))
        self.markers = self.peer.collect(f"/{NODE}/samples", MarkerArray,
                                         keep=lambda m: [(mk.color.r, mk.color.g, len(mk.points)) for mk in m.markers])
        self.reset_pub = self.peer.publisher("/thrown_box_simulator/reset", String)
        self.fake_pose = self.peer.publisher(ROBOT_TOPIC, PoseStamped)
        assert self.peer.transition(NODE, "configure", timeout=180.0), self.log()
        self.reset(0)
        assert self.peer.transition(NODE, "activate"), self.log()

    def start_simulator(self):
        return Process(simulator_command(watchdog_s=WATCHDOG), self.env, self.logs / "simulator.log").start()

    def reset(self, seed):
        start = np.asarray(ThrownBoxScenario().throw(seed).start, float)
        assert self.peer.wait_for(lambda: self.reset_pub.get_subscription_count() > 0, 60.0), "no simulator"
        for _ in range(3):
            after = len(self.boxes)
            self.reset_pub.publish(String(data=json.dumps({"seed": seed})))
            if self.peer.wait_for(lambda: any(math.dist(p, start) < 0.3 for _, p in self.boxes[after:]), 10.0):
                time.sleep(0.3)
                return
        raise AssertionError("the simulator did not reset")

    def since(self, stream, t0):
        return [v for t, v in list(stream) if t >= t0]

    def log(self):
        return (self.logs / "node.log").read_text()[-3000:]

    def close(self):
        self.peer.close()
        self.node.stop()
        self.sim.stop()


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    lab = Lab(tmp_path_factory.mktemp("ros-node"))
    yield lab
    lab.close()


def test_it_publishes_finite_commands_at_its_rate_with_the_plan_and_samples(lab):
    t0 = time.monotonic()
    time.sleep(3.0)
    commands = lab.since(lab.commands, t0)
    assert 0.3 * 3 * RATE <= len(commands) <= 1.5 * 3 * RATE  # loose: the suite shares two cores
    assert np.all(np.isfinite(commands)) and np.abs(np.asarray(commands)).max() > 0.1  # the robot drives
    diags = lab.since(lab.diagnostics, t0)
    assert_cycles_planned_on_fresh_states(diags)
    assert sum(d["source"] == "plan" for d in diags) > len(diags) / 2
    assert all(d["safe_action"] == "braking" for d in diags)
    assert sum(float(v) for k, v in diags[-1].items() if k.startswith("share/")) == pytest.approx(1.0, abs=1e-3)
    assert math.isfinite(float(diags[-1]["latency_p99_ms"]))  # measured by the campaign, never asserted here
    assert lab.since(lab.plans, t0) and lab.since(lab.plans, t0)[-1] == 51  # T + 1 poses
    markers = lab.since(lab.markers, t0)[-1]
    assert len(markers) == 20 and all(n == 51 for _, _, n in markers)
    assert markers[0][1] > markers[-1][1]  # the cheapest green, the costliest shown red


def test_a_bad_parameter_is_refused_and_the_node_keeps_running(lab):
    t0 = time.monotonic()
    (ok, why), = lab.peer.set_parameters(NODE, num_samples=0)
    assert not ok and "num_samples" in why
    (ok, why), = lab.peer.set_parameters(NODE, sampler="pink")
    assert not ok and "unknown sampler 'pink'" in why
    (ok, why), = lab.peer.set_parameters(NODE, eta_max=1.0)
    assert not ok and "eta_min" in why and "swap them" in why
    (ok, why), = lab.peer.set_parameters(NODE, deadline_fraction=1.5)
    assert not ok and "deadline_fraction" in why
    assert lab.peer.get_parameters(NODE, "num_samples", "sampler", "eta_max") == {
        "num_samples": 32, "sampler": "", "eta_max": 10.0}
    time.sleep(1.0)
    assert len(lab.since(lab.commands, t0)) >= 0.3 * RATE * (time.monotonic() - t0)
    # A good value: compiled in the background while the old controller keeps control, then taken over.
    t1 = time.monotonic()
    (ok, _), = lab.peer.set_parameters(NODE, num_samples=48)
    assert ok
    assert lab.peer.wait_for(lambda: any(d["num_samples"] == "48" for d in lab.since(lab.diagnostics, t1)), 60.0)
    swapped = next(t for t, d in lab.diagnostics if t >= t1 and d["num_samples"] == "48")
    # The old controller kept control while the new one compiled: cycles went on (how evenly is timing, which
    # a loaded machine stretches; measured idle: the largest gap 0.15-0.23 s, docs/robot.md).
    assert any(d["num_samples"] == "32" for t, d in lab.diagnostics if t1 < t < swapped)
    time.sleep(1.0)
    assert_cycles_planned_on_fresh_states(lab.since(lab.diagnostics, swapped))


def _bad_poses():
    nan = PoseStamped()
    nan.pose.position.x = math.nan
    nan.pose.orientation.w = 1.0
    inf = PoseStamped()
    inf.pose.position.y = math.inf
    inf.pose.orientation.w = 1.0
    unset = PoseStamped()  # orientation all zeros: no unit quaternion
    return [nan, inf, unset]


def _send_bad_poses(lab, rounds, pause=0.05) -> int:
    sent = 0
    for _ in range(rounds):
        for msg in _bad_poses():
            msg.header.stamp = lab.peer.node.get_clock().now().to_msg()
            lab.fake_pose.publish(msg)
            sent += 1
        time.sleep(pause)
    return sent


def _dropped(lab) -> int:
    return int(lab.diagnostics[-1][1]["dropped_messages"])


def test_nan_and_malformed_states_are_dropped(lab):
    before = _dropped(lab)
    t0 = time.monotonic()
    sent = _send_bad_poses(lab, 5)
    # Every one read is dropped (the subscription keeps the last 5, so under load some are never read at all).
    assert lab.peer.wait_for(lambda: _dropped(lab) > before, 5.0)
    time.sleep(0.3)
    assert before < _dropped(lab) <= before + sent
    diags = lab.since(lab.diagnostics, t0)
    assert_cycles_planned_on_fresh_states(diags)
    assert all(d["invalid_cycles"] == "0" for d in diags)
    assert np.all(np.isfinite(lab.since(lab.commands, t0)))


def test_deactivation_sends_the_safe_action_and_stops(lab):
    assert lab.peer.transition(NODE, "deactivate")
    time.sleep(0.3)
    assert lab.commands[-1][1] == (0.0, 0.0)  # braking
    t0 = time.monotonic()
    time.sleep(0.5)
    assert not lab.since(lab.commands, t0)
    assert lab.peer.lifecycle_state(NODE) == "inactive"
    lab.reset(1)
    assert lab.peer.transition(NODE, "activate")


def test_the_simulator_killed_gives_the_safe_action_and_the_node_recovers_when_it_is_back(lab):
    time.sleep(1.0)
    lab.sim.kill()
    t_kill = time.monotonic()
    assert lab.peer.wait_for(lambda: lab.since(lab.diagnostics, t_kill) and
                             lab.since(lab.diagnostics, t_kill)[-1]["source"] == "stale", 10.0)
    # Every cycle follows the rule on the age the node measured on its own clock: older than the limit, the
    # safe action; younger, a plan. (When the first stale cycle comes is timing: a starved process ticks late.)
    cycles = lab.since(lab.diagnostics, t_kill - 1.0)
    assert any(d["source"] == "stale" for d in cycles)
    assert_cycles_planned_on_fresh_states(cycles)
    first_stale = next(t for t, d in lab.diagnostics if t >= t_kill and d["source"] == "stale")
    time.sleep(0.5)
    assert all(c == (0.0, 0.0) for c in lab.since(lab.commands, first_stale + 0.05))
    assert "stale state" in (lab.logs / "node.log").read_text()
    # With only NaN and malformed poses coming in, it never plans: they are dropped and the state stays stale.
    before, t_bad = _dropped(lab), time.monotonic()
    _send_bad_poses(lab, 10, pause=0.1)
    assert _dropped(lab) > before
    assert {d["source"] for d in lab.since(lab.diagnostics, t_bad)} == {"stale"}
    assert all(c == (0.0, 0.0) for c in lab.since(lab.commands, t_bad))
    # Back: it plans again on the new simulator's poses.
    lab.sim = lab.start_simulator()
    lab.reset(2)
    t_back = time.monotonic()
    assert lab.peer.wait_for(lambda: any(d["source"] == "plan" for d in lab.since(lab.diagnostics, t_back)), 10.0)
    time.sleep(1.0)
    recent = lab.since(lab.commands, time.monotonic() - 0.5)
    assert recent and max(abs(v) for v, _ in recent) > 0.1


def test_the_node_killed_the_base_stops_within_its_watchdog(lab):
    lab.reset(3)  # a new throw: the robot sets off at full speed, long before the box flies
    time.sleep(1.0)
    moving = [p for _, p in lab.robot[-20:]]
    assert math.dist(moving[0][1:], moving[-1][1:]) > 0.05
    lab.node.kill()  # SIGKILL: nothing is sent on the way out
    t_kill = time.time()  # the simulator stamps its poses with the system clock: judged on the stamps
    time.sleep(WATCHDOG + 1.0)
    poses = sorted(p for _, p in lab.robot if p[0] >= t_kill)
    last_move = max(b[0] for a, b in zip(poses, poses[1:]) if math.dist(a[1:], b[1:]) > 1e-6)
    assert last_move - t_kill <= WATCHDOG + 0.1
    tail = [p for p in poses if p[0] >= t_kill + WATCHDOG + 0.2]
    assert tail and math.dist(tail[0][1:], tail[-1][1:]) < 1e-9
