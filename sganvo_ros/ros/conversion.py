"""ROS messages <-> numpy, with the validation that keeps bad input out of the network.

Every problem with an incoming message raises :class:`MessageError` whose ``reason`` is a
short counter key (``encoding``, ``buffer``, ``size``, ``nonfinite``, ``calibration``) and
whose text names the topic and the sizes involved; the node counts and throttles these, so
a malformed message costs one dropped frame and never an exception out of a callback.
The pose helpers place the optical camera in the robot frames of REP-105/REP-103.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped, Transform, TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header

from sganvo_ros.data.kitti import baseline_from_projection
from sganvo_ros.data.ros_messages import quaternion_to_rotation, rotation_to_quaternion

# encoding -> (channels, numpy dtype) of the encodings this node reads and writes
ENCODINGS: dict[str, tuple[int, np.dtype]] = {
    "rgb8": (3, np.dtype(np.uint8)),
    "bgr8": (3, np.dtype(np.uint8)),
    "mono8": (1, np.dtype(np.uint8)),
    "rgba8": (4, np.dtype(np.uint8)),
    "bgra8": (4, np.dtype(np.uint8)),
    "32FC1": (1, np.dtype(np.float32)),
}
COLOUR_ENCODINGS = ("rgb8", "bgr8", "mono8", "rgba8", "bgra8")
# Optical camera (x right, y down, z forward) looking along a REP-103 base's x axis.
FORWARD_OPTICAL_ROTATION = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
# What a calibration may say, wider than any real camera yet far inside float32's range.
FOCAL_LENGTH_RANGE_PX = (1e-3, 1e6)
BASELINE_RANGE_M = (1e-3, 100.0)


class MessageError(ValueError):
    """A message that cannot be used; ``reason`` is the counter it is tallied under."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def image_to_array(msg: Image, topic: str = "image") -> np.ndarray:
    """Decode an image into ``[H, W, C]`` (``[H, W]`` for one channel), validated.

    Row padding (``step`` above ``width * pixel size``) is honoured; the result is a copy,
    so it outlives the message.
    """
    encoding = msg.encoding
    if encoding not in ENCODINGS:
        raise MessageError(
            "encoding",
            f"{topic}: unsupported encoding {encoding!r} (supported: {', '.join(ENCODINGS)})",
        )
    channels, dtype = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height == 0 or width == 0:
        raise MessageError("size", f"{topic}: zero-size image {width}x{height}")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise MessageError(
            "buffer",
            f"{topic}: step {step} is shorter than a {width}-pixel {encoding} row "
            f"({row_bytes} bytes)",
        )
    data = memoryview(msg.data).cast("B")
    if len(data) < step * height:
        raise MessageError(
            "buffer",
            f"{topic}: {width}x{height} {encoding} image with step {step} needs "
            f"{step * height} bytes, got {len(data)}",
        )
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, :row_bytes].copy().view(dtype.newbyteorder(">" if msg.is_bigendian else "<"))
    pixels = pixels.astype(dtype, copy=False)
    if dtype.kind == "f" and not np.isfinite(pixels).all():
        raise MessageError("nonfinite", f"{topic}: NaN or inf in a {encoding} image")
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape)


def image_to_rgb(msg: Image, topic: str = "image") -> np.ndarray:
    """Decode a colour or mono image into ``[H, W, 3]`` uint8 RGB, the network's input."""
    pixels = image_to_array(msg, topic)
    encoding = msg.encoding
    if encoding not in COLOUR_ENCODINGS:
        raise MessageError(
            "encoding",
            f"{topic}: {encoding} is not a camera image "
            f"(visual odometry reads {', '.join(COLOUR_ENCODINGS)})",
        )
    if encoding == "mono8":
        return np.repeat(pixels[:, :, None], 3, axis=2)
    if encoding.startswith("bgr"):
        return np.ascontiguousarray(pixels[:, :, 2::-1])
    return np.ascontiguousarray(pixels[:, :, :3])


