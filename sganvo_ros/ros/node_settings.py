"""``vo_node``'s parameters: one frozen dataclass, each field a parameter with its doc.

The node declares a ROS parameter per field (typed by its default), so ``--params-file``
and ``-p`` reach it; the dataclass checks every value at once and names the bad ones, so a
bad start is one clear line. A field's ``bounds`` become its descriptor's range, and a
``live`` one (a tunable) can be set at run time, through the same checks.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import Field, dataclass, field, fields
from typing import Any

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidTopicNameException
from rclpy.validate_topic_name import validate_topic_name

from sganvo_ros.data.ros_messages import rotation_to_quaternion
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.ros.conversion import (
    BASELINE_RANGE_M,
    FOCAL_LENGTH_RANGE_PX,
    FORWARD_OPTICAL_ROTATION,
)
from sganvo_ros.vo.covariance_gain import GAP_THRESHOLD
from sganvo_ros.vo.network_input import INPUT_FITS
from sganvo_ros.vo.network_precision import NETWORK_PRECISIONS
from sganvo_ros.vo.odometer import (
    ALIGNMENT_DIRECTIONS,
    ALIGNMENT_MATCHER_CHOICES,
    COVARIANCE_GAIN_REFERENCE,
    SUBPIXEL_SLOPES,
    OdometerConfig,
)
from sganvo_ros.vo.stereo_depth import AUTO_MATCHER, MATCHER_CHOICES

TOPIC_PARAMETERS = (
    "left_image_topic",
    "right_image_topic",
    "left_camera_info_topic",
    "right_camera_info_topic",
)
UNSET_INTRINSICS = [0.0, 0.0, 0.0, 0.0]  # fallback_intrinsics: wait for CameraInfo

INT_MAX = 2**63 - 1  # "no upper bound" of an IntegerRange
FLOAT_MAX = sys.float_info.max  # "no upper bound" of a FloatingPointRange (inf is out)


def _doc(
    text: str, bounds: tuple[float, float] | None = None, live: bool = False
) -> dict[str, Any]:
    """Field metadata: the doc, the inclusive ``bounds`` of a number, settable at run time."""
    return {"metadata": {"doc": text, "bounds": bounds, "live": live}}


@dataclass(frozen=True)
class NodeSettings:
    """Every ROS parameter of ``vo_node`` with its default (documented in config/vo_node.yaml)."""

    checkpoint: str = field(
        default="", **_doc("model checkpoint, or a shipped model: empty or lite, or robot")
    )
    device: str = field(default="cpu", **_doc("torch device: cpu, cuda, cuda:1, ..."))
    network_precision: str = field(
        default="auto",
        **_doc("the network's arithmetic: float32, bfloat16, or auto (bfloat16 on a CPU with it)"),
    )
    torch_threads: int = field(
        default=0,
        **_doc("CPU threads for torch and OpenCV; 0 = all cores but one (left to ROS)", (0, 1024)),
    )
    left_image_topic: str = field(default="left/image_rect", **_doc("left rectified image"))
    right_image_topic: str = field(default="right/image_rect", **_doc("right rectified image"))
    left_camera_info_topic: str = field(default="left/camera_info", **_doc("left CameraInfo"))
    right_camera_info_topic: str = field(
        default="right/camera_info", **_doc("right CameraInfo (its P gives the baseline)")
    )
    pairing_tolerance: float = field(
        default=0.01,
        **_doc("max left/right stamp difference of a stereo pair, s", (0.0, 1.0), live=True),
    )
    waiting_pairs: int = field(
        default=2,
        **_doc(
            "stereo pairs that may wait for the odometer; a full mailbox drops the oldest "
            "(dropped_busy). 1 = only the newest: the least latency, a loss per slow frame",
            (1, 100),
        ),
    )
    pipelined_network: bool = field(
        default=True,
        **_doc(
            "run the network of the next pair in a thread of its own while this one is "
            "aligned, and each pair's stereo matching beside its network: on two cores a "
            "faster camera is kept up with, for the same trajectory"
        ),
    )
    qos_reliability: str = field(
        default="best_effort", **_doc("input QoS: best_effort (sensor data) or reliable")
    )
    qos_depth: int = field(default=5, **_doc("input QoS history depth", (1, 1000)))
    odom_frame: str = field(default="odom", **_doc("odometry frame (REP-105)"))
    base_frame: str = field(default="base_link", **_doc("robot base frame (REP-105)"))
    camera_frame: str = field(
        default="", **_doc("left optical frame; empty = the left image's frame_id")
    )
    base_to_camera_translation: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0],
        **_doc("T_base_camera translation, m, when TF has no base -> camera"),
    )
    base_to_camera_rotation: list[float] = field(
        default_factory=lambda: [
            float(v) for v in rotation_to_quaternion(FORWARD_OPTICAL_ROTATION)
        ],
        **_doc("T_base_camera rotation quaternion x, y, z, w (default: forward optical)"),
    )
    publish_tf: bool = field(default=True, **_doc("broadcast odom -> base_frame (tf2_ros)"))
    publish_camera_tf: bool = field(
        default=False,
        **_doc("broadcast base -> camera from base_to_camera_* (static); off: look it up in TF"),
    )
    camera_tf_timeout: float = field(
        default=0.2, **_doc("s to wait for base -> camera in TF at the first frame", (0.0, 10.0))
    )
    reset_every: int = field(
        default=-1,
        **_doc(
            "reset the recurrent state every k frames; -1 = model window, 0 never", (-1, INT_MAX)
        ),
    )
    refine_iterations: int = field(
        default=20,
        **_doc(
            "photometric refinement iterations per level; 0 = raw network motion",
            (0, 1000),
            live=True,
        ),
    )
    refine_levels: int = field(
        default=3, **_doc("pyramid levels of the motion refinement", (1, 8), live=True)
    )
    refine_finest_level: int = field(
        default=0,
        **_doc(
            "last refinement level: 0 = full size, 1 = half size (faster)", (0, 7), live=True
        ),
    )
    refine_full_size_iterations: int = field(
        default=2,
        **_doc(
            "refinement iterations at full size after the coarser levels; -1 = as the others",
            (-1, 1000),
            live=True,
        ),
    )
    stereo_depth: bool = field(
        default=True,
        **_doc("correct the network's depth by stereo matching (beyond the paper)", live=True),
    )
    stereo_matcher: str = field(
        default=AUTO_MATCHER,
        **_doc("stereo matcher: auto (by fx * baseline), block or semi-global", live=True),
    )
    alignment_matcher: str = field(
        default=AUTO_MATCHER,
        **_doc(
            "the alignment's matcher: auto (block, or the depth image's for a camera narrower "
            "than the network), block, semi-global or same (the depth image's); block drifts "
            "less through a narrow pair, semi-global keeps the depth image",
            live=True,
        ),
    )
    stereo_subpixel_iterations: int = field(
        default=1,
        **_doc(
            "Gauss-Newton steps refining each stereo match below a pixel; 0 = the matcher's own",
            (0, 10),
            live=True,
        ),
    )
    stereo_subpixel_slope: str = field(
        default="auto",
        **_doc(
            "let that sub-pixel fit's disparity change down its window, as on a floor: "
            "always, never, or auto (on a narrow pair)",
            live=True,
        ),
    )
    stereo_prior_noise: float = field(
        default=0.15,
        **_doc(
            "the scaled network's disparity noise (a fraction) each stereo match is averaged "
            "against in the depth image; 0 = the matches as measured",
            (0.0, 10.0),
            live=True,
        ),
    )
    ground_floor: bool = field(
        default=True,
        **_doc(
            "hold the depth image at or before the ground fitted to the matches, where the "
            "match cannot be trusted (unmatched or textureless)",
            live=True,
        ),
    )
    ground_floor_texture: float = field(
        default=2.0,
        **_doc(
            "rms horizontal gradient (grey levels a px) under which a match does not count "
            "against the ground floor; 0 = unmatched pixels only",
            (0.0, 255.0),
            live=True,
        ),
    )
    ground_floor_alignment: bool = field(
        default=True,
        **_doc(
            "hold the alignment's untrusted semi-global matches at the ground floor too "
            "(with ground_floor, on the network's view: align_width 0); a narrow pair drifts less",
            live=True,
        ),
    )
    try_last_motion: bool = field(
        default=True,
        **_doc("the refinement may start from the last frame's motion (sharp turns)", live=True),
    )
    refine_on_measured: bool = field(
        default=True,
        **_doc("align under the stereo-measured pixels alone, not the network's fill", live=True),
    )
    alignment_directions: str = field(
        default="auto",
        **_doc(
            "align forward, or both ways and take the mean; auto: both on a narrow pair",
            live=True,
        ),
    )
    keyframe_max_flow_px: float = field(
        default=2.0,
        **_doc(
            "align against a keyframe until the mean flow from it passes this (px); 0 = off",
            (0.0, 1e6),
            live=True,
        ),
    )
    refine_depth_noise_px: float = field(
        default=-1.0,
        **_doc(
            "disparity noise (px) the alignment's weights assume; 0 = off, -1 = auto",
            (-1.0, 100.0),
            live=True,
        ),
    )
    refine_occlusion_px: float = field(
        default=-1.0,
        **_doc(
            "leave out points hidden behind a surface nearer by this disparity (px) in the "
            "image they are warped into; 0 = off, -1 = auto (1 px on a narrow pair)",
            (-1.0, 100.0),
            live=True,
        ),
    )
    slow_blur_px: float = field(
        default=1.0,
        **_doc(
            "Gaussian blur (px) of both images before aligning while the camera creeps; 0 = off",
            (0.0, 10.0),
            live=True,
        ),
    )
    align_width: int = field(
        default=0,
        **_doc(
            "stereo matching and alignment width: 0 = the network's, wider = the camera's crop",
            (0, INT_MAX),
        ),
    )
    input_fit: str = field(
        default="crop",
        **_doc("an image of another shape: crop (the centred band, then resize) or stretch"),
    )
    path_max_length: int = field(
        default=1000, **_doc("poses kept in path; 0 = all", (0, INT_MAX), live=True)
    )
    publish_depth: bool = field(
        default=True, **_doc("publish depth/image and camera_info", live=True)
    )
    depth_every: int = field(
        default=1, **_doc("publish depth for every k-th frame", (1, INT_MAX), live=True)
    )
    trajectory_file: str = field(
        default="", **_doc("KITTI-format camera trajectory written on shutdown; empty = none")
    )
    fallback_intrinsics: list[float] = field(
        default_factory=lambda: list(UNSET_INTRINSICS),
        **_doc(
            "fx, fy, cx, cy at the image size when no CameraInfo came; all four 0 = wait",
            live=True,
        ),
    )
    fallback_baseline: float = field(
        default=0.0,
        **_doc("stereo baseline, m, when no right CameraInfo came; 0 = wait", live=True),
    )
    covariance_scale: float = field(
        default=0.512,
        **_doc(
            "factor on sigma^2 H^-1, the refinement's step covariance", (1e-6, 1e6), live=True
        ),
    )
    covariance_disparity_stddev_px: float = field(
        default=-1.0,
        **_doc(
            "stereo disparity noise, px, propagated into the step covariance; -1 = the "
            "matcher's calibrated value",
            (-1.0, 100.0),
            live=True,
        ),
    )
    covariance_disparity_offset_px: float = field(
        default=-1.0,
        **_doc(
            "stereo disparity offset shared by all pixels, px, propagated into the step "
            "covariance; -1 = the matcher's calibrated value",
            (-1.0, 100.0),
            live=True,
        ),
    )
    covariance_decorrelation: float = field(
        default=-1.0,
        **_doc(
            "share of each axis's variance added independently to the step covariance; "
            "-1 = the matcher's calibrated value",
            (-1.0, 10.0),
            live=True,
        ),
    )
    covariance_gain_reference: float = field(
        default=COVARIANCE_GAIN_REFERENCE,
        **_doc(
            "median two-way disagreement of the calibration drives: the step covariance grows "
            "by the running median of this camera's over it, never shrinks; 0 = off",
            (0.0, 1e6),
            live=True,
        ),
    )
    covariance_gain_window: int = field(
        default=100,
        **_doc(
            "frames aligned both ways whose disagreements the gain's median spans",
            (1, 100000),
            live=True,
        ),
    )
    covariance_gap_threshold: float = field(
        default=GAP_THRESHOLD,
        **_doc(
            "two-way disagreement of one frame beyond which its covariance takes in a quarter "
            "of its two directions' gap's outer product; 0 = off",
            (0.0, 1e6),
            live=True,
        ),
    )
    step_translation_stddev: float = field(
        default=0.05,
        **_doc(
            "fallback per-frame translation std-dev, m, without refinement",
            (1e-6, 100.0),
            live=True,
        ),
    )
    step_rotation_stddev: float = field(
        default=0.005,
        **_doc(
            "fallback per-frame rotation std-dev, rad, without refinement",
            (1e-6, 10.0),
            live=True,
        ),
    )
    stereo_residual_reference: float = field(
        default=0.1,
        **_doc(
            "stereo photometric residual above which the fallback inflates",
            (1e-6, 1.0),
            live=True,
        ),
    )
    lost_stereo_residual: float = field(
        default=0.3,
        **_doc("tracking lost above this stereo residual; 1 = never", (1e-3, 1.0), live=True),
    )
    lost_photometric_residual: float = field(
        default=0.2,
        **_doc(
            "tracking lost above this mean |I_t - I_t-1 warped| after refinement; 1 = never",
            (1e-3, 1.0),
            live=True,
        ),
    )
    lost_cost_growth: float = field(
        default=2.0,
        **_doc(
            "tracking lost when the refinement ends at more than this times its start cost",
            (1.0, FLOAT_MAX),
            live=True,
        ),
    )
    status_period: float = field(
        default=1.0, **_doc("seconds between /diagnostics messages", (0.01, 3600.0))
    )
    log_period: float = field(
        default=10.0, **_doc("seconds between status log lines", (0.01, 86400.0), live=True)
    )
    warn_period: float = field(
        default=5.0,
        **_doc("min seconds between warnings per reason", (0.0, 3600.0), live=True),
    )
    stale_input_s: float = field(
        default=1.0,
        **_doc(
            "diagnostics WARN after this many s without a stereo pair", (0.01, 3600.0), live=True
        ),
    )
    warn_drop_rate: float = field(
        default=0.5,
        **_doc(
            "diagnostics WARN above this share of input dropped in the last 10 s; 1 = never",
            (0.0, 1.0),
            live=True,
        ),
    )
    warn_stereo_residual: float = field(
        default=0.2,
        **_doc(
            "diagnostics WARN above this stereo residual of the last frame", (1e-3, 1.0), live=True
        ),
    )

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
            **self._bound_checks(),
            "qos_reliability": (
                self.qos_reliability in ("best_effort", "reliable"),
                "best_effort or reliable",
            ),
            "stereo_matcher": (
                self.stereo_matcher in MATCHER_CHOICES,
                " or ".join(MATCHER_CHOICES),
            ),
            "alignment_matcher": (
                self.alignment_matcher in ALIGNMENT_MATCHER_CHOICES,
                " or ".join(ALIGNMENT_MATCHER_CHOICES),
            ),
            "alignment_directions": (
                self.alignment_directions in ALIGNMENT_DIRECTIONS,
                " or ".join(ALIGNMENT_DIRECTIONS),
            ),
            "input_fit": (self.input_fit in INPUT_FITS, " or ".join(INPUT_FITS)),
            "network_precision": (
                self.network_precision in NETWORK_PRECISIONS,
                " or ".join(NETWORK_PRECISIONS),
            ),
            "stereo_subpixel_slope": (
                self.stereo_subpixel_slope in SUBPIXEL_SLOPES,
                " or ".join(SUBPIXEL_SLOPES),
            ),
            "refine_finest_level": (
                self.refine_finest_level < self.refine_levels,
                "below refine_levels",
            ),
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
            **{
                name: (_is_topic_name(getattr(self, name)), "a valid ROS topic name")
                for name in TOPIC_PARAMETERS
            },
        }

    def _bound_checks(self) -> dict[str, tuple[bool, str]]:
        checks = {}
        for f in fields(self):
            if f.metadata["bounds"] is not None:
                low, high = f.metadata["bounds"]
                checks[f.name] = (low <= getattr(self, f.name) <= high, _bounds_text(low, high))
        return checks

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
            refine_full_size_iterations=self.refine_full_size_iterations,
            stereo_depth=self.stereo_depth,
            stereo_matcher=self.stereo_matcher,
            alignment_matcher=self.alignment_matcher,
            stereo_subpixel_iterations=self.stereo_subpixel_iterations,
            stereo_subpixel_slope=self.stereo_subpixel_slope,
            stereo_prior_noise=self.stereo_prior_noise,
            ground_floor=self.ground_floor,
            ground_floor_texture=self.ground_floor_texture,
            ground_floor_alignment=self.ground_floor_alignment,
            stereo_beside_network=self.pipelined_network,
            try_last_motion=self.try_last_motion,
            refine_on_measured=self.refine_on_measured,
            alignment_directions=self.alignment_directions,
            align_width=self.align_width,
            keyframe_max_flow_px=self.keyframe_max_flow_px,
            refine_depth_noise_px=self.refine_depth_noise_px,
            refine_occlusion_px=self.refine_occlusion_px,
            slow_blur_px=self.slow_blur_px,
            input_fit=self.input_fit,
            network_precision=self.network_precision,
            covariance_scale=self.covariance_scale,
            covariance_disparity_stddev_px=self.covariance_disparity_stddev_px,
            covariance_disparity_offset_px=self.covariance_disparity_offset_px,
            covariance_decorrelation=self.covariance_decorrelation,
            covariance_gain_reference=self.covariance_gain_reference,
            covariance_gain_window=self.covariance_gain_window,
            covariance_gap_threshold=self.covariance_gap_threshold,
            step_translation_stddev=self.step_translation_stddev,
            step_rotation_stddev=self.step_rotation_stddev,
            stereo_residual_reference=self.stereo_residual_reference,
            lost_stereo_residual=self.lost_stereo_residual,
            lost_photometric_residual=self.lost_photometric_residual,
            lost_cost_growth=self.lost_cost_growth,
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


def _bounds_text(low: float, high: float) -> str:
    return f">= {low:g}" if high in (INT_MAX, FLOAT_MAX) else f"in [{low:g}, {high:g}]"


def parameter_descriptor(setting: Field) -> ParameterDescriptor:
    """Describe a setting to ROS: its doc, its range, read-only unless it is live.

    Typing stays dynamic so that YAML's ``1`` may set a float; :func:`typed_like` checks it.
    """
    descriptor = ParameterDescriptor(
        description=setting.metadata["doc"],
        read_only=not setting.metadata["live"],
        dynamic_typing=True,
    )
    if setting.metadata["bounds"] is not None:
        low, high = setting.metadata["bounds"]
        if setting.type == "float":
            descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
        else:
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    return descriptor


def bag_topic_parameters(topics: StereoTopics | None = None) -> dict[str, str]:
    """Return the input-topic parameters that point ``vo_node`` at a bag's (KITTI's) topics."""
    topics = topics or StereoTopics()
    return {
        "left_image_topic": topics.left_image,
        "right_image_topic": topics.right_image,
        "left_camera_info_topic": topics.left_info,
        "right_camera_info_topic": topics.right_info,
    }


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
