"""The paper's real-world experiment (Sec. VI) over ROS 2: a unicycle base and a thrown box, seen by a
motion capture system, and the controller node that brakes for the box.

``ThrownBoxSimulator`` (a plain node) stands in for the lab:
  * the robot is the unicycle of ``models.unicycle``, integrated exactly (arcs) at the motion-capture
    rate with the last ``cmd_vel`` (geometry_msgs/Twist: linear.x = v, angular.z = w, clipped to the
    base's limits);
  * a **command watchdog**, as a mobile base has: no command for ``watchdog_s`` seconds and the base
    stops (v = w = 0) until the next one;
  * ``/mocap/robot/pose`` and ``/mocap/box/pose`` (geometry_msgs/PoseStamped, frame "map") at
    ``mocap_hz``, stamped with the time of the measurement, with optional Gaussian position noise
    ``pose_noise`` [m] (and noise / 2 [rad] on the robot's yaw);
  * ``~/reset`` (std_msgs/String, JSON ``{"seed": s, "num_steps": N}``) puts the robot at X0 at rest and
    loads the seed's throw (``ThrownBoxScenario.throw``: the same throws as the in-process campaign).
    The episode's clock starts at the first command after the reset, so t = 0 is the controller's first
    input, as in the in-process loop; after N control periods the simulator publishes the episode on
    ``~/episode`` (std_msgs/String, JSON: the robot's states at every period, its fine trajectory, the
    commands received and the watchdog's stops) and keeps simulating.

``controller_spec`` is the node's side: the thrown-box controller of ``ThrownBoxScenario`` (Biased-MPPI
with braking, or MPPI), the robot's state [x, y, yaw] from its motion-capture pose, the box's position
and velocity (estimated from its poses over ``box_window`` seconds) as the controller's params, and
braking (zero velocity) as the safe action.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist
from rclpy.node import Node
from std_msgs.msg import String

from biased_mppi.models import unicycle
from biased_mppi.paper.scenarios.thrown_box import X0, BoxEstimate, Throw, ThrownBoxScenario
from biased_mppi.robot import SafeAction
from biased_mppi.ros import adapters
from biased_mppi.ros.node import ControllerSpec, Input, serve

__all__ = ["ThrownBoxSimulator", "controller_spec", "box_at", "advance", "ROBOT_TOPIC", "BOX_TOPIC", "COMMAND_TOPIC"]

ROBOT_TOPIC = "/mocap/robot/pose"
BOX_TOPIC = "/mocap/box/pose"
COMMAND_TOPIC = "/cmd_vel"


def box_at(throw: Throw, t: float) -> np.ndarray:
    """The box's true position [2] at episode time t [s] (``scenarios.thrown_box.box_state`` in NumPy,
    for the simulator's 100 Hz loop: no JAX dispatch per message)."""
    start, landing = np.asarray(throw.start, np.float64), np.asarray(throw.landing, np.float64)
    delta = landing - start
    distance = float(np.linalg.norm(delta))
    travelled = min(max((t - float(throw.time)) * float(throw.speed), 0.0), distance)
    return start + delta / max(distance, 1e-9) * travelled


def advance(x: np.ndarray, v: float, w: float, dt: float) -> np.ndarray:
    """The unicycle [px, py, theta] after dt seconds at constant (v, w), integrated exactly (an arc)."""
    px, py, th = x
    if abs(w) < 1e-9:
        return np.array([px + v * math.cos(th) * dt, py + v * math.sin(th) * dt, th])
    th2 = th + w * dt
    return np.array([px + v / w * (math.sin(th2) - math.sin(th)), py - v / w * (math.cos(th2) - math.cos(th)), th2])


