"""The visual odometry core, free of ROS: the odometer and its stages beside the network.

:mod:`~sganvo_ros.vo.odometer` is the one stateful inference path that the node,
``sganvo-eval run`` and the benchmarks step; motion refinement, stereo depth fusion and
stereo pairing are the stages beyond the paper.
"""
