"""Build and parse the ROS 2 Jazzy messages of a stereo bag with ``rosbags`` (no ROS install).

Always the Jazzy type store (``Stores.LATEST`` is a later distribution), so the definitions
and type hashes written to a bag are the ones Jazzy's ``ros2 bag`` expects.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from sganvo_ros.data.errors import DataError

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"

# The frame of sganvo-kitti2bag's ground truth: the left camera's pose in the first left
# camera frame (KITTI's convention). The cameras' frame ids are their pair's (camera_pair.py).
GROUND_TRUTH_FRAME_ID = "world"

_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}


@cache
def typestore() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


def _header(stamp_ns: int, frame_id: str) -> Any:
    types = typestore().types
    stamp = types["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )
    return types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


def stamp_ns(header: Any) -> int:
    """Header stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def image_message(image: np.ndarray, stamp: int, frame_id: str, encoding: str = "rgb8") -> Any:
    """``sensor_msgs/Image`` rgb8, or mono8, from an ``HxWx3`` uint8 RGB array.

    mono8 takes a grey image read as RGB (three equal channels); a colour one is refused, so
    colour is never dropped unseen.
    """
    height, width = image.shape[:2]
    if encoding == "mono8":
        grey = image[..., 0]
        if not (np.array_equal(grey, image[..., 1]) and np.array_equal(grey, image[..., 2])):
            raise DataError(f"{frame_id}: a colour image cannot be written as mono8")
        image = grey
    elif encoding != "rgb8":
        raise DataError(f"{frame_id}: cannot write encoding {encoding!r} (use rgb8 or mono8)")
    return typestore().types[IMAGE](
        header=_header(stamp, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=_CHANNELS[encoding] * width,
        data=np.ascontiguousarray(image, dtype=np.uint8).reshape(-1),
    )


def image_to_rgb(message: Any, topic: str) -> np.ndarray:
    """``HxWx3`` uint8 RGB from an rgb8, bgr8 or mono8 ``Image`` (mono repeated 3 times)."""
    encoding = message.encoding.lower()
    channels = _CHANNELS.get(encoding)
    if channels is None:
        raise DataError(
            f"{topic}: image encoding {message.encoding!r} is not supported "
            f"(use {', '.join(_CHANNELS)})"
        )
    height, width, step = int(message.height), int(message.width), int(message.step)
    data = np.asarray(message.data, dtype=np.uint8)
    if step < width * channels or data.size < height * step:
        raise DataError(
            f"{topic}: {width}x{height} {encoding} image with step {step} holds {data.size} bytes"
        )
    rows = data[: height * step].reshape(height, step)[:, : width * channels]
    pixels = rows.reshape(height, width, channels)
    if encoding == "rgb8":
        return pixels.copy()
    if encoding == "bgr8":
        return np.ascontiguousarray(pixels[:, :, ::-1])
    return np.repeat(pixels, 3, axis=2)


def camera_info_message(
    intrinsics: np.ndarray,
    projection: np.ndarray,
    width: int,
    height: int,
    stamp: int,
    frame_id: str,
) -> Any:
    """Rectified ``CameraInfo``: K, identity R, P and zero plumb-bob distortion."""
    types = typestore().types
    return types[CAMERA_INFO](
        header=_header(stamp, frame_id),
        height=height,
        width=width,
        distortion_model="plumb_bob",
        d=np.zeros(5, dtype=np.float64),
        k=np.asarray(intrinsics, dtype=np.float64).reshape(9).copy(),
        r=np.eye(3, dtype=np.float64).reshape(9),
        p=np.asarray(projection, dtype=np.float64).reshape(12).copy(),
        binning_x=0,
        binning_y=0,
        roi=types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def camera_info_matrices(message: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(K 3x3, P 3x4)`` float64 of a ``CameraInfo``."""
    return (
        np.asarray(message.k, dtype=np.float64).reshape(3, 3).copy(),
        np.asarray(message.p, dtype=np.float64).reshape(3, 4).copy(),
    )


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Return the unit quaternion ``[x, y, z, w]`` of a rotation matrix (Shepperd, w >= 0)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    candidates = np.array([trace, m[0, 0], m[1, 1], m[2, 2]])
    best = int(np.argmax(candidates))
    if best == 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif best == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif best == 2:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    quaternion = np.array(q, dtype=np.float64)
    quaternion /= np.linalg.norm(quaternion)
    return -quaternion if quaternion[3] < 0 else quaternion


def quaternion_to_rotation(quaternion: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion ``[x, y, z, w]`` (normalised first)."""
    x, y, z, w = np.asarray(quaternion, dtype=np.float64) / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def odometry_message(pose: np.ndarray, stamp: int, frame_id: str, child_frame_id: str) -> Any:
    """``nav_msgs/Odometry`` holding a 4x4 pose, zero twist and zero covariances."""
    types = typestore().types
    x, y, z = (float(v) for v in pose[:3, 3])
    qx, qy, qz, qw = (float(v) for v in rotation_to_quaternion(pose[:3, :3]))
    zero_vector = types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return types[ODOMETRY](
        header=_header(stamp, frame_id),
        child_frame_id=child_frame_id,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
            covariance=np.zeros(36, dtype=np.float64),
        ),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](linear=zero_vector, angular=zero_vector),
            covariance=np.zeros(36, dtype=np.float64),
        ),
    )


def odometry_to_pose(message: Any) -> np.ndarray:
    """4x4 float64 pose of an ``Odometry`` message."""
    position = message.pose.pose.position
    orientation = message.pose.pose.orientation
    pose = np.eye(4)
    pose[:3, :3] = quaternion_to_rotation(
        np.array([orientation.x, orientation.y, orientation.z, orientation.w])
    )
    pose[:3, 3] = [position.x, position.y, position.z]
    return pose
