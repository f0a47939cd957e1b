"""Biased-MPPI on a robot through ROS 2 (the ``[ros]`` extra: ``pip install 'biased-mppi[ros]'``, ROS 2's
wheels, no ROS installation needed).

  ``node``        ``ControllerNode``: a lifecycle node for any controller (deadlines, stale-state and
                  NaN handling, the safe action, diagnostics, the plan and samples for rviz)
  ``adapters``    messages to states and inputs to messages (Odometry, PoseStamped, Twist, arrays, yours)
  ``thrown_box``  the paper's real-world experiment: a simulated base with motion capture, and the spec
                  of its controller node
  ``launch``      processes and a peer node to drive them (what the campaign and the tests share)
  ``campaign``    ``biased-mppi ros thrown-box``: N throws per method through ROS 2, into a results folder

How to wire a robot: ``docs/robot.md``.
"""

try:
    import rclpy  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError("biased_mppi.ros needs ROS 2's Python packages: pip install 'biased-mppi[ros]' (wheels from "
                      "the package registry; no ROS installation needed)") from e