def array_to_image(array: np.ndarray, encoding: str, header: Header) -> Image:
    """Encode ``[H, W(, C)]`` pixels as an Image in ``encoding`` (little-endian, no padding)."""
    if encoding not in ENCODINGS:
        raise MessageError("encoding", f"cannot write encoding {encoding!r}")
    channels, dtype = ENCODINGS[encoding]
    array = np.ascontiguousarray(array, dtype=dtype.newbyteorder("<"))
    expected = 2 if channels == 1 else 3
    if array.ndim != expected or (channels > 1 and array.shape[2] != channels):
        raise MessageError(
            "size", f"{encoding} needs {channels} channel(s), got array shape {array.shape}"
        )
    height, width = array.shape[:2]
    msg = Image(header=header, height=height, width=width, encoding=encoding, is_bigendian=0)
    msg.step = width * channels * dtype.itemsize
    msg.data = array.tobytes()
    return msg


def camera_info_intrinsics(msg: CameraInfo, topic: str = "camera_info") -> np.ndarray:
    """Return the 3x3 ``K`` of a CameraInfo, checked to be a plausible pinhole camera.

    Finite in float64 is not enough: the network runs in float32, where an fx of 1e300 is
    inf, so the focal lengths must lie in :data:`FOCAL_LENGTH_RANGE_PX` and the principal
    point inside the image.
    """
    k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    width, height = int(msg.width), int(msg.height)
    if width == 0 or height == 0:
        raise MessageError("calibration", f"{topic}: zero image size {width}x{height}")
    fx, skew, cx, fy, cy = k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]
    low, high = FOCAL_LENGTH_RANGE_PX
    pinhole = np.array_equal(k[2], [0.0, 0.0, 1.0]) and k[1, 0] == 0.0
    if not (pinhole and low <= fx <= high and low <= fy <= high and abs(skew) <= high):
        raise MessageError(
            "calibration",
            f"{topic}: invalid K {k.tolist()}: want fx, fy in [{low:g}, {high:g}] px, "
            f"|skew| <= {high:g} and [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]",
        )
    if not (0.0 <= cx <= width and 0.0 <= cy <= height):
        raise MessageError(
            "calibration",
            f"{topic}: principal point K ({cx}, {cy}) lies outside the {width}x{height} image",
        )
    return k


def camera_info_baseline(msg: CameraInfo, topic: str = "camera_info") -> float:
    """Stereo baseline in metres from a right CameraInfo: ``P[0,3] = -fx * b``.

    Checked to lie in :data:`BASELINE_RANGE_M`, which also keeps ``P`` finite in float32.
    """
    p = np.asarray(msg.p, dtype=np.float64).reshape(3, 4)
    fx, tx = p[0, 0], p[0, 3]
    low, high = FOCAL_LENGTH_RANGE_PX
    if not low <= fx <= high:
        raise MessageError(
            "calibration", f"{topic}: P[0,0]={fx} is no focal length (want [{low:g}, {high:g}] px)"
        )
    if not tx < 0:
        raise MessageError(
            "calibration",
            f"{topic}: P[0,3]={tx} carries no right-camera baseline (expected -fx * b < 0)",
        )
    baseline = baseline_from_projection(p)
    low, high = BASELINE_RANGE_M
    if not low <= baseline <= high:
        raise MessageError(
            "calibration",
            f"{topic}: P[0,3]={tx} gives a baseline of {baseline:g} m "
            f"(want [{low:g}, {high:g}] m)",
        )
    return baseline


def intrinsics_to_camera_info(
    intrinsics: np.ndarray, width: int, height: int, header: Header
) -> CameraInfo:
    """Build a rectified, distortion-free CameraInfo for a ``width x height`` image (REP-118)."""
    k = np.asarray(intrinsics, dtype=np.float64)
    p = np.zeros((3, 4))
    p[:, :3] = k
    return CameraInfo(
        header=header,
        width=int(width),
        height=int(height),
        distortion_model="plumb_bob",
        d=[0.0] * 5,
        k=k.reshape(-1).tolist(),
        r=np.eye(3).reshape(-1).tolist(),
        p=p.reshape(-1).tolist(),
    )