class ThrownBoxSimulator(Node):
    """The robot, the box and the motion capture (module docstring)."""

    def __init__(self, mocap_hz: float = 100.0, pose_noise: float = 0.0, watchdog_s: float = 0.3,
                 node_name: str = "thrown_box_simulator", seed: int = 0, **kwargs):
        super().__init__(node_name, **kwargs)
        if not (mocap_hz > 0 and watchdog_s > 0 and pose_noise >= 0):
            raise ValueError("mocap_hz and watchdog_s must be positive, pose_noise >= 0")
        self.mocap_hz, self.pose_noise, self.watchdog_s = float(mocap_hz), float(pose_noise), float(watchdog_s)
        self._rng = np.random.default_rng(seed)
        self._scenario = ThrownBoxScenario()
        self.robot = np.asarray(X0, np.float64).copy()
        self.throw: Throw | None = None
        self.seed: int | None = None
        self.num_steps = self._scenario.num_steps
        self._command = (0.0, 0.0)
        self._last_command: float | None = None
        self._start: float | None = None  # wall time of the episode's t = 0
        self._last_tick = time.monotonic()
        self._trajectory: list = []
        self._commands: list = []
        self.watchdog_stops = 0
        self._stopped = True
        self._published = False
        self._robot_pub = self.create_publisher(PoseStamped, ROBOT_TOPIC, 10)
        self._box_pub = self.create_publisher(PoseStamped, BOX_TOPIC, 10)
        self._episode_pub = self.create_publisher(String, "~/episode", 10)
        self.create_subscription(Twist, COMMAND_TOPIC, self._on_command, 10)
        self.create_subscription(String, "~/reset", self._on_reset, 10)
        self.create_timer(1.0 / self.mocap_hz, self._tick)

    # ------------------------------------------------------------------ inputs
    def _on_command(self, msg: Twist) -> None:
        v = float(np.clip(msg.linear.x, -unicycle.V_MAX, unicycle.V_MAX))
        w = float(np.clip(msg.angular.z, -unicycle.W_MAX, unicycle.W_MAX))
        if not (math.isfinite(v) and math.isfinite(w)):
            v = w = 0.0
        now = time.monotonic()
        self._integrate(now)
        self._command, self._last_command = (v, w), now
        if self.throw is not None and self._start is None:
            self._start = now
            self._trajectory = [(0.0, *self.robot)]
        if self._start is not None:
            self._commands.append((now - self._start, v, w))

    def _on_reset(self, msg: String) -> None:
        try:
            request = json.loads(msg.data)
            seed = int(request["seed"])
            num_steps = int(request.get("num_steps", self._scenario.num_steps))
        except (ValueError, KeyError, TypeError) as e:
            self.get_logger().error(f"bad reset request {msg.data!r}: {e}")
            return
        self.seed, self.num_steps = seed, num_steps
        self.throw = Throw(*(np.asarray(a, np.float64) for a in self._scenario.throw(seed)))
        self.robot = np.asarray(X0, np.float64).copy()
        self._command, self._last_command, self._start = (0.0, 0.0), None, None
        self._trajectory, self._commands, self.watchdog_stops = [], [], 0
        self._published = False
        self._last_tick = time.monotonic()
        self.get_logger().info(f"reset: seed {seed}, the box lands at x = {float(self.throw.landing[0]):.2f} m")

    # ------------------------------------------------------------------ the world
    def _integrate(self, now: float) -> None:
        dt = now - self._last_tick
        self._last_tick = now
        if dt <= 0:
            return
        v, w = self._command
        if self._last_command is None or now - self._last_command > self.watchdog_s:
            if not self._stopped and self._last_command is not None:
                self.watchdog_stops += 1
            self._stopped = True
            if self._last_command is not None:  # moved until the watchdog fired, then stopped
                run = max(0.0, self._last_command + self.watchdog_s - (now - dt))
                self.robot = advance(self.robot, v, w, min(run, dt))
            self._command = (0.0, 0.0)
            return
        self._stopped = False
        self.robot = advance(self.robot, v, w, dt)

    def episode_time(self, now: float | None = None) -> float | None:
        """Seconds since the episode's first command (None before it)."""
        if self._start is None:
            return None
        return (time.monotonic() if now is None else now) - self._start

    def _tick(self) -> None:
        now = time.monotonic()
        self._integrate(now)
        t = self.episode_time(now)
        stamp = self.get_clock().now().to_msg()
        noise = self.pose_noise
        robot = self.robot + (self._rng.normal(0.0, noise, 3) * np.array([1.0, 1.0, 0.5]) if noise else 0.0)
        self._robot_pub.publish(self._pose(robot[0], robot[1], robot[2], stamp))
        if self.throw is not None:
            box = box_at(self.throw, 0.0 if t is None else t)
            if noise:
                box = box + self._rng.normal(0.0, noise, 2)
            self._box_pub.publish(self._pose(box[0], box[1], 0.0, stamp))
        if t is not None:
            self._trajectory.append((t, *self.robot))
            if not self._published and t >= self.num_steps * unicycle.DT:
                self._publish_episode()

    def _pose(self, x, y, yaw, stamp) -> PoseStamped:
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = stamp, "map"
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        _, _, qz, qw = adapters.quaternion_of_yaw(float(yaw))
        msg.pose.orientation.z, msg.pose.orientation.w = qz, qw
        return msg

    def _publish_episode(self) -> None:
        traj = np.asarray(self._trajectory, np.float64)
        times = np.arange(self.num_steps + 1) * unicycle.DT
        states = np.stack([np.interp(times, traj[:, 0], traj[:, i]) for i in (1, 2, 3)], axis=1)
        episode = {"seed": self.seed, "num_steps": self.num_steps, "states": states.tolist(),
                   "trajectory": traj.tolist(), "commands": self._commands, "watchdog_stops": self.watchdog_stops,
                   "mocap_hz": self.mocap_hz, "pose_noise": self.pose_noise, "watchdog_s": self.watchdog_s}
        self._episode_pub.publish(String(data=json.dumps(episode)))
        self._published = True


def controller_spec(method: str = "biased", num_samples: int = 300, sampling: str = "white",
                    box_window: float = 0.1, markers: int = 20) -> ControllerSpec:
    """The thrown-box controller node's spec (module docstring)."""
    del markers  # a node parameter; kept in the signature so a launch line may name it
    scenario = ThrownBoxScenario(sampling=sampling)
    scenario.check(method, num_samples)
    ctrl = scenario.controller(method, num_samples)
    box = adapters.pose(("x", "y", "vx", "vy"), window=box_window)

    def params_of(readings):
        b = readings["box"].x
        return BoxEstimate(np.asarray(b[:2], np.float32), np.asarray(b[2:], np.float32))

    example = BoxEstimate(np.zeros(2, np.float32), np.zeros(2, np.float32))
    return ControllerSpec(
        controller=ctrl, state=adapters.pose(("x", "y", "yaw")), command=adapters.twist(("x",), ("z",)),
        example_state=np.asarray(X0, np.float32), example_params=example, inputs=(Input("box", BOX_TOPIC, box),),
        params_of=params_of, safe_action=SafeAction.zero("braking"), state_topic=ROBOT_TOPIC,
        command_topic=COMMAND_TOPIC, frame_id="map")


def run_simulator(mocap_hz: float = 100.0, pose_noise: float = 0.0, watchdog_s: float = 0.3, seed: int = 0) -> None:
    """Run the simulator until SIGINT / SIGTERM."""
    serve(lambda: ThrownBoxSimulator(mocap_hz=mocap_hz, pose_noise=pose_noise, watchdog_s=watchdog_s, seed=seed))
