"""On a robot, without ROS: the control cycle (``RobotLoop``: the held controller state, compilation
before the first cycle, deadlines, a named safe action) and state estimation from poses
(``VelocityEstimator``). ``biased_mppi.ros`` puts them behind a ROS 2 node."""

from biased_mppi.robot.estimation import VelocityEstimator
from biased_mppi.robot.loop import SOURCES, Command, LoopStats, RobotLoop, SafeAction

__all__ = ["RobotLoop", "SafeAction", "Command", "LoopStats", "SOURCES", "VelocityEstimator"]
