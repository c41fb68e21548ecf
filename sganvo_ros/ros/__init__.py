"""The ROS 2 adapters: the only sub-package that imports rclpy or ROS message packages.

``vo_node`` (:mod:`~sganvo_ros.ros.node`) is a thin adapter over
:class:`~sganvo_ros.vo.odometer.Odometer`; ``sganvo-play`` and the demo drive it from bags.
"""
