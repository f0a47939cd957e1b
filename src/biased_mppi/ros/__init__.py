"""Biased-MPPI on a robot through ROS 2 (the ``[ros]`` extra: ``pip install 'biased-mppi[ros]'``, ROS 2's
wheels, no ROS installation needed).

  ``node``        ``ControllerNode``: a lifecycle node for any controller (deadlines, stale-state and
                  NaN handling, the safe action, diagnostics, the plan and samples for rviz)
  ``adapters``    messages to states and inputs to messages (Odometry, PoseStamped, Twist, arrays, yours)
  ``launch``      processes and a peer node to drive them (what the paper's campaign and the tests share)

The paper's thrown-box experiment through ROS 2 (its simulator, controller spec and campaign) is
``biased_mppi.paper.ros``.

How to wire a robot: ``docs/robot.md``.
"""

try:
    import rclpy  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError("biased_mppi.ros needs ROS 2's Python packages: pip install 'biased-mppi[ros]' (wheels from "
                      "the package registry; no ROS installation needed)") from e
