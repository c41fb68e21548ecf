"""``vo_node``: the SGANVO stereo visual odometry node.

Threads: the executor thread runs the subscriptions, decodes and validates each message,
pairs left and right by stamp (:class:`~sganvo_ros.stereo_sync.StereoPairer`) and drops
the pair into a one-slot keep-latest mailbox; a worker thread takes the newest pair, runs
the :class:`~sganvo_ros.odometer.Odometer` and publishes. When frames arrive faster than the
network runs, older pairs are overwritten (counted as ``dropped_busy``) rather than queued,
so the output lags the camera by at most one frame. A bad message is counted under its
reason, warned about at most once per ``warn_period`` per reason, and never raises out of
a callback; a frame whose estimate is not finite is counted as failed and publishes nothing.
SIGINT and SIGTERM both stop the node cleanly, writing ``trajectory_file``.

Outputs (relative names): ``odom``, ``path``, ``depth/image``, ``depth/camera_info``,
``~/status`` (``diagnostic_msgs/DiagnosticArray``), service ``~/reset``
(``std_srvs/Trigger``), TF ``odom -> base_link`` with ``publish_tf``. Every data output
carries the stamp of the left image it came from.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib.resources
import math
import os
import re
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_topic_name import validate_topic_name
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from sganvo_ros.checkpoint import CheckpointError
from sganvo_ros.data.ros_messages import rotation_to_quaternion
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.odometer import (
    FrameFailure,
    Odometer,
    OdometerConfig,
    OdometerInputError,
    OdometryEstimate,
)
from sganvo_ros.pose_file import write_poses
from sganvo_ros.ros_conversion import (
    BASELINE_RANGE_M,
    FOCAL_LENGTH_RANGE_PX,
    FORWARD_OPTICAL_ROTATION,
    MessageError,
    array_to_image,
    camera_info_baseline,
    camera_info_intrinsics,
    camera_to_base,
    extrinsic_matrix,
    image_to_rgb,
    intrinsics_to_camera_info,
    ns_to_stamp,
    odometry_msg,
    pose_stamped_msg,
    rotate_covariance,
    stamp_to_ns,
    transform_msg,
    twist_from_motion,
)
from sganvo_ros.stereo_sync import LatestMailbox, StereoPairer
from sganvo_ros.stop_signals import StopSignals

SHIPPED_MODEL = "models/sganvo_lite.pt"  # package data of sganvo_ros
# ~/status counters: messages received, pairs formed and processed, every reason a frame or
# message is thrown away (the dropped_* and bad_* ones sum to ``dropped``) and the frames
# whose estimate was not finite (``failed_frames``).
COUNTERS = (
    "received_left",
    "received_right",
    "received_left_info",
    "received_right_info",
    "pairs",
    "processed",
    "failed_frames",
    "dropped_busy",
    "dropped_unpaired",
    "dropped_no_camera_info",
    "dropped_size_mismatch",
    "dropped_duplicate_stamp",
    "dropped_reset",
    "bad_encoding",
    "bad_buffer",
    "bad_size",
    "bad_nonfinite",
    "bad_calibration",
    "resets_stamp_backwards",
    "resets_service",
    "internal_errors",
)
_TOPICS = StereoTopics()
TOPIC_PARAMETERS = (
    "left_image_topic",
    "right_image_topic",
    "left_camera_info_topic",
    "right_camera_info_topic",
)
UNSET_INTRINSICS = [0.0, 0.0, 0.0, 0.0]  # fallback_intrinsics: wait for CameraInfo
SIGNAL_POLL_S = 0.1  # the spin loop looks for a shutdown signal this often


def _doc(text: str) -> dict[str, Any]:
    return {"metadata": {"doc": text}}


@dataclass(frozen=True)
class NodeSettings:
    """Every ROS parameter of ``vo_node`` with its default (documented in config/vo_node.yaml)."""

    checkpoint: str = field(default="", **_doc("model checkpoint; empty = the shipped model"))
    device: str = field(default="cpu", **_doc("torch device: cpu, cuda, cuda:1, ..."))
    torch_threads: int = field(
        default=0, **_doc("CPU threads for torch; 0 = all cores but one (left to ROS)")
    )
    left_image_topic: str = field(default=_TOPICS.left_image, **_doc("left rectified image"))
    right_image_topic: str = field(default=_TOPICS.right_image, **_doc("right rectified image"))
    left_camera_info_topic: str = field(default=_TOPICS.left_info, **_doc("left CameraInfo"))
    right_camera_info_topic: str = field(
        default=_TOPICS.right_info, **_doc("right CameraInfo (its P gives the baseline)")
    )
    pairing_tolerance: float = field(
        default=0.01, **_doc("max left/right stamp difference of a stereo pair, s")
    )
    qos_reliability: str = field(
        default="best_effort", **_doc("input QoS: best_effort (sensor data) or reliable")
    )
    qos_depth: int = field(default=5, **_doc("input QoS history depth"))
    odom_frame: str = field(default="odom", **_doc("odometry frame (REP-105)"))
    base_frame: str = field(default="base_link", **_doc("robot base frame (REP-105)"))
    camera_frame: str = field(
        default="", **_doc("left optical frame; empty = the left image's frame_id")
    )
    base_to_camera_translation: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], **_doc("T_base_camera translation, m")
    )
    base_to_camera_rotation: list[float] = field(
        default_factory=lambda: [
            float(v) for v in rotation_to_quaternion(FORWARD_OPTICAL_ROTATION)
        ],
        **_doc("T_base_camera rotation quaternion x, y, z, w (default: forward optical)"),
    )
    publish_tf: bool = field(default=True, **_doc("broadcast odom -> base_frame (tf2_ros)"))
    reset_every: int = field(
        default=-1, **_doc("reset the recurrent state every k frames; -1 = model window, 0 never")
    )
    refine_iterations: int = field(
        default=20, **_doc("photometric refinement iterations per level; 0 = raw network motion")
    )
    refine_levels: int = field(default=3, **_doc("pyramid levels of the motion refinement"))
    refine_finest_level: int = field(
        default=1, **_doc("last refinement level: 0 = full size, 1 = half size (faster)")
    )
    stereo_depth: bool = field(
        default=True, **_doc("correct the network's depth by stereo matching (beyond the paper)")
    )
    path_max_length: int = field(default=1000, **_doc("poses kept in path; 0 = all"))
    publish_depth: bool = field(default=True, **_doc("publish depth/image and camera_info"))
    depth_every: int = field(default=1, **_doc("publish depth for every k-th frame"))
    trajectory_file: str = field(
        default="", **_doc("KITTI-format camera trajectory written on shutdown; empty = none")
    )
    fallback_intrinsics: list[float] = field(
        default_factory=lambda: list(UNSET_INTRINSICS),
        **_doc("fx, fy, cx, cy at the image size when no CameraInfo came; all four 0 = wait"),
    )
    fallback_baseline: float = field(
        default=0.0, **_doc("stereo baseline, m, when no right CameraInfo came; 0 = wait")
    )
    step_translation_stddev: float = field(
        default=0.05, **_doc("per-frame translation std-dev, m, of the covariance")
    )
    step_rotation_stddev: float = field(
        default=0.005, **_doc("per-frame rotation std-dev, rad, of the covariance")
    )
    stereo_residual_reference: float = field(
        default=0.1, **_doc("stereo photometric residual above which covariance inflates")
    )
    status_period: float = field(default=1.0, **_doc("seconds between ~/status messages"))
    log_period: float = field(default=10.0, **_doc("seconds between status log lines"))
    warn_period: float = field(default=5.0, **_doc("min seconds between warnings per reason"))

    def __post_init__(self) -> None:
        bad = {name: want for name, (ok, want) in self._checks().items() if not ok}
        if bad:
            values = "; ".join(
                f"{name}={getattr(self, name)!r} ({want})" for name, want in bad.items()
            )
            raise ValueError(f"invalid vo_node parameter(s): {values}")

    def _checks(self) -> dict[str, tuple[bool, str]]:
        """``name: (valid, what a valid value is)`` of every parameter with a constraint."""
        return {
            "pairing_tolerance": (0 <= self.pairing_tolerance < math.inf, "finite, >= 0 s"),
            "qos_reliability": (
                self.qos_reliability in ("best_effort", "reliable"),
                "best_effort or reliable",
            ),
            "qos_depth": (self.qos_depth >= 1, ">= 1"),
            "path_max_length": (self.path_max_length >= 0, ">= 0"),
            "depth_every": (self.depth_every >= 1, ">= 1"),
            "torch_threads": (self.torch_threads >= 0, ">= 0"),
            "base_to_camera_translation": (
                _finite_numbers(self.base_to_camera_translation, 3),
                "3 finite numbers x, y, z",
            ),
            "base_to_camera_rotation": (
                _finite_numbers(self.base_to_camera_rotation, 4)
                and any(self.base_to_camera_rotation),
                "a finite quaternion x, y, z, w, not all zero",
            ),
            "fallback_intrinsics": (
                _fallback_intrinsics_valid(self.fallback_intrinsics),
                "[0, 0, 0, 0] = unset, or fx, fy in "
                f"[{FOCAL_LENGTH_RANGE_PX[0]:g}, {FOCAL_LENGTH_RANGE_PX[1]:g}] px and "
                "finite cx, cy >= 0",
            ),
            "fallback_baseline": (
                self.fallback_baseline == 0
                or BASELINE_RANGE_M[0] <= self.fallback_baseline <= BASELINE_RANGE_M[1],
                f"0 = unset, or [{BASELINE_RANGE_M[0]:g}, {BASELINE_RANGE_M[1]:g}] m",
            ),
            "status_period": (0 < self.status_period < math.inf, "finite, > 0 s"),
            "log_period": (0 < self.log_period < math.inf, "finite, > 0 s"),
            "warn_period": (0 <= self.warn_period < math.inf, "finite, >= 0 s"),
            **{
                name: (_is_topic_name(getattr(self, name)), "a valid ROS topic name")
                for name in TOPIC_PARAMETERS
            },
        }

    @property
    def fallback_k(self) -> np.ndarray | None:
        """``K`` of ``fallback_intrinsics``, or None when they are unset."""
        if self.fallback_intrinsics == UNSET_INTRINSICS:
            return None
        fx, fy, cx, cy = self.fallback_intrinsics
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NodeSettings:
        unknown = sorted(set(data) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"unknown vo_node parameters: {', '.join(unknown)}")
        return cls(**data)

    def odometer_config(self) -> OdometerConfig:
        return OdometerConfig(
            reset_every=self.reset_every,
            refine_iterations=self.refine_iterations,
            refine_levels=self.refine_levels,
            refine_finest_level=self.refine_finest_level,
            stereo_depth=self.stereo_depth,
            step_translation_stddev=self.step_translation_stddev,
            step_rotation_stddev=self.step_rotation_stddev,
            stereo_residual_reference=self.stereo_residual_reference,
        )


def _finite_numbers(values: list[float], count: int) -> bool:
    return len(values) == count and all(math.isfinite(v) for v in values)


def _fallback_intrinsics_valid(values: list[float]) -> bool:
    """Unset (all four zero), or a plausible fx, fy, cx, cy: never a silent "wait"."""
    if values == UNSET_INTRINSICS:
        return True
    if not _finite_numbers(values, 4):
        return False
    fx, fy, cx, cy = values
    low, high = FOCAL_LENGTH_RANGE_PX
    return low <= fx <= high and low <= fy <= high and cx >= 0 and cy >= 0


def _is_topic_name(name: str) -> bool:
    try:
        validate_topic_name(name)
    except InvalidTopicNameException:
        return False
    return True


def shipped_checkpoint() -> Path:
    """Path of the model shipped as package data (it may not be installed)."""
    return Path(str(importlib.resources.files("sganvo_ros") / SHIPPED_MODEL))


def resolve_checkpoint(name: str) -> Path:
    """Return the checkpoint to load; FileNotFoundError (one line saying what to do) if none."""
    path = Path(name).expanduser() if name else shipped_checkpoint()
    if not path.is_file():
        what = f"checkpoint {path}" if name else f"shipped model {path}"
        raise FileNotFoundError(f"{what} not found; pass -p checkpoint:=FILE.pt")
    return path


@dataclass
class _Frame:
    """A validated stereo pair with its calibration, ready for the worker."""

    stamp_ns: int
    left: np.ndarray
    right: np.ndarray
    intrinsics: np.ndarray
    baseline: float
    frame_id: str
    sequence: int  # stereo pairs formed before this one (minus the origin: its frame index)


class ProcessingTimes:
    """Rolling per-frame processing times (the last ``size`` frames) for mean and p95."""

    def __init__(self, size: int = 200) -> None:
        self._times: deque[float] = deque(maxlen=size)

    def add(self, seconds: float) -> None:
        self._times.append(seconds)

    def summary_ms(self) -> tuple[float, float]:
        """``(mean, p95)`` in milliseconds; NaN before the first frame."""
        if not self._times:
            return math.nan, math.nan
        values = np.asarray(self._times) * 1e3
        return float(values.mean()), float(np.percentile(values, 95))


def _typed_like(name: str, default: Any, value: Any) -> Any:
    """``value`` as the type of ``default`` (YAML ``1`` for a float is fine), else ValueError."""
    number = (int, float)
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, number) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, list):
        ok = not isinstance(value, (str, bytes, bool, int, float)) and all(
            isinstance(v, number) and not isinstance(v, bool) for v in value
        )
        value = [float(v) for v in value] if ok else value
    else:
        ok = isinstance(value, str)
    if not ok:
        kind = "list of numbers" if isinstance(default, list) else type(default).__name__
        raise ValueError(f"parameter {name} must be a {kind}, got {value!r}")
    return value


def _load_tf_broadcasters():
    """``(TransformBroadcaster, StaticTransformBroadcaster)`` or None without tf2_ros."""
    try:
        from tf2_ros import StaticTransformBroadcaster, TransformBroadcaster
    except ImportError:
        return None
    return TransformBroadcaster, StaticTransformBroadcaster


class VoNode(Node):
    """Stereo images in; odometry, path, depth and status out."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__("vo_node", **node_kwargs)
        self.settings = self._declare_settings()
        s = self.settings
        # Torch's worker threads spin between operations; on a small machine they starve the
        # executor and DDS threads and the network itself stalls (on 2 cores, 2 threads ran the
        # lite model slower than 1), so by default one core is left to ROS.
        torch.set_num_threads(s.torch_threads or max(1, (os.cpu_count() or 1) - 1))
        checkpoint = resolve_checkpoint(s.checkpoint)
        self.odometer = Odometer.from_checkpoint(checkpoint, s.device, s.odometer_config())
        self.t_base_cam = extrinsic_matrix(s.base_to_camera_translation, s.base_to_camera_rotation)
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._lock = threading.Lock()  # counters, calibration, pairing state
        self._odometer_lock = threading.Lock()  # odometer, path and trajectory
        self._pairer: StereoPairer[tuple[np.ndarray, str]] = StereoPairer(
            int(round(s.pairing_tolerance * 1e9))
        )
        self._mailbox: LatestMailbox[_Frame] = LatestMailbox()
        self._left_calibration: tuple[np.ndarray, int, int] | None = None
        self._right_baseline: float | None = None
        self._waiting: _Frame | None = None  # newest pair that waits for a CameraInfo
        self._sequence = 0  # stereo pairs formed, ever
        self._origin = 0  # the pair that is frame 0 of the current trajectory
        self._path: deque = deque(maxlen=s.path_max_length or None)
        self._trajectory: list[tuple[int, np.ndarray]] = []
        self._times = ProcessingTimes()
        self._stereo_measured: float | None = None  # of the last frame, when fusion is on
        self._last_warning: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._last_log = time.monotonic()

        self._create_interfaces()
        self._worker = threading.Thread(target=self._work, name="vo_worker", daemon=True)
        self._worker.start()
        height, width = self.odometer.network_height, self.odometer.network_width
        self.get_logger().info(
            f"loaded {checkpoint} ({width}x{height}, reset every "
            f"{self.odometer.reset_every or 'never'}) on {s.device}; "
            f"left {s.left_image_topic}, right {s.right_image_topic}"
        )

    def _create_interfaces(self) -> None:
        s = self.settings
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=s.qos_depth,
            reliability=ReliabilityPolicy.BEST_EFFORT
            if s.qos_reliability == "best_effort"
            else ReliabilityPolicy.RELIABLE,
        )
        self.create_subscription(Image, s.left_image_topic, self._on_left, qos)
        self.create_subscription(Image, s.right_image_topic, self._on_right, qos)
        self.create_subscription(CameraInfo, s.left_camera_info_topic, self._on_left_info, qos)
        self.create_subscription(CameraInfo, s.right_camera_info_topic, self._on_right_info, qos)
        self._odom_pub = self.create_publisher(Odometry, "odom", 10)
        self._path_pub = self.create_publisher(PathMsg, "path", 10)
        self._depth_pub = self.create_publisher(Image, "depth/image", 10)
        self._depth_info_pub = self.create_publisher(CameraInfo, "depth/camera_info", 10)
        self._status_pub = self.create_publisher(DiagnosticArray, "~/status", 10)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(s.status_period, self._publish_status)
        self._tf = None
        self._static_tf = None
        self._static_sent = False
        if s.publish_tf:
            broadcasters = _load_tf_broadcasters()
            if broadcasters is None:
                self.get_logger().warning(
                    "publish_tf is set but tf2_ros cannot be imported: no TF is broadcast"
                )
            else:
                self._tf = broadcasters[0](self)
                self._static_tf = broadcasters[1](self)

    # ---- parameters ---------------------------------------------------------------------

    def _declare_settings(self) -> NodeSettings:
        """Declare every parameter (typed by its default) and check the values."""
        values = {}
        for f in fields(NodeSettings):
            default = (
                f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
            )
            descriptor = ParameterDescriptor(
                description=f.metadata["doc"], read_only=True, dynamic_typing=True
            )
            value = self.declare_parameter(f.name, default, descriptor).value
            values[f.name] = _typed_like(f.name, default, value)
        self._warn_unknown_parameters()
        return NodeSettings.from_dict(values)

    def _warn_unknown_parameters(self) -> None:
        """Warn about each given parameter nobody declared: a misspelt name is otherwise lost.

        rclpy keeps this node's ``--params-file`` and ``-p`` values in the Node's
        ``_parameter_overrides`` (there is no public accessor); rclpy's own parameters, such
        as ``use_sim_time``, are declared by now, so what is undeclared is unknown.
        """
        known = [f.name for f in fields(NodeSettings)]
        for name in sorted(self._parameter_overrides):
            if self.has_parameter(name):
                continue
            close = difflib.get_close_matches(name, known, n=1)
            hint = f"; did you mean {close[0]}?" if close else ""
            self.get_logger().warning(f"unknown parameter {name} is ignored{hint}")

    # ---- subscriptions (executor thread) ----------------------------------------------

    def _on_left(self, msg: Image) -> None:
        self._guarded(self._take_image, msg, "left")

    def _on_right(self, msg: Image) -> None:
        self._guarded(self._take_image, msg, "right")

    def _on_left_info(self, msg: CameraInfo) -> None:
        self._guarded(self._take_info, msg, "left")

    def _on_right_info(self, msg: CameraInfo) -> None:
        self._guarded(self._take_info, msg, "right")

    def _guarded(self, handler, msg, side: str) -> None:
        """Run a callback body; nothing it raises may reach the executor."""
        try:
            handler(msg, side)
        except MessageError as err:
            self._reject(f"bad_{err.reason}", str(err))
        except Exception as err:  # noqa: BLE001 - a callback must never take the node down
            self._reject("internal_errors", f"{type(err).__name__}: {err}")

    def _take_image(self, msg: Image, side: str) -> None:
        topic = (
            self.settings.left_image_topic if side == "left" else self.settings.right_image_topic
        )
        with self._lock:
            self.counters[f"received_{side}"] += 1
        pixels = image_to_rgb(msg, topic)
        stamp_ns = stamp_to_ns(msg.header.stamp)
        with self._lock:
            add = self._pairer.add_left if side == "left" else self._pairer.add_right
            unpaired_before = self._pairer.unpaired
            pair = add(stamp_ns, (pixels, msg.header.frame_id))
            lost = self._pairer.unpaired - unpaired_before
            self.counters["dropped_unpaired"] += lost
        if lost:
            self._reject(
                "dropped_unpaired",
                f"image without a partner within {self.settings.pairing_tolerance} s dropped "
                f"(are {self.settings.left_image_topic} and {self.settings.right_image_topic} "
                "both published, with matching stamps?)",
                count=False,
            )
        if pair is None:
            return
        (left, frame_id), (right, _) = pair.left, pair.right
        if left.shape != right.shape:
            self._reject(
                "dropped_size_mismatch",
                f"left image {left.shape[1]}x{left.shape[0]} and right image "
                f"{right.shape[1]}x{right.shape[0]} differ in size; pair dropped",
            )
            return
        with self._lock:
            self.counters["pairs"] += 1
            self._sequence += 1
            sequence = self._sequence - 1
        frame = _Frame(pair.stamp_ns, left, right, np.zeros((3, 3)), 0.0, frame_id, sequence)
        self._dispatch(frame)

    def _take_info(self, msg: CameraInfo, side: str) -> None:
        s = self.settings
        topic = s.left_camera_info_topic if side == "left" else s.right_camera_info_topic
        with self._lock:
            self.counters[f"received_{side}_info"] += 1
        if side == "left":
            calibration = (camera_info_intrinsics(msg, topic), int(msg.width), int(msg.height))
            with self._lock:
                self._left_calibration = calibration
        else:
            camera_info_intrinsics(msg, topic)
            baseline = camera_info_baseline(msg, topic)
            with self._lock:
                self._right_baseline = baseline
        with self._lock:
            waiting, self._waiting = self._waiting, None
        if waiting is not None:
            self._dispatch(waiting)

    def _calibration_for(self, frame: _Frame) -> tuple[np.ndarray, float] | None:
        """``(K, baseline)`` for a frame from CameraInfo or the fallback parameters."""
        s = self.settings
        height, width = frame.left.shape[:2]
        with self._lock:
            left, baseline = self._left_calibration, self._right_baseline
        if left is not None:
            k, info_width, info_height = left
            if (info_width, info_height) != (width, height):
                raise MessageError(
                    "calibration",
                    f"{s.left_camera_info_topic}: CameraInfo is {info_width}x{info_height} "
                    f"but the image is {width}x{height}",
                )
        elif s.fallback_k is not None:
            k = s.fallback_k
        else:
            return None
        if baseline is None and s.fallback_baseline > 0:
            baseline = s.fallback_baseline
        return None if baseline is None else (k, baseline)

    def _dispatch(self, frame: _Frame) -> None:
        """Hand a pair to the worker, or park it until its calibration arrives."""
        try:
            calibration = self._calibration_for(frame)
        except MessageError as err:
            self._reject(f"bad_{err.reason}", str(err))
            return
        if calibration is None:
            with self._lock:
                replaced = self._waiting is not None
                self._waiting = frame
            if replaced:
                self._reject(
                    "dropped_no_camera_info",
                    f"waiting for CameraInfo on {self.settings.left_camera_info_topic} and "
                    f"{self.settings.right_camera_info_topic} (or set fallback_intrinsics "
                    "and fallback_baseline)",
                )
            return
        frame.intrinsics, frame.baseline = calibration
        if self._mailbox.put(frame):
            with self._lock:
                self.counters["dropped_busy"] += 1

    # ---- worker thread ------------------------------------------------------------------

    def _work(self) -> None:
        while not self._mailbox.closed:
            frame = self._mailbox.get(timeout=0.2)
            if frame is None:
                continue
            try:
                self._process(frame)
            except Exception as err:  # noqa: BLE001 - keep the worker alive
                if not self.context.ok():
                    return  # shutting down: publishers are gone
                self._reject("internal_errors", f"{type(err).__name__}: {err}")

    def _process(self, frame: _Frame) -> None:
        start = time.perf_counter()
        with self._odometer_lock:
            with self._lock:
                before_reset = frame.sequence < self._origin
                if before_reset:
                    self.counters["dropped_reset"] += 1
            if before_reset:
                return  # formed before a reset: it belongs to no trajectory
            last = self.odometer.last_stamp_ns
            if last is not None and frame.stamp_ns == last:
                self._reject("dropped_duplicate_stamp", f"second frame at stamp {last} ns")
                return
            if last is not None and frame.stamp_ns < last:
                self.get_logger().warning(
                    f"stamp went back from {last} to {frame.stamp_ns} ns (bag loop?): "
                    "resetting odometry"
                )
                self._reset_odometry("resets_stamp_backwards", origin=frame.sequence)
            try:
                estimate = self.odometer.step(
                    frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
                )
            except OdometerInputError as err:
                self._reject("bad_calibration", str(err))
                return
            except FrameFailure as err:
                self._reject("failed_frames", str(err))
                return
            self._publish(frame, estimate)
        self._times.add(time.perf_counter() - start)
        with self._lock:
            self.counters["processed"] += 1
            self._stereo_measured = estimate.stereo_measured

    def _publish(self, frame: _Frame, estimate: OdometryEstimate) -> None:
        s = self.settings
        stamp = ns_to_stamp(frame.stamp_ns)
        camera_frame = s.camera_frame or frame.frame_id or "camera_optical_frame"
        odom_header = Header(stamp=stamp, frame_id=s.odom_frame)
        t_odom_base = camera_to_base(estimate.t_odom_cam, self.t_base_cam)
        r_base_cam = self.t_base_cam[:3, :3]
        step_base = camera_to_base(estimate.t_prev_cur, self.t_base_cam)
        linear, angular = twist_from_motion(step_base, estimate.dt_s)
        dt2 = (estimate.dt_s or 1.0) ** 2
        self._odom_pub.publish(
            odometry_msg(
                odom_header,
                s.base_frame,
                t_odom_base,
                rotate_covariance(estimate.pose_covariance, r_base_cam),
                linear,
                angular,
                rotate_covariance(estimate.step_covariance, r_base_cam) / dt2,
            )
        )
        self._path.append(pose_stamped_msg(odom_header, t_odom_base))
        self._path_pub.publish(PathMsg(header=odom_header, poses=list(self._path)))
        self._trajectory.append((frame.sequence - self._origin, estimate.t_odom_cam))
        if s.publish_depth and estimate.index % s.depth_every == 0:
            depth_header = Header(stamp=stamp, frame_id=camera_frame)
            self._depth_pub.publish(array_to_image(estimate.depth, "32FC1", depth_header))
            height, width = estimate.depth.shape
            self._depth_info_pub.publish(
                intrinsics_to_camera_info(estimate.intrinsics, width, height, depth_header)
            )
        if self._tf is not None:
            self._tf.sendTransform(transform_msg(odom_header, s.base_frame, t_odom_base))
            if not self._static_sent:
                static_header = Header(stamp=stamp, frame_id=s.base_frame)
                self._static_tf.sendTransform(
                    transform_msg(static_header, camera_frame, self.t_base_cam)
                )
                self._static_sent = True

    def _reset_odometry(self, counter: str, origin: int | None = None) -> None:
        """Start a new trajectory at pair ``origin``, default the next one (odometer lock held)."""
        self.odometer.reset()
        self._path.clear()
        self._trajectory.clear()
        with self._lock:
            self.counters[counter] += 1
            self._origin = self._sequence if origin is None else origin

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        # A pair still waiting (mailbox or CameraInfo) is dropped by _process as dropped_reset.
        with self._odometer_lock:
            self._reset_odometry("resets_service")
        self.get_logger().info("odometry reset by service call")
        response.success = True
        response.message = "odometry reset: state, pose and path cleared"
        return response

    # ---- status ---------------------------------------------------------------------------

    def _reject(self, counter: str, text: str, count: bool = True) -> None:
        """Count a dropped or bad message and warn, at most once per warn_period per kind."""
        now = time.monotonic()
        with self._lock:
            if count:
                self.counters[counter] += 1
            last = self._last_warning.get(counter)
            if last is not None and now - last < self.settings.warn_period:
                self._suppressed[counter] = self._suppressed.get(counter, 0) + 1
                return
            self._last_warning[counter] = now
            suppressed = self._suppressed.pop(counter, 0)
        more = f" ({suppressed} more since the last warning)" if suppressed else ""
        self.get_logger().warning(f"{counter}: {text}{more}")

    def status(self) -> dict[str, float]:
        """Return what ``~/status`` publishes.

        The counters, the processing time mean and p95 (ms) and, with stereo depth fusion,
        the fraction of the last frame's pixels that stereo matching measured.
        """
        mean_ms, p95_ms = self._times.summary_ms()
        with self._lock:
            values: dict[str, float] = dict(self.counters)
            if self._stereo_measured is not None:
                values["stereo_measured_fraction"] = self._stereo_measured
        values["dropped"] = sum(v for k, v in values.items() if k.startswith(("dropped", "bad")))
        values["processing_ms_mean"] = mean_ms
        values["processing_ms_p95"] = p95_ms
        return values

    def _publish_status(self) -> None:
        values = self.status()
        troubled = values["internal_errors"] or values["failed_frames"]
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if troubled else DiagnosticStatus.OK,
            name=f"{self.get_fully_qualified_name()}: visual odometry",
            message=(
                f"{values['processed']} frames processed, {values['dropped']} dropped, "
                f"{values['failed_frames']} failed"
            ),
            hardware_id=self.settings.device,
            values=[
                KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
                for k, v in values.items()
            ],
        )
        self._status_pub.publish(
            DiagnosticArray(header=Header(stamp=self.get_clock().now().to_msg()), status=[status])
        )
        now = time.monotonic()
        if now - self._last_log >= self.settings.log_period:
            self._last_log = now
            self.get_logger().info(
                f"processed {values['processed']}, received pairs {values['pairs']}, dropped "
                f"{values['dropped']}; processing mean {values['processing_ms_mean']:.1f} ms, "
                f"p95 {values['processing_ms_p95']:.1f} ms"
            )

    # ---- shutdown -------------------------------------------------------------------------

    def write_trajectory(self) -> Path | None:
        """Write the camera trajectory in KITTI form (indexed when frames are missing)."""
        if not self.settings.trajectory_file:
            return None
        with self._odometer_lock:
            trajectory = list(self._trajectory)
        path = Path(self.settings.trajectory_file).expanduser()
        if not trajectory:
            self.get_logger().warning(f"no frames processed; {path} not written")
            return None
        frames = np.array([index for index, _ in trajectory])
        poses = np.stack([pose for _, pose in trajectory])
        contiguous = np.array_equal(frames, np.arange(len(frames)))
        write_poses(path, poses, None if contiguous else frames)
        self.get_logger().info(f"wrote {len(poses)} poses to {path}")
        return path

    def close(self) -> None:
        """Stop the worker and write the trajectory; call before destroy_node."""
        self._mailbox.close()
        self._worker.join(timeout=10.0)
        self.write_trajectory()


