"""``vo_node``'s parameters: one frozen dataclass, each field a parameter with its doc.

The node declares a ROS parameter per field (typed by its default), so ``--params-file``
and ``-p`` reach it; the dataclass checks every value at once and names the bad ones, so a
bad start is one clear line.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.exceptions import InvalidTopicNameException
from rclpy.validate_topic_name import validate_topic_name

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data.ros_messages import rotation_to_quaternion
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.ros.conversion import (
    BASELINE_RANGE_M,
    FOCAL_LENGTH_RANGE_PX,
    FORWARD_OPTICAL_ROTATION,
)
from sganvo_ros.vo.odometer import OdometerConfig

_TOPICS = StereoTopics()
TOPIC_PARAMETERS = (
    "left_image_topic",
    "right_image_topic",
    "left_camera_info_topic",
    "right_camera_info_topic",
)
UNSET_INTRINSICS = [0.0, 0.0, 0.0, 0.0]  # fallback_intrinsics: wait for CameraInfo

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


def resolve_checkpoint(name: str) -> Path:
    """Return the checkpoint to load; FileNotFoundError (one line saying what to do) if none."""
    path = Path(name).expanduser() if name else shipped_checkpoint()
    if not path.is_file():
        what = f"checkpoint {path}" if name else f"shipped model {path}"
        raise FileNotFoundError(f"{what} not found; pass -p checkpoint:=FILE.pt")
    return path


def typed_like(name: str, default: Any, value: Any) -> Any:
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
