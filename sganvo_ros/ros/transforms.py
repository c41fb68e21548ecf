"""``vo_node``'s TF: the odom -> base broadcast, and where the camera mount comes from.

The camera's mount on the robot, ``T_base_cam``, turns camera odometry into base odometry.
On a robot with a URDF, robot_state_publisher already broadcasts base -> camera, so it is
looked up in TF, as rtabmap_ros and isaac_ros_visual_slam do, and the ``base_to_camera_*``
parameters are the fallback. The node broadcasts the parameters' mount itself only with
``publish_camera_tf``: a second parent of the camera frame would break the TF tree.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.time import Time
from std_msgs.msg import Header

from sganvo_ros.ros.conversion import extrinsic_matrix, transform_msg, transform_to_matrix
from sganvo_ros.ros.node_settings import NodeSettings


@dataclass(frozen=True)
class Tf2:
    """The tf2_ros pieces the node uses, so tests can pass stand-ins (no tf2_ros wheel here)."""

    broadcaster: Callable[[Node], Any]  # TransformBroadcaster(node)
    static_broadcaster: Callable[[Node], Any]  # StaticTransformBroadcaster(node)
    listener: Callable[[Node], Any]  # TransformListener(Buffer(), node); looks up by .buffer
    lookup_error: type[Exception]  # what a failed lookup raises (tf2's TransformException)


def load_tf2() -> Tf2 | None:
    """Return tf2_ros's broadcasters and listener, or None where tf2_ros is not installed."""
    try:
        import tf2_ros
    except ImportError:
        return None
    return Tf2(
        broadcaster=tf2_ros.TransformBroadcaster,
        static_broadcaster=tf2_ros.StaticTransformBroadcaster,
        listener=lambda node: tf2_ros.TransformListener(tf2_ros.Buffer(), node),
        lookup_error=tf2_ros.TransformException,
    )


class RobotTransforms:
    """Broadcasts ``vo_node``'s transforms and knows the camera's mount on the base."""

    def __init__(self, node: Node, settings: NodeSettings, tf2: Tf2 | None) -> None:
        self._settings = settings
        self._logger = node.get_logger()
        self._tf2 = tf2
        self._broadcaster = None
        self._static_broadcaster = None
        self._listener = None
        self._mount: np.ndarray | None = None  # T_base_cam, fixed at the first frame
        if tf2 is None:
            if settings.publish_tf or settings.publish_camera_tf:
                self._logger.warning(
                    "publish_tf or publish_camera_tf is set but tf2_ros cannot be imported: "
                    "no TF is broadcast"
                )
            return
        if settings.publish_tf:
            self._broadcaster = tf2.broadcaster(node)
        if settings.publish_camera_tf:
            self._static_broadcaster = tf2.static_broadcaster(node)
        else:
            self._listener = tf2.listener(node)

    def base_to_camera(self, camera_frame: str, stamp: TimeMsg) -> np.ndarray:
        """``T_base_cam``: from TF or the parameters, decided at the first frame and kept.

        Kept, because a mount that changed under a running trajectory would make the base
        pose jump. With ``publish_camera_tf`` the static base -> camera goes out here, once.
        """
        if self._mount is None:
            self._mount = self._find_mount(camera_frame)
            if self._static_broadcaster is not None:
                header = Header(stamp=stamp, frame_id=self._settings.base_frame)
                self._static_broadcaster.sendTransform(
                    transform_msg(header, camera_frame, self._mount)
                )
        return self._mount

    def publish_odometry(self, stamp: TimeMsg, t_odom_base: np.ndarray) -> None:
        """Broadcast odom -> base at the left image's stamp (with ``publish_tf``)."""
        if self._broadcaster is not None:
            header = Header(stamp=stamp, frame_id=self._settings.odom_frame)
            self._broadcaster.sendTransform(
                transform_msg(header, self._settings.base_frame, t_odom_base)
            )

    def _find_mount(self, camera_frame: str) -> np.ndarray:
        s = self._settings
        link = f"{s.base_frame} -> {camera_frame}"
        parameters = extrinsic_matrix(s.base_to_camera_translation, s.base_to_camera_rotation)
        if self._listener is None:
            why = "publish_camera_tf" if self._tf2 is not None else "no tf2_ros"
            self._logger.info(f"{link} from the base_to_camera_* parameters ({why})")
            return parameters
        try:
            found = self._listener.buffer.lookup_transform(
                s.base_frame, camera_frame, Time(), Duration(seconds=s.camera_tf_timeout)
            )
        except self._tf2.lookup_error as err:
            self._logger.warning(
                f"no TF {link} within camera_tf_timeout {s.camera_tf_timeout:g} s ({err}); "
                "using the base_to_camera_* parameters"
            )
            return parameters
        self._logger.info(f"{link} from TF")
        return transform_to_matrix(found.transform)
