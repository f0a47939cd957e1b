"""The paper's real-world experiment through ROS 2 (the ``[ros]`` extra), on the library's node
(``biased_mppi.ros``):

  ``thrown_box``  a simulated base with motion capture, and the spec of its controller node
  ``campaign``    ``biased-mppi ros thrown-box``: N throws per method through ROS 2, into a results folder
"""