def _announce_shutdown(received: signal.Signals) -> None:
    rclpy.logging.get_logger("vo_node").info(
        f"{received.name} received: shutting down (send it again to stop at once)"
    )


def _spin_until_signal(
    executor: SingleThreadedExecutor, context: rclpy.Context, signals: StopSignals
) -> None:
    """Spin in SIGNAL_POLL_S slices: a Python signal handler runs only once the wait returns.

    The node runs in its own Context, for which rclpy installs no handler: without
    :class:`StopSignals` SIGTERM would kill it before the trajectory is written.
    """
    while not signals.requested and context.ok():
        try:
            executor.spin_once(timeout_sec=SIGNAL_POLL_S)
        except ExternalShutdownException:
            return


def _start_up_error(text: str) -> int:
    """Print the one ``error:`` line of a start-up failure; the exit status 2."""
    print(f"error: {text}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run ``vo_node`` until SIGINT or SIGTERM; 2, with one ``error:`` line, at a bad start."""
    args = sys.argv if argv is None else ["vo_node", *argv]
    context = rclpy.Context()
    try:
        rclpy.init(args=args, context=context)
    except RuntimeError as err:  # rclpy's RCLError: ROS arguments it cannot parse
        return _start_up_error(re.sub(r", at \S+:\d+", "", str(err)))
    node = None
    with StopSignals(_announce_shutdown) as signals:
        try:
            try:
                node = VoNode(context=context)
            except (FileNotFoundError, CheckpointError, ValueError) as err:
                return _start_up_error(str(err))
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            _spin_until_signal(executor, context, signals)
            return 0
        finally:
            if node is not None:
                node.close()
                node.destroy_node()
            rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