def extrinsic_matrix(translation: Sequence[float], quaternion: Sequence[float]) -> np.ndarray:
    """``T_base_cam`` from a translation ``[x, y, z]`` and a quaternion ``[x, y, z, w]``."""
    t = np.asarray(translation, dtype=np.float64)
    if t.shape != (3,) or not np.isfinite(t).all():
        raise ValueError(f"translation must be 3 finite numbers: {list(translation)}")
    q = np.asarray(quaternion, dtype=np.float64)
    if q.shape != (4,) or not np.isfinite(q).all() or np.linalg.norm(q) < 1e-9:
        raise ValueError(f"rotation must be a quaternion x, y, z, w, not all zero: {list(q)}")
    transform = np.eye(4)
    transform[:3, :3] = quaternion_to_rotation(q)
    transform[:3, 3] = t
    return transform


def camera_to_base(t_odom_cam: np.ndarray, t_base_cam: np.ndarray) -> np.ndarray:
    """Move a camera trajectory to the base frame, keeping the first base pose as the origin.

    ``T_odom_base = T_base_cam T_cam0_cam T_cam_base``: the odometry frame is the base
    frame at the first image, as REP-105 asks of ``odom``.
    """
    return t_base_cam @ t_odom_cam @ np.linalg.inv(t_base_cam)


def matrix_to_pose(transform: np.ndarray) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in transform[:3, 3])
    x, y, z, w = (float(v) for v in rotation_to_quaternion(transform[:3, :3]))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = x, y, z, w
    return pose


def pose_to_matrix(pose: Pose) -> np.ndarray:
    """Inverse of :func:`matrix_to_pose` (used by recorders and tests)."""
    q = pose.orientation
    transform = np.eye(4)
    transform[:3, :3] = quaternion_to_rotation(np.array([q.x, q.y, q.z, q.w]))
    transform[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    return transform


def odometry_msg(
    header: Header,
    child_frame: str,
    t_odom_base: np.ndarray,
    pose_covariance: np.ndarray,
    linear_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    twist_covariance: np.ndarray,
) -> Odometry:
    """``nav_msgs/Odometry``: pose in ``header.frame_id``, twist in ``child_frame``."""
    msg = Odometry(header=header, child_frame_id=child_frame)
    msg.pose.pose = matrix_to_pose(t_odom_base)
    msg.pose.covariance = np.asarray(pose_covariance, dtype=np.float64).reshape(-1)
    twist = msg.twist.twist
    twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in linear_velocity)
    twist.angular.x, twist.angular.y, twist.angular.z = (float(v) for v in angular_velocity)
    msg.twist.covariance = np.asarray(twist_covariance, dtype=np.float64).reshape(-1)
    return msg


def pose_stamped_msg(header: Header, transform: np.ndarray) -> PoseStamped:
    return PoseStamped(header=header, pose=matrix_to_pose(transform))


def transform_msg(header: Header, child_frame: str, transform: np.ndarray) -> TransformStamped:
    msg = TransformStamped(header=header, child_frame_id=child_frame)
    t = msg.transform.translation
    t.x, t.y, t.z = (float(v) for v in transform[:3, 3])
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in rotation_to_quaternion(transform[:3, :3]))
    return msg


def transform_to_matrix(transform: Transform) -> np.ndarray:
    """Inverse of :func:`transform_msg`'s transform: a TF lookup as a 4x4 ``T_parent_child``."""
    t, r = transform.translation, transform.rotation
    return extrinsic_matrix([t.x, t.y, t.z], [r.x, r.y, r.z, r.w])


def rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (angles below pi; frame-to-frame motion)."""
    r = np.asarray(rotation, dtype=np.float64)
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    sin = np.linalg.norm(axis)
    cos = (np.trace(r) - 1.0) / 2.0
    angle = math.atan2(sin, cos)
    return axis * (angle / sin) if sin > 1e-12 else axis


def twist_from_motion(motion: np.ndarray, dt_s: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Linear and angular velocity of a frame-to-frame motion ``T_prev_cur`` over ``dt_s``.

    Both are in the moving frame's axes (the Odometry twist's ``child_frame_id``); zero for
    the first frame, which has no ``dt``.
    """
    if not dt_s:
        return np.zeros(3), np.zeros(3)
    return motion[:3, 3] / dt_s, rotation_vector(motion[:3, :3]) / dt_s
