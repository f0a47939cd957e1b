"""Messages to states and inputs to messages: how a ``ControllerNode`` is wired to a robot.

A **state adapter** reads one message into a ``Reading`` (x [n] and the time it was measured) or None
when the message cannot be planned on (a field missing, a wrong length, NaN or inf, an orientation
that is not a unit quaternion): the node drops it and counts it. Built in:
  ``odometry(fields)``      nav_msgs/Odometry (pose, and the twist in the child frame)
  ``pose(fields, window)``  geometry_msgs/PoseStamped, velocities estimated from successive poses (a
                            ``robot.VelocityEstimator``, as the paper did with motion capture)
  ``array(dim)``            std_msgs/Float64MultiArray, x = data (no header: the receive time)
  ``state_function(msg_type, read)``  a user adapter: ``read(msg) -> x`` or ``(x, stamp_seconds)``
``fields`` name the state's components in order, from:
  x y z        position [m]                    yaw roll pitch  orientation [rad] (yaw unwrapped for pose)
  v            forward speed [m/s] (Odometry: twist.linear.x; pose: the world velocity along the heading)
  vx vy        velocity [m/s] (Odometry: child frame; pose: world frame)      wz  turn rate [rad/s]

A **command adapter** turns u [m] into a message: ``twist(linear, angular)`` (geometry_msgs/Twist:
which input goes to which axis), ``array_command()`` (Float64MultiArray), or
``command_function(msg_type, write)`` with ``write(u) -> msg``.

The same readers serve the node's other inputs (``ControllerSpec.inputs``: e.g. an obstacle's pose
with its velocity), whose latest readings become the controller's params.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from biased_mppi.robot import VelocityEstimator

__all__ = ["Reading", "StateAdapter", "CommandAdapter", "odometry", "pose", "array", "state_function", "twist",
           "array_command", "command_function", "stamp_seconds", "yaw_of", "quaternion_of_yaw", "POSE_FIELDS",
           "ODOMETRY_FIELDS"]

POSE_FIELDS = ("x", "y", "z", "yaw", "roll", "pitch", "v", "vx", "vy", "wz")
ODOMETRY_FIELDS = POSE_FIELDS


class Reading(NamedTuple):
    """One state message read: x [n] float64 and stamp, when it was measured [s] (the header's, or the
    receive time for a message without one)."""

    x: np.ndarray
    stamp: float


def stamp_seconds(header) -> float:
    """A std_msgs/Header's stamp in seconds."""
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def yaw_of(q) -> float:
    """The yaw [rad] of a geometry_msgs/Quaternion (rotation about z, in (-pi, pi])."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _check_quaternion(q) -> None:
    """ValueError unless q is finite with a norm near 1 (a zero quaternion, an unset orientation, is malformed)."""
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not (math.isfinite(norm) and abs(norm - 1.0) < 0.1):
        raise ValueError(f"orientation is not a unit quaternion (norm {norm})")


def _roll_pitch(q) -> tuple[float, float]:
    roll = math.atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))
    return roll, pitch


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation by yaw about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def _check_fields(fields: Sequence[str], allowed: Sequence[str], what: str) -> tuple[str, ...]:
    fields = tuple(fields)
    unknown = [f for f in fields if f not in allowed]
    if not fields or unknown:
        raise ValueError(f"{what}: unknown state fields {unknown or '(none given)'}; choose from {list(allowed)}")
    return fields


def _finite(x) -> np.ndarray | None:
    x = np.asarray(x, np.float64).reshape(-1)
    return x if np.all(np.isfinite(x)) else None


@dataclasses.dataclass
class StateAdapter:
    """A message type and ``read(msg, received) -> Reading | None`` (``received``: the node's clock [s]
    when the message arrived). ``reset()`` forgets any history (a new run)."""

    msg_type: Any
    read: Callable[[Any, float], Reading | None]
    dim: int | None = None
    reset: Callable[[], None] = lambda: None
    name: str = "state"

    def __call__(self, msg, received: float) -> Reading | None:
        try:
            reading = self.read(msg, received)
        except (AttributeError, TypeError, ValueError, IndexError):
            return None  # malformed: dropped and counted by the node
        if reading is None:
            return None
        x = _finite(reading.x)
        if x is None or (self.dim is not None and x.shape != (self.dim,)) or not math.isfinite(reading.stamp):
            return None
        return Reading(x, float(reading.stamp))


def odometry(fields: Sequence[str] = ("x", "y", "yaw")) -> StateAdapter:
    """nav_msgs/Odometry -> x with these ``fields`` (module docstring); stamp from its header."""
    from nav_msgs.msg import Odometry

    fields = _check_fields(fields, ODOMETRY_FIELDS, "odometry")

    def read(msg, received):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        _check_quaternion(q)
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        roll, pitch = _roll_pitch(q)
        values = dict(x=p.x, y=p.y, z=p.z, yaw=yaw_of(q), roll=roll, pitch=pitch, v=lin.x, vx=lin.x, vy=lin.y,
                      wz=ang.z)
        return Reading(np.array([values[f] for f in fields]), stamp_seconds(msg.header))

    return StateAdapter(Odometry, read, dim=len(fields), name="odometry")


def pose(fields: Sequence[str] = ("x", "y", "yaw"), window: float = 0.1) -> StateAdapter:
    """geometry_msgs/PoseStamped -> x with these ``fields``; v, vx, vy, wz estimated over the last
    ``window`` seconds of poses (by their stamps). Messages whose stamp does not advance restart the
    estimate."""
    from geometry_msgs.msg import PoseStamped

    fields = _check_fields(fields, POSE_FIELDS, "pose")
    estimator = VelocityEstimator(window=window, angular=(2,))

    def read(msg, received):
        p, q = msg.pose.position, msg.pose.orientation
        _check_quaternion(q)
        stamp = stamp_seconds(msg.header)
        measured = _finite([p.x, p.y, yaw_of(q)])
        if measured is None:
            return None
        unwrapped = estimator.update(stamp, measured)
        vx, vy, wz = estimator.velocity()
        roll, pitch = _roll_pitch(q)
        yaw = unwrapped[2]
        values = dict(x=p.x, y=p.y, z=p.z, yaw=yaw, roll=roll, pitch=pitch, vx=vx, vy=vy, wz=wz,
                      v=vx * math.cos(yaw) + vy * math.sin(yaw))
        return Reading(np.array([values[f] for f in fields]), stamp)

    return StateAdapter(PoseStamped, read, dim=len(fields), reset=estimator.reset, name="pose")


def array(dim: int) -> StateAdapter:
    """std_msgs/Float64MultiArray -> x = data (length ``dim``); no header, so its receive time."""
    from std_msgs.msg import Float64MultiArray

    def read(msg, received):
        return Reading(np.asarray(msg.data, np.float64), received)

    return StateAdapter(Float64MultiArray, read, dim=int(dim), name="array")


def state_function(msg_type, read: Callable[[Any], Any], dim: int | None = None) -> StateAdapter:
    """A user adapter: ``read(msg) -> x`` (stamped with the receive time) or ``(x, stamp_seconds)``."""

    def wrapped(msg, received):
        out = read(msg)
        if out is None:
            return None
        if isinstance(out, tuple) and len(out) == 2 and np.ndim(out[1]) == 0:
            return Reading(np.asarray(out[0], np.float64), float(out[1]))
        return Reading(np.asarray(out, np.float64), received)

    return StateAdapter(msg_type, wrapped, dim=dim, name=getattr(read, "__name__", "function"))


@dataclasses.dataclass(frozen=True)
class CommandAdapter:
    """A message type and ``write(u [m]) -> msg``."""

    msg_type: Any
    write: Callable[[np.ndarray], Any]
    name: str = "command"


_AXES = ("x", "y", "z")


def twist(linear: Sequence[str | None] = ("x",), angular: Sequence[str | None] = ("z",)) -> CommandAdapter:
    """u -> geometry_msgs/Twist: the first len(linear) inputs to the named linear axes, the next
    len(angular) to the angular ones (None skips an input). Default: u = [v, w] of a unicycle."""
    from geometry_msgs.msg import Twist

    for axis in (*linear, *angular):
        if axis is not None and axis not in _AXES:
            raise ValueError(f"twist axes are 'x', 'y', 'z' (or None), got {axis!r}")
    linear, angular = tuple(linear), tuple(angular)

    def write(u):
        msg = Twist()
        for i, axis in enumerate(linear):
            if axis is not None:
                setattr(msg.linear, axis, float(u[i]))
        for i, axis in enumerate(angular):
            if axis is not None:
                setattr(msg.angular, axis, float(u[len(linear) + i]))
        return msg

    return CommandAdapter(Twist, write, name="twist")


def array_command() -> CommandAdapter:
    """u -> std_msgs/Float64MultiArray(data=u)."""
    from std_msgs.msg import Float64MultiArray

    return CommandAdapter(Float64MultiArray, lambda u: Float64MultiArray(data=[float(v) for v in u]), name="array")


def command_function(msg_type, write: Callable[[np.ndarray], Any]) -> CommandAdapter:
    """A user adapter: ``write(u [m]) -> msg``."""
    return CommandAdapter(msg_type, write, name=getattr(write, "__name__", "function"))
