"""The one stateful inference path: images in, chained pose and metric depth out.

The node, ``sganvo-eval run`` and the benchmarks all step this class, so a trajectory
recorded from ROS equals the one computed offline. It owns the network's recurrent state,
the previous frame and the pose chain ``T_odom_cam_t = T_odom_cam_{t-1} @ T_prev_cur``
(float64, so long drives do not accumulate float32 round-off). No ROS import here.

A frame is processed in two halves, ``step = finish(begin(...))``: ``begin`` fits the images
to the network's size and runs the network, ``finish`` does everything after it. The node
runs the ``begin`` of the next frame in a thread of its own while the last one is finished,
for the same trajectory (:mod:`sganvo_ros.vo.network_pass`).

State resets follow the paper's temporal window: every ``N`` frames the ConvLSTM states
and error images return to zero, but the previous image is kept, so the step across the
reset is still estimated from the two real frames around it and the trajectory never jumps.

Each frame's motion from the pose network is refined by direct photometric alignment
under the frame's depth (:mod:`sganvo_ros.vo.motion_refinement`), unless
``refine_iterations`` is 0: the network gives the start and the metric scale, the
alignment the precision. The image aligned against is a keyframe while the camera moves
slowly (``keyframe_max_flow_px``, :mod:`sganvo_ros.vo.keyframe`), else the previous frame;
through a narrow stereo pair that alignment is also run backwards, under the previous
frame's depth, and the two are averaged (``alignment_directions``,
:mod:`sganvo_ros.vo.two_way`).

The right image, when given, is used twice. With ``stereo_depth`` (the default) the
network's depth is corrected wherever the stereo pair measures disparity
(:mod:`sganvo_ros.vo.stereo_depth`): the estimate returns that fused depth, and the motion
refinement aligns under the measured pixels of it (``refine_on_measured``), on the network's
input or a wider view of the camera image (``align_width``,
:mod:`sganvo_ros.vo.alignment_view`). And a stereo photometric check: the disparity should
map the right image onto the left one; the mean absolute residual of that warp grows where
depth, and with it the metric scale of the motion, is unreliable. It inflates the reported
covariance of a step the refinement did not run on (:class:`OdometerConfig`). Without a
right image the depth, and with it the metric scale, is the network's alone, as in the
paper's monocular test set-up.

Lost tracking: a frame whose stereo residual or photometric residual (after the refinement)
is far out, or whose refinement diverged, comes back flagged (``lost_reason``) with the pose
held (an identity step) and is skipped like a failed frame: the recurrent state, the previous
image and the stamp stay those of the last tracked frame, so one garbage frame costs no
motion, and the next frame is measured against the last image that was understood. Tracking
comes back by itself at the first frame that matches that image again (or after ``reset()``).
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from sganvo_ros.checkpoint import load_model
from sganvo_ros.geometry import disparity_to_depth, rigid_float64
from sganvo_ros.model import SGANVO, SGANVOState
from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict
from sganvo_ros.vo.alignment_view import AlignmentView, alignment_fit, shrink_disparity
from sganvo_ros.vo.covariance import (
    CALIBRATED_STEREO_NOISE,
    StereoNoise,
    alignment_covariance,
    calibrated_covariance,
    compose_covariance,
    disparity_noise_gain,
)
from sganvo_ros.vo.covariance_gain import (
    GAP_THRESHOLD,
    DisagreementHistory,
    disagreement,
    gap_covariance,
)
from sganvo_ros.vo.ground_floor import GroundFloor
from sganvo_ros.vo.keyframe import Keyframe, mean_flow_px, step_from_keyframe
from sganvo_ros.vo.motion_refinement import (
    MAX_BLUR_PX,
    RefinementConfig,
    RefinementResult,
    refine_motion,
)
from sganvo_ros.vo.network_input import InputFit, check_input_fit
from sganvo_ros.vo.network_pass import (
    FrameInputs,
    NetworkPass,
    Recurrence,
    RecurrenceAhead,
    StereoMeasurement,
)
from sganvo_ros.vo.network_precision import PrecisionNetwork, check_network_precision
from sganvo_ros.vo.stereo_depth import (
    AUTO_BLOCK_MIN_FX_BASELINE_PX,
    AUTO_MATCHER,
    MATCHER_CHOICES,
    MATCHERS,
    StereoDepthConfig,
    StereoDepthFusion,
    auto_matcher,
    stereo_pair,
)
from sganvo_ros.vo.two_way import inverse_step_covariance, midpoint, midpoint_terms

CovarianceTerms = tuple[np.ndarray, np.ndarray, np.ndarray]  # photometric, depth, offset
SAME_MATCHER = "same"  # the alignment aligns under the depth image's matches
ALIGNMENT_MATCHER_CHOICES = (AUTO_MATCHER, SAME_MATCHER, *MATCHERS)
LOST_VARIANCE = 1e9  # covariance diagonal of a lost frame's step: "unknown" to a filter
MIN_ALIGNMENT_MEASURED = 0.05  # below this measured fraction, align under the fused depth
# covariance_gain_reference: the median two-way disagreement of block matching's narrow-pair
# calibration drives (bench/covariance_consistency.py)
COVARIANCE_GAIN_REFERENCE = 0.918
AUTO_DEPTH_NOISE_PX = 0.05  # refine_depth_noise_px on a narrow pair (docs/odometer_accuracy.md)
AUTO_OCCLUSION_PX = 1.0  # refine_occlusion_px on a narrow pair (docs/odometer_accuracy.md)
# alignment_directions: "auto" aligns both ways on a narrow pair, forward on a wide one
ALIGNMENT_DIRECTIONS = ("auto", "forward", "both")
# stereo_subpixel_slope: "auto" fits the slope on a narrow pair, where the floor fills the band
SUBPIXEL_SLOPES = ("auto", "always", "never")
# Gauss-Newton steps a level below full size of the alignment backwards: it starts at the
# forward one's answer, and two reach the same motion as twenty for half the time
# (docs/odometer_accuracy.md, "Aligning both ways")
BACKWARD_ITERATIONS = 2
AUTO = -1.0  # a covariance factor left to the matcher's calibration
# StereoNoise's fields, by the OdometerConfig fields that set them
STEREO_NOISE_FIELDS = {
    "stddev_px": "covariance_disparity_stddev_px",
    "offset_px": "covariance_disparity_offset_px",
    "decorrelation": "covariance_decorrelation",
}


class OdometerInputError(ValueError):
    """An image, calibration or stamp the odometer cannot use; the text names it."""


class FrameFailure(RuntimeError):
    """The frame gave a non-finite motion or depth; the odometer is as it was before it.

    Raised rather than returned so that no caller can publish or score the NaN: the pose
    chain, the recurrent state and the previous frame are untouched, so the next frame's
    motion is estimated from the last good one and the chain goes on from the held pose.
    """


@dataclass(frozen=True)
class OdometerConfig:
    """How the odometer resets its memory and sizes its uncertainty.

    ``reset_every``: -1 resets the recurrent state every ``window`` frames of the model
    (the paper's N), 0 never resets, k > 0 resets every k frames.

    Covariances (:mod:`sganvo_ros.vo.covariance`): a refined step's comes from the
    alignment, ``covariance_scale`` times ``sigma^2 H^-1`` plus what a disparity noise of
    ``covariance_disparity_stddev_px`` at each pixel of the stereo depth and one disparity
    offset of ``covariance_disparity_offset_px`` shared by all of them do to the motion,
    plus ``covariance_decorrelation`` times each axis's own variance (which caps the
    correlations between axes), all calibrated so that the normalised error is about 1
    (``bench/covariance_consistency.py``). The last three are -1 by default: the values
    calibrated for the alignment's matcher on the rig's pair
    (:data:`~sganvo_ros.vo.covariance.CALIBRATED_STEREO_NOISE`, :meth:`stereo_noise`). Through
    a pair aligned both ways, that covariance is multiplied by the covariance gain
    (:mod:`sganvo_ros.vo.covariance_gain`): the median of the last ``covariance_gain_window``
    two-way disagreements over ``covariance_gain_reference``, their median on the
    calibration drives, never below 1 (0 = off); and a frame whose two directions disagree
    by more than ``covariance_gap_threshold`` (its ``q``; 0 = off) takes in a quarter of their
    gap's outer product, the half gap its midpoint carries. A step the refinement did not
    run on or did not keep falls back to a diagonal one: standard deviations
    ``step_translation_stddev`` (m) and ``step_rotation_stddev`` (rad), both multiplied by
    ``max(1, stereo_residual / stereo_residual_reference)`` when a right image is given. A
    lost frame's step has ``LOST_VARIANCE`` on the diagonal, "unknown" to a filter. The pose
    covariance composes the steps' along the chain since the reset.

    ``refine_iterations`` / ``refine_levels`` / ``refine_finest_level``: Gauss-Newton
    iterations per pyramid level, pyramid levels, and the last level aligned (0 = full size,
    the default; 1 = half size, faster and less accurate) of the photometric motion
    refinement; 0 iterations = the raw network. ``refine_full_size_iterations``: the
    iterations at full size, after the coarser levels (-1 = ``refine_iterations``; the
    default 2 is as accurate as 20 there, for a fraction of the time:
    ``docs/odometer_accuracy.md``). ``refine_coarse_tolerance``: each level above full size
    stops at an increment this many times larger than the one below it (1 = the same test
    everywhere; ``docs/odometer_speed.md``). ``try_last_motion``: the refinement may start from the
    last frame's motion instead of the network's, whichever
    explains the images better (beyond the paper: a constant-velocity guess, as DSO makes).
    ``refine_on_measured``: with stereo fusion, align under the pixels stereo measured alone
    (as feature VO trusts only triangulated points), not under the network's fill between
    them; a frame with less than ``MIN_ALIGNMENT_MEASURED`` of its pixels measured falls back
    to the fused depth. The depth returned is the fused one either way.
    ``alignment_directions``: ``forward`` aligns the current frame to the previous one under
    the current frame's depth; ``both`` also aligns the previous frame to the current one
    under the previous frame's depth and takes the mean of the two motions
    (:mod:`sganvo_ros.vo.two_way`: the depths' noises are independent, so the mean has half
    their variance, for a second alignment's time); ``auto`` (the default) aligns both ways
    on a narrow pair, the one ``auto`` matching gives semi-global matching, where the
    depth's noise is most of a step's error, and forward on a wide one. A frame the keyframe
    carries is aligned forward only. ``align_width``: 0 =
    stereo matching and the alignment run on the network's input; wider = on the same crop
    of the camera image at up to this width (:mod:`sganvo_ros.vo.alignment_view`: more
    accurate on large images and narrow pairs, and slower). ``keyframe_max_flow_px``: align
    each frame against a keyframe, not the frame before it, until the mean optical flow from
    the keyframe passes this many pixels at the network's width (:mod:`sganvo_ros.vo.keyframe`;
    0 = always the previous frame). ``refine_depth_noise_px``: the disparity noise (px of the
    aligned view) the alignment's weights assume, so pixels whose depth noise moves their
    residual most pull less (:class:`~sganvo_ros.vo.motion_refinement.RefinementConfig`;
    0 = off; -1 = auto, the default: ``AUTO_DEPTH_NOISE_PX`` on a narrow pair, where it
    helps, and off on a wide one such as KITTI's, where it costs a little;
    ``docs/odometer_accuracy.md``). ``refine_occlusion_px``: leave out of the alignment each
    point that lands, in the image it is warped into, where that image's stereo depth is
    nearer by more than this disparity (px of each level; 0 = off; -1 = auto, the default:
    ``AUTO_OCCLUSION_PX`` on a narrow pair and off on a wide one): the background a nearer
    object uncovers as the camera advances. Through the robot rigs' narrow pairs 1 px cuts
    the drift on seven of eight drives through pixels that integrate the light; through
    KITTI's wide pair any threshold adds drift (``docs/odometer_accuracy.md``, "An occlusion
    test under the motion"). ``slow_blur_px``: while the camera moves slowly (the
    keyframe carries the frames), both images are blurred by this Gaussian sigma (px at the
    network's width) before the alignment: across a fraction of a pixel of flow a frame, the
    bilinear warp biases each step short (0 = never).

    ``input_fit``: how an image of another shape reaches the network size, ``crop`` (the
    centred band of the network's aspect, then a resize: square pixels stay square) or
    ``stretch`` (a plain resize); :mod:`sganvo_ros.vo.network_input`. ``network_precision``:
    the network's arithmetic, ``float32``, ``bfloat16`` (faster on a CPU with bfloat16
    instructions, slower elsewhere) or ``auto`` (the default: bfloat16 on such a CPU;
    :mod:`sganvo_ros.vo.network_precision`).

    ``stereo_depth``: fuse stereo matching into the network's depth when a right image is
    given (beyond the paper; false = the network's depth alone); ``stereo_matcher``: the
    matcher, ``block`` (faster, and the better motion on a wide pair; on a narrow pair too
    through pixels that integrate the light, for a worse depth image), ``semi-global`` (a
    denser depth; the better motion on a narrow pair through one-ray renders) or ``auto``
    (the default: by the rig, :func:`~sganvo_ros.vo.stereo_depth.auto_matcher`);
    ``docs/odometer_accuracy.md``.
    ``alignment_matcher``: the matcher whose matches the alignment aligns under, so that the
    motion and the depth image each take the better one: ``block`` (on a wide pair the
    depth image's too; through a narrow pair and pixels that integrate the light it aligns
    with less drift than semi-global matches, while semi-global matching keeps the depth
    image), ``semi-global``, ``same`` (the depth image's, ``stereo_matcher``: the default
    before) or ``auto`` (the default): block on the camera's own pixels, ``same`` for a
    camera narrower than the network, whose enlarged image block matching matches worse.
    The step covariance takes the alignment matcher's noise on the rig's pair.
    ``stereo_subpixel_iterations``: Gauss-Newton steps that refine each matched disparity
    to a fraction of a pixel on the pair itself (0 = the matcher's own interpolation, whose
    bias made every step short; :mod:`sganvo_ros.vo.subpixel_disparity`).
    ``stereo_subpixel_slope``: that fit lets the disparity change down its window, as on a
    floor, where a flat fit leans towards the far rows: ``always``, ``never``, or ``auto``
    (the default), on a narrow pair only. Through the robot rigs it took the ATE down on all
    six comparison drives; through KITTI's rig it was mixed (``docs/odometer_accuracy.md``).
    ``stereo_prior_noise``: the locally scaled network's disparity noise, a fraction of
    itself, against which each match is averaged in the depth returned (0 = the matches as
    measured; :func:`~sganvo_ros.vo.stereo_depth.fuse_with_network`). The alignment aligns
    under the matches alone, so it changes the depth image, not the motion.
    ``ground_floor``: below the horizon of the ground fitted to the matches, hold the depth
    image at or before the ground wherever the match cannot be trusted: unmatched pixels and
    matches in a texture (rms horizontal gradient, grey levels a px) under
    ``ground_floor_texture`` (0 = unmatched pixels only); :mod:`sganvo_ros.vo.ground_floor`.
    ``ground_floor_alignment`` (on by default; with ``ground_floor``) holds the alignment's
    semi-global matches at the ground by the same rule, so it changes the motion too:
    semi-global matching carries disparities into a textureless floor from the markings
    around it, biased far, and through pixels that integrate the light, as a real camera's,
    the narrow pairs drift less with it (``docs/odometer_accuracy.md``, "The floor under the
    alignment by default"). Block matching leaves weak texture unmatched, and its matches
    are aligned under as measured. The ground is fitted on the network's view: a wider
    alignment view (``align_width``) aligns under its matches as measured.
    ``stereo_beside_network``: match the pair in a thread of its own while the network runs
    (a second core: the frame is done sooner by the matcher's time, for the same result;
    off, the default, keeps the odometer on one thread, as the benchmarks time it).

    Lost tracking (``inf`` turns a test off): ``lost_stereo_residual`` and
    ``lost_photometric_residual`` bound the mean absolute stereo and temporal residuals
    (intensities in [0, 1]; a tracked frame stays far below: about 0.01 on the synthetic
    drive, whereas a brightness jump gives 0.35), and ``lost_cost_growth`` the ratio of the
    refined photometric cost to the start's above which the refinement diverged.
    """

    reset_every: int = -1
    refine_iterations: int = 20
    refine_levels: int = 3
    refine_finest_level: int = 0
    refine_full_size_iterations: int = 2
    refine_coarse_tolerance: float = 4.0
    try_last_motion: bool = True
    refine_on_measured: bool = True
    alignment_directions: str = "auto"
    align_width: int = 0
    keyframe_max_flow_px: float = 2.0
    refine_depth_noise_px: float = -1.0
    refine_occlusion_px: float = -1.0
    slow_blur_px: float = 1.0
    stereo_depth: bool = True
    stereo_matcher: str = AUTO_MATCHER
    alignment_matcher: str = AUTO_MATCHER
    stereo_subpixel_iterations: int = 1
    stereo_subpixel_slope: str = "auto"
    stereo_prior_noise: float = 0.15
    ground_floor: bool = True
    ground_floor_texture: float = 2.0
    ground_floor_alignment: bool = True
    stereo_beside_network: bool = False
    input_fit: str = "crop"
    network_precision: str = "auto"
    default_baseline: float = 0.54  # metres, KITTI's colour pair, when calibration has none
    step_translation_stddev: float = 0.05
    step_rotation_stddev: float = 0.005
    stereo_residual_reference: float = 0.1  # mean |I_left - warped I_right| in [0, 1]
    covariance_scale: float = 0.512  # the last median fit of bench/covariance_consistency.py
    covariance_disparity_stddev_px: float = AUTO  # px of the aligned view, an effective noise
    covariance_disparity_offset_px: float = AUTO  # px of the aligned view
    covariance_decorrelation: float = AUTO
    # the median two-way disagreement on the calibration drives (sganvo_ros.vo.covariance_gain)
    covariance_gain_reference: float = COVARIANCE_GAIN_REFERENCE
    covariance_gain_window: int = 100  # frames aligned both ways that the gain's median spans
    # a frame's disagreement beyond which its covariance takes in its own gap (0 = off)
    covariance_gap_threshold: float = GAP_THRESHOLD
    lost_stereo_residual: float = 0.3
    lost_photometric_residual: float = 0.2
    lost_cost_growth: float = 2.0

    def __post_init__(self) -> None:
        for name in (
            "stereo_depth",
            "try_last_motion",
            "refine_on_measured",
            "stereo_beside_network",
            "ground_floor",
            "ground_floor_alignment",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.reset_every < -1:
            raise ValueError(f"reset_every must be -1, 0 or positive, got {self.reset_every}")
        self.refinement()  # validates the refinement fields
        if not (math.isfinite(self.keyframe_max_flow_px) and self.keyframe_max_flow_px >= 0):
            raise ValueError(
                f"keyframe_max_flow_px must be 0 (off) or a flow in px, got "
                f"{self.keyframe_max_flow_px!r}"
            )
        if not (self.refine_depth_noise_px == -1 or self.refine_depth_noise_px >= 0):
            raise ValueError(
                "refine_depth_noise_px must be -1 (auto), 0 (off) or a disparity noise in px, "
                f"got {self.refine_depth_noise_px!r}"
            )
        if not (
            self.refine_occlusion_px == -1
            or (math.isfinite(self.refine_occlusion_px) and self.refine_occlusion_px >= 0)
        ):
            raise ValueError(
                "refine_occlusion_px must be -1 (auto), 0 (off) or a disparity in px, "
                f"got {self.refine_occlusion_px!r}"
            )
        if not (math.isfinite(self.slow_blur_px) and 0 <= self.slow_blur_px <= MAX_BLUR_PX):
            raise ValueError(
                f"slow_blur_px must be 0 (off) or a blur in px up to {MAX_BLUR_PX}, got "
                f"{self.slow_blur_px!r}"
            )
        if not isinstance(self.align_width, int) or self.align_width < 0:
            raise ValueError(f"align_width must be 0 or a width in px, got {self.align_width!r}")
        if not (math.isfinite(self.ground_floor_texture) and self.ground_floor_texture >= 0):
            raise ValueError(
                "ground_floor_texture must be 0 (unmatched pixels only) or a gradient in grey "
                f"levels a px, got {self.ground_floor_texture!r}"
            )
        if self.alignment_directions not in ALIGNMENT_DIRECTIONS:
            raise ValueError(
                f"alignment_directions must be one of {ALIGNMENT_DIRECTIONS}, got "
                f"{self.alignment_directions!r}"
            )
        if self.stereo_subpixel_slope not in SUBPIXEL_SLOPES:
            raise ValueError(
                f"stereo_subpixel_slope must be one of {SUBPIXEL_SLOPES}, got "
                f"{self.stereo_subpixel_slope!r}"
            )
        if self.alignment_matcher not in ALIGNMENT_MATCHER_CHOICES:
            raise ValueError(
                f"alignment_matcher must be one of {ALIGNMENT_MATCHER_CHOICES}, got "
                f"{self.alignment_matcher!r}"
            )
        if self.stereo_matcher not in MATCHER_CHOICES:
            raise ValueError(
                f"stereo matcher must be one of {MATCHER_CHOICES}, got {self.stereo_matcher!r}"
            )
        check_input_fit(self.input_fit)
        check_network_precision(self.network_precision)
        self.alignment_stereo(AUTO_BLOCK_MIN_FX_BASELINE_PX, 1.0)  # validates the stereo fields
        positive = {
            "default_baseline": self.default_baseline,
            "step_translation_stddev": self.step_translation_stddev,
            "step_rotation_stddev": self.step_rotation_stddev,
            "stereo_residual_reference": self.stereo_residual_reference,
            "covariance_scale": self.covariance_scale,
        }
        for name, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        for name in STEREO_NOISE_FIELDS.values():
            value = getattr(self, name)
            if not (value == AUTO or (math.isfinite(value) and value >= 0)):
                raise ValueError(f"{name} must be -1 (auto) or a number >= 0, got {value}")
        reference = self.covariance_gain_reference
        if not (math.isfinite(reference) and reference >= 0):
            raise ValueError(
                f"covariance_gain_reference must be 0 (off) or a number > 0, got {reference!r}"
            )
        threshold = self.covariance_gap_threshold
        if not (math.isfinite(threshold) and threshold >= 0):
            raise ValueError(
                f"covariance_gap_threshold must be 0 (off) or a number > 0, got {threshold!r}"
            )
        if not isinstance(self.covariance_gain_window, int) or self.covariance_gain_window < 1:
            raise ValueError(
                f"covariance_gain_window must be a positive number of frames, got "
                f"{self.covariance_gain_window!r}"
            )
        for name in ("lost_stereo_residual", "lost_photometric_residual"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (inf = off), got {getattr(self, name)}")
        if not self.lost_cost_growth >= 1:
            raise ValueError(f"lost_cost_growth must be >= 1, got {self.lost_cost_growth}")

    def refinement(self) -> RefinementConfig:
        return RefinementConfig(
            iterations=self.refine_iterations,
            levels=self.refine_levels,
            finest_level=self.refine_finest_level,
            full_size_iterations=self.refine_full_size_iterations,
            coarse_tolerance=self.refine_coarse_tolerance,
        )

    def depth_noise_px(self, fx_baseline_px: float) -> float:
        """Return the alignment's ``depth_noise_px`` for a rig of this ``fx * baseline``.

        ``auto`` (-1): ``AUTO_DEPTH_NOISE_PX`` on a narrow pair
        (:func:`~sganvo_ros.vo.stereo_depth.stereo_pair`, network px m), none on a wide one.
        """
        return _on_a_narrow_pair(self.refine_depth_noise_px, AUTO_DEPTH_NOISE_PX, fx_baseline_px)

    def occlusion_px(self, fx_baseline_px: float) -> float:
        """Return the alignment's ``occlusion_disparity_px`` for a rig of this ``fx * baseline``.

        ``auto`` (-1): ``AUTO_OCCLUSION_PX`` on a narrow pair
        (:func:`~sganvo_ros.vo.stereo_depth.stereo_pair`, network px m), none on a wide one.
        """
        return _on_a_narrow_pair(self.refine_occlusion_px, AUTO_OCCLUSION_PX, fx_baseline_px)

    def aligns_both_ways(self, fx_baseline_px: float) -> bool:
        """Whether ``alignment_directions`` aligns both ways on a rig of this ``fx * baseline``.

        ``auto``: on a narrow pair (:func:`~sganvo_ros.vo.stereo_depth.stereo_pair`, network
        px m).
        """
        if self.alignment_directions == "auto":
            return stereo_pair(fx_baseline_px) == "narrow"
        return self.alignment_directions == "both"

    def stereo(self, fx_baseline_px: float) -> StereoDepthConfig:
        """Return the matcher's settings for a rig of this ``fx * baseline`` (network px, m)."""
        matcher = self.stereo_matcher
        if matcher == AUTO_MATCHER:
            matcher = auto_matcher(fx_baseline_px)
        slope = self.stereo_subpixel_slope
        if slope == "auto":
            slope = "always" if stereo_pair(fx_baseline_px) == "narrow" else "never"
        return StereoDepthConfig(
            matcher=matcher,
            subpixel_iterations=self.stereo_subpixel_iterations,
            subpixel_slope=slope == "always",
            prior_noise=self.stereo_prior_noise,
        )

    def alignment_stereo(self, fx_baseline_px: float, enlargement: float) -> StereoDepthConfig:
        """Return the settings of the matcher whose matches the alignment aligns under.

        ``enlargement``: the aligned view's width over the camera crop's. ``auto`` takes
        block matching on the camera's own pixels, and the depth image's matcher on an
        enlarged image, whose interpolated pixels block matching matches worse.
        """
        stereo = self.stereo(fx_baseline_px)
        matcher = self.alignment_matcher
        if matcher == AUTO_MATCHER:
            matcher = "block" if enlargement <= 1.0 else SAME_MATCHER
        if matcher == SAME_MATCHER:
            return stereo
        return replace(stereo, matcher=matcher)

    def stereo_noise(self, fx_baseline_px: float, enlargement: float) -> StereoNoise:
        """Return the covariance's disparity noise for a rig of this ``fx * baseline``.

        The noise of the alignment's matches (``alignment_matcher``), which the motion's
        error comes from, on this rig's pair.
        """
        matcher = self.alignment_stereo(fx_baseline_px, enlargement).matcher
        return self.matcher_noise(matcher, stereo_pair(fx_baseline_px))

    def matcher_noise(self, matcher: str, pair: str) -> StereoNoise:
        """Return the covariance's disparity noise of ``matcher`` on a ``wide``/``narrow`` pair.

        Each field left at -1 takes the value calibrated for that matcher and pair: the
        matchers' errors differ in size and in kind, and with the disparities' range.
        """
        calibrated = CALIBRATED_STEREO_NOISE[matcher, pair]
        chosen = {
            field_name: getattr(self, name)
            for field_name, name in STEREO_NOISE_FIELDS.items()
            if getattr(self, name) != AUTO
        }
        return replace(calibrated, **chosen)

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> OdometerConfig:
        return from_plain_dict(cls, data)


@dataclass(frozen=True)
class OdometryEstimate:
    """What one frame yields; poses are float64 ``T_a_b`` in the optical camera convention."""

    index: int  # frames since the last reset()
    stamp_ns: int
    t_odom_cam: np.ndarray  # [4, 4] camera pose in the first frame's camera frame
    t_prev_cur: np.ndarray  # [4, 4] motion since the previous frame (identity for the first)
    dt_s: float | None  # seconds since the previous frame; None for the first
    depth: np.ndarray  # [h, w] float32 metres at the network size
    intrinsics: np.ndarray  # [3, 3] intrinsics of ``depth`` (network size)
    input_crop: tuple[int, int, int, int]  # x0, y0, width, height of the input ``depth`` covers
    stereo_residual: float | None  # None without a right image
    photometric_residual: float | None  # mean |I_t - I_{t-1}(warp)| under t_prev_cur; None first
    lost_reason: str | None  # why tracking was lost at this frame (pose held); None = tracking
    stereo_measured: float | None  # fraction of pixels stereo matching measured; None = off
    step_covariance: np.ndarray  # [6, 6] of t_prev_cur, previous camera axes
    covariance_source: str  # of step_covariance: first, alignment, fixed (fallback) or lost
    # An alignment's step_covariance as its three terms, the photometric one at
    # covariance_scale 1 and the depth's at a disparity noise and at a disparity offset of
    # 1 px, with no decorrelation, each times covariance_gain: a calibration refits every
    # factor from one run. None otherwise.
    step_covariance_terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    pose_covariance: np.ndarray  # [6, 6] of t_odom_cam, odometry (first camera) axes
    hidden_reset: bool  # the reset policy zeroed the recurrent state before this frame
    # The network alone, the paper's method: its own motion, chained, before the refinement.
    # It is what the odometer would give with refine_iterations 0 (the stereo fusion never
    # reaches the network), so one pass scores the network and the whole odometer side by side.
    network_t_prev_cur: np.ndarray  # [4, 4]
    network_t_odom_cam: np.ndarray  # [4, 4]
    network_depth: np.ndarray  # [h, w] the network's own depth (``depth`` without fusion)
    # What an alignment's covariance was multiplied by, from the two-way disagreements so far
    # (sganvo_ros.vo.covariance_gain), and this frame's disagreement (None: not aligned both ways).
    covariance_gain: float = 1.0
    two_way_disagreement: float | None = None
    # The frame's own two-way gap d d^T / 4, already in step_covariance and not in its terms
    # (None: aligned one way, or the directions agreed within covariance_gap_threshold).
    gap_covariance: np.ndarray | None = None

    @property
    def tracking_lost(self) -> bool:
        return self.lost_reason is not None


def _on_a_narrow_pair(setting: float, narrow: float, fx_baseline_px: float) -> float:
    """Return ``setting`` unless it is auto (-1): then ``narrow`` on a narrow pair, else 0."""
    if setting >= 0:
        return setting
    return narrow if stereo_pair(fx_baseline_px) == "narrow" else 0.0


def fixed_step_covariance(config: OdometerConfig, stereo_residual: float | None) -> np.ndarray:
    """Return the fallback step covariance: fixed deviations, inflated by the stereo residual."""
    factor = 1.0
    if stereo_residual is not None:
        factor = max(1.0, stereo_residual / config.stereo_residual_reference)
    translation = (config.step_translation_stddev * factor) ** 2
    rotation = (config.step_rotation_stddev * factor) ** 2
    return np.diag([translation] * 3 + [rotation] * 3)


def _starts_without_a_last_motion(start: torch.Tensor) -> list[torch.Tensor]:
    """Return the starts besides the network's guess when no last motion can outvote it.

    A network that reads its motion from the scene (the shipped one up to version 2.2) says
    "forward" to a camera that reverses, and from that guess alone the first step of t10b
    played backwards came out 2.9 m off, the whole drift of that drive (``docs/model.md``,
    "The appearance shortcut"). Standing still and the guess backwards cost one coarse
    cost each.
    """
    return [torch.eye(4, dtype=start.dtype, device=start.device), torch.linalg.inv(start)]


@dataclass(frozen=True)
class _StepCovariance:
    """What :meth:`Odometer._step_covariance` gives a frame (the fallback: ``step`` alone)."""

    step: np.ndarray  # [6, 6] of T_prev_cur
    key: np.ndarray | None = None  # [6, 6] of T_key_cur; None: the keyframe did not carry it
    step_terms: CovarianceTerms | None = None  # None: the fixed fallback
    key_terms: CovarianceTerms | None = None
    gain: float = 1.0
    disagreement: float | None = None  # None: aligned one way
    gap: np.ndarray | None = None  # [6, 6] the frame's gap in step (covariance_gain.py)


class _Done:
    """A stereo match made at once, read as a future's (``stereo_beside_network`` off)."""

    def __init__(self, measure, *arguments: Any) -> None:
        self._result = measure(*arguments)

    def result(self) -> StereoMeasurement:
        return self._result


class Odometer:
    """Stateful SGANVO inference over one image stream (batch of one)."""

    def __init__(
        self, model: SGANVO, config: OdometerConfig | None = None, device: str = "cpu"
    ) -> None:
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.network_height = int(model.config.height)
        self.network_width = int(model.config.width)
        self.min_disparity_px = float(model.config.min_disparity) * self.network_width
        self.max_disparity_px = float(model.config.max_disparity) * self.network_width
        self._identities = itertools.count()  # names recurrences (vo/network_pass.py)
        self._stereo_executor: ThreadPoolExecutor | None = None
        self._recurrence_lock = threading.Lock()  # begin() and finish() in two threads
        config = config or OdometerConfig()
        self.network = PrecisionNetwork(self.model, config.network_precision)
        self.reset()
        self.reconfigure(config)

    def reconfigure(self, config: OdometerConfig) -> None:
        """Use ``config`` from the next frame on; the pose chain and recurrent state go on.

        The node calls it between frames when a live parameter changes. A frame already
        begun (:meth:`begin`) is redone under the new config when it is finished.
        """
        self.config = config
        if config.network_precision != self.network.requested:
            self.network = PrecisionNetwork(self.model, config.network_precision)
        with self._recurrence_lock:
            self._kept = replace(self._kept, identity=next(self._identities))
            self._head = self._kept
        window = int(self.model.config.window)
        self.reset_every = window if config.reset_every == -1 else config.reset_every
        self.refinement = config.refinement()
        self.stereo_fusion: StereoDepthFusion | None = None  # made for the first stereo frame
        self.stereo_pair: str | None = None  # the rig's stereo_depth.stereo_pair, set with it
        # the alignment's own matcher (``alignment_matcher``), None: it takes stereo_fusion's
        self.alignment_fusion: StereoDepthFusion | None = None

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, device: str = "cpu", config: OdometerConfig | None = None
    ) -> Odometer:
        """Load a checkpoint (``CheckpointError`` with one clear line when it is bad)."""
        return cls(load_model(path, device=device), config=config, device=device)

    def reset(self) -> None:
        """Forget everything: hidden states, previous frame, pose, covariance and stamps."""
        state = self.model.initial_state(1, device=self.device, dtype=torch.float32)
        with self._recurrence_lock:
            # the recurrence of the last kept frame, and the one the next begin() continues
            ahead = RecurrenceAhead(self.network, lambda: state)
            self._kept = Recurrence(ahead, 0, None, next(self._identities))
            self._head = self._kept
        self._pose = np.eye(4)
        self._network_pose = np.eye(4)
        self._pose_covariance = np.zeros((6, 6))
        self._last_motion: torch.Tensor | None = None  # the last tracked frame's t_prev_cur
        self._previous_view: torch.Tensor | None = None  # its image as the alignment saw it
        self._previous_depth: torch.Tensor | None = None  # and the depth it was aligned under
        self._keyframe: Keyframe | None = None  # what the next frame is aligned against
        self._disagreements = DisagreementHistory()  # for the covariance's gain
        self._slow_motion = False  # the last frames moved under the keyframe's flow limit
        self._index = 0
        self.failed_frames = 0

    @property
    def last_stamp_ns(self) -> int | None:
        """The stamp of the last kept frame (None: none since ``reset()``)."""
        return self._kept.stamp_ns

    def step(
        self,
        left: np.ndarray,
        right: np.ndarray | None,
        intrinsics: np.ndarray,
        stamp_ns: int,
        baseline: float | None = None,
    ) -> OdometryEstimate:
        """Process one stereo frame.

        ``left``/``right``: ``[H, W, 3]`` uint8 RGB at the camera's size (``right`` may be
        None); ``intrinsics``: the left camera's 3x3 ``K`` at that size; ``stamp_ns`` must
        increase from frame to frame; ``baseline`` in metres (default from the config).
        Raises :class:`FrameFailure` (and counts it in ``failed_frames``) when the network
        or the refinement gives a non-finite result. A lost frame (``lost_reason``) holds
        the pose and leaves the odometer as it was (see the module doc).
        """
        return self.finish(self.begin(left, right, intrinsics, stamp_ns, baseline))

    def begin(
        self,
        left: np.ndarray,
        right: np.ndarray | None,
        intrinsics: np.ndarray,
        stamp_ns: int,
        baseline: float | None = None,
    ) -> NetworkPass:
        """Run the network on a frame, the first half of :meth:`step`; :meth:`finish` aligns it.

        It continues the recurrence as if every frame begun before it will be kept, so it
        may run in another thread while the frame before it is finished (frames are
        finished in the order they were begun); a guess that turns out wrong is redone
        when the frame is finished (:mod:`sganvo_ros.vo.network_pass`). Raises
        :class:`OdometerInputError` for a malformed frame.
        """
        self._check_inputs(left, right, intrinsics, baseline)
        inputs = FrameInputs(left, right, intrinsics, stamp_ns, baseline)
        with self._recurrence_lock:
            head = self._head
        network_pass = self._network_pass(inputs, head)
        with self._recurrence_lock:
            if self._head is head:  # no finish() rewound it meanwhile
                self._head = network_pass.recurrence(next(self._identities))
                network_pass.identity = self._head.identity
        return network_pass

    def prepare_next(self) -> None:
        """Run now what the next frame's network step needs of this one, between frames.

        The bottom-up pass of the frame begun last and the next frame's top-down pass need no
        image of the next frame (:mod:`sganvo_ros.vo.network_pass`): the node calls this once a
        frame is handed on, so the next one waits for its generators alone. Optional: what
        was not run ahead runs when the next frame begins, to the same result.
        """
        with self._recurrence_lock:
            head = self._head
        head.ahead.hidden(self._resets_after(head.frames_in_window))

    def _resets_after(self, frames_in_window: int) -> bool:
        """Whether the reset policy zeroes the state before the frame after this many."""
        return self.reset_every > 0 and frames_in_window == self.reset_every

    def _network_pass(self, inputs: FrameInputs, recurrence: Recurrence) -> NetworkPass:
        """Fit the frame to the network's size and run the network after ``recurrence``."""
        start = time.perf_counter()
        fit = self._fit(inputs.left)  # the only place images and K are brought to that size
        k_net = self._k_tensor(fit.intrinsics(inputs.intrinsics))
        left_small = fit.image(inputs.left)
        right_small = None if inputs.right is None else fit.image(inputs.right)
        left_t = self._to_tensor(left_small)
        right_t = None if right_small is None else self._to_tensor(right_small)
        base = self.config.default_baseline if inputs.baseline is None else float(inputs.baseline)
        view = self._wider_view(fit, inputs.left, inputs.right, inputs.intrinsics) or (
            AlignmentView(left_small, right_small, left_t, k_net, 1.0)
        )
        stereo = None
        if right_small is not None and self.config.stereo_depth:
            fusion = self._prepare_stereo_fusion(
                float(k_net[0, 0]) * base, view.scale, view.enlargement(fit)
            )
            job = (self._measure, fusion, self.alignment_fusion, view, left_small, k_net, base)
            if self.config.stereo_beside_network:
                stereo = self._stereo_thread().submit(*job)
            else:
                stereo = _Done(*job)
        frames = recurrence.frames_in_window
        hidden_reset = self._resets_after(frames)
        with torch.inference_mode():
            hidden = recurrence.ahead.hidden(hidden_reset)  # made ahead by prepare_next()
            previous_image = recurrence.ahead.state().previous_image
            baseline_t = torch.tensor([base], dtype=torch.float32, device=self.device)
            output = self.network.generate(
                left_t, hidden, previous_image, k_net[None], baseline_t, finest_only=True
            )

        def state_after() -> SGANVOState:
            return self.network.bottom_up(left_t, output, k_net[None], hidden)[1]

        return NetworkPass(
            inputs=inputs,
            after=recurrence.identity,
            fit=fit,
            view=view,
            stereo=stereo,
            k_net=k_net,
            left_t=left_t,
            right_t=right_t,
            baseline=base,
            hidden_reset=hidden_reset,
            first=recurrence.stamp_ns is None,
            output=output,
            ahead=RecurrenceAhead(self.network, state_after),
            frames_in_window=1 if hidden_reset else frames + 1,
            seconds=time.perf_counter() - start,
        )

    def finish(self, network_pass: NetworkPass) -> OdometryEstimate:
        """Align a frame :meth:`begin` ran the network on, the second half of :meth:`step`.

        Frames are finished in the order they were begun. The frame's stamp must follow
        the last kept frame's (:class:`OdometerInputError` otherwise).
        """
        inputs = network_pass.inputs
        stamp_ns = inputs.stamp_ns
        self._check_stamp(stamp_ns)
        if network_pass.after != self._kept.identity:
            # it continued a frame that was not kept, or a reset came in between
            network_pass = self._network_pass(inputs, self._kept)
        fit, k_net, base = network_pass.fit, network_pass.k_net, network_pass.baseline
        left_t, right_t = network_pass.left_t, network_pass.right_t
        hidden_reset, first = network_pass.hidden_reset, network_pass.first
        out = network_pass.output
        with torch.inference_mode():
            disparity, depth, measured, measured_px = out.disparities[0], out.depth, None, None
            view = network_pass.view
            fx_baseline = float(view.intrinsics[0, 0]) * base  # the aligned view's px m
            enlargement = view.enlargement(fit)
            if network_pass.stereo is not None:
                measurement = network_pass.stereo.result()
                measured_px = measurement.alignment_px
                measured = float(np.isfinite(measured_px).mean())
                disparity = self._fuse_stereo(measurement, disparity)
                fx = k_net[0, 0].reshape(1, 1, 1, 1)
                depth = disparity_to_depth(disparity * self.network_width, fx, base)
            residual = None if right_t is None else stereo_residual(left_t, right_t, disparity)
            motion, refinement, backward, t_key_cur = out.t_prev_cur[0], None, None, None
            alignment_depth = self._alignment_depth(view, disparity, measured_px, measured, base)
            # a reconfigured align_width changes the view's size: that one frame is not refined
            if not first and self._previous_view.shape == view.image.shape:
                refinement, backward, motion, t_key_cur = self._align(
                    view, alignment_depth, motion, residual, fx_baseline
                )
        self._check_finite(stamp_ns, motion, out.t_prev_cur[0], depth, out.depth)
        lost_reason = self._lost_reason(residual, refinement)
        held = first or lost_reason is not None  # no motion enters the pose chains
        previous_stamp_ns = self._kept.stamp_ns
        with self._recurrence_lock:
            identity = network_pass.identity  # None for a pass redone here
            if lost_reason is None:
                self._kept = network_pass.recurrence(
                    next(self._identities) if identity is None else identity
                )
            if identity is None or lost_reason is not None:
                self._head = self._kept  # the next begin() continues the kept frame
        if lost_reason is None:
            self._previous_view = view.image
            self._previous_depth = alignment_depth
            self._last_motion = None if first else motion.float()
        t_prev_cur = np.eye(4) if held else rigid_float64(motion)
        network_t_prev_cur = np.eye(4) if held else rigid_float64(out.t_prev_cur[0])
        self._network_pose = self._network_pose @ network_t_prev_cur
        depth_m = depth[0, 0].float().cpu().numpy()
        if first:
            covariance, covariance_source = _StepCovariance(np.zeros((6, 6))), "first"
        elif lost_reason is not None:
            covariance, covariance_source = _StepCovariance(LOST_VARIANCE * np.eye(6)), "lost"
        else:
            key_cur = None if t_key_cur is None else rigid_float64(t_key_cur)
            covariance = self._step_covariance(
                t_prev_cur,
                refinement,
                backward,
                residual,
                key_cur,
                fx_baseline,
                enlargement,
                self.config.stereo_noise(float(k_net[0, 0]) * base, enlargement),
            )
            covariance_source = "fixed" if covariance.step_terms is None else "alignment"
            if covariance.key is None:
                self._pose_covariance = compose_covariance(
                    self._pose_covariance, self._pose, covariance.step, t_prev_cur
                )
            else:
                keyframe = self._keyframe
                self._pose_covariance = compose_covariance(
                    keyframe.pose_covariance, keyframe.pose, covariance.key, key_cur
                )
        self._pose = self._pose @ t_prev_cur
        if lost_reason is None:
            self._follow_keyframe(view, t_key_cur, alignment_depth, covariance.key_terms)
        dt_s = None if first else (stamp_ns - previous_stamp_ns) * 1e-9
        estimate = OdometryEstimate(
            index=self._index,
            stamp_ns=int(stamp_ns),
            t_odom_cam=self._pose.copy(),
            t_prev_cur=t_prev_cur,
            dt_s=dt_s,
            depth=depth_m,
            intrinsics=k_net.double().cpu().numpy(),
            input_crop=fit.crop,
            stereo_residual=residual,
            photometric_residual=None if refinement is None else refinement.residual,
            lost_reason=lost_reason,
            stereo_measured=measured,
            step_covariance=covariance.step,
            covariance_source=covariance_source,
            step_covariance_terms=covariance.step_terms,
            pose_covariance=self._pose_covariance.copy(),
            hidden_reset=hidden_reset,
            network_t_prev_cur=network_t_prev_cur,
            network_t_odom_cam=self._network_pose.copy(),
            network_depth=depth_m if depth is out.depth else out.depth[0, 0].float().cpu().numpy(),
            covariance_gain=covariance.gain,
            two_way_disagreement=covariance.disagreement,
            gap_covariance=covariance.gap,
        )
        self._index += 1
        return estimate

    def _lost_reason(
        self, stereo: float | None, refinement: RefinementResult | None
    ) -> str | None:
        """Why no motion explains this frame, naming the limit it passed; None when tracking."""
        cfg = self.config
        if stereo is not None and stereo > cfg.lost_stereo_residual:
            limit = cfg.lost_stereo_residual
            return f"stereo residual {stereo:.3f} > lost_stereo_residual {limit:g}"
        if refinement is None:
            return None
        if refinement.residual > cfg.lost_photometric_residual:
            return (
                f"photometric residual {refinement.residual:.3f} > lost_photometric_residual "
                f"{cfg.lost_photometric_residual:g}"
            )
        if refinement.end_cost > cfg.lost_cost_growth * refinement.start_cost:
            return (
                f"refinement diverged: photometric cost {refinement.start_cost:.2g} -> "
                f"{refinement.end_cost:.2g} (> lost_cost_growth {cfg.lost_cost_growth:g} x)"
            )
        return None

    def _check_finite(self, stamp_ns: int, *outputs: torch.Tensor) -> None:
        if all(bool(torch.isfinite(t).all()) for t in outputs):
            return
        self.failed_frames += 1
        raise FrameFailure(
            f"frame at {stamp_ns} ns gave a non-finite motion or depth; holding the last pose"
        )

    def _prepare_stereo_fusion(
        self, fx_baseline_px: float, scale: float, enlargement: float
    ) -> StereoDepthFusion:
        """Build the matchers the config names for this rig and alignment view, once.

        The alignment's own (``alignment_matcher``) goes in ``alignment_fusion``, None when
        it is the depth image's.
        """
        config = self.config.stereo(fx_baseline_px)
        self.stereo_pair = stereo_pair(fx_baseline_px)
        search_px = self.max_disparity_px * scale
        fusion = self.stereo_fusion
        if fusion is None or fusion.config != config or fusion.max_disparity_px != search_px:
            fusion = self.stereo_fusion = StereoDepthFusion(search_px, config)
        aligned = self.config.alignment_stereo(fx_baseline_px, enlargement)
        alignment = self.alignment_fusion
        if aligned == config:
            self.alignment_fusion = None
        elif alignment is None or alignment.config != aligned or (
            alignment.max_disparity_px != search_px
        ):
            self.alignment_fusion = StereoDepthFusion(search_px, aligned)
        return fusion

    def _stereo_thread(self) -> ThreadPoolExecutor:
        """Return the one thread ``stereo_beside_network`` matches in, frames in order."""
        if self._stereo_executor is None:
            self._stereo_executor = ThreadPoolExecutor(1, thread_name_prefix="vo_stereo")
        return self._stereo_executor

    def _measure(
        self,
        fusion: StereoDepthFusion,
        alignment_fusion: StereoDepthFusion | None,
        view: AlignmentView,
        left_small: np.ndarray,
        k_net: torch.Tensor,
        baseline: float,
    ) -> StereoMeasurement:
        """Match the view's pair, fit the ground floor, and choose the alignment's matches.

        ``alignment_fusion``: the alignment's own matcher, or None. All of it needs the
        images alone, so it may run beside the network.
        """
        view_px = fusion.measure(view.left, view.right)
        aligned = fusion if alignment_fusion is None else alignment_fusion
        alignment_px = view_px if aligned is fusion else aligned.measure(view.left, view.right)
        size = (self.network_width, self.network_height)
        network_px = view_px if view_px.shape[::-1] == size else shrink_disparity(view_px, size)
        floor = None
        if self.config.ground_floor:
            k = k_net.double().cpu().numpy()
            floor = GroundFloor.of_frame(
                network_px,
                left_small.mean(axis=2, dtype=np.float32),  # grey, 0-255
                k,
                float(k[0, 0]) * baseline,
                self.config.ground_floor_texture,
            )
        if (
            floor is not None
            and self.config.ground_floor_alignment
            and aligned.config.matcher == "semi-global"  # block leaves weak texture unmatched
            and alignment_px.shape == network_px.shape  # the ground's view, the network's
        ):
            alignment_px = floor.hold_matches(alignment_px)
        return StereoMeasurement(view_px, network_px, floor, alignment_px)

    def _fuse_stereo(
        self, measurement: StereoMeasurement, disparity: torch.Tensor
    ) -> torch.Tensor:
        """Return the network's disparity corrected by the measurement (at the network's size).

        As a fraction of the width, kept in the network's range; held at the ground's
        (``ground_floor``) where the match cannot be trusted.
        """
        network_px = disparity[0, 0].float().cpu().numpy() * self.network_width
        fused_px = self.stereo_fusion.fill(measurement.network_px, network_px)
        if measurement.floor is not None:
            fused_px = measurement.floor.hold(fused_px)
        fused_px = np.clip(fused_px, self.min_disparity_px, self.max_disparity_px)
        return torch.from_numpy(fused_px / self.network_width).to(disparity)[None, None]

    def _wider_view(
        self, fit: InputFit, left: np.ndarray, right: np.ndarray | None, intrinsics: np.ndarray
    ) -> AlignmentView | None:
        """Return the wider view ``align_width`` asks for, or None for the network's input.

        The network's input (the default) is what stereo matching and the alignment see
        unless ``align_width`` exceeds the network's width.
        """
        wide = alignment_fit(fit, self.config.align_width)
        if wide is None:
            return None
        left_wide = wide.image(left)
        right_wide = None if right is None else wide.image(right)
        k_wide = self._k_tensor(wide.intrinsics(intrinsics))
        scale = wide.size[0] / self.network_width
        return AlignmentView(left_wide, right_wide, self._to_tensor(left_wide), k_wide, scale)

    def _alignment_depth(
        self,
        view: AlignmentView,
        disparity: torch.Tensor,
        measured_px: np.ndarray | None,
        measured: float | None,
        baseline: float,
    ) -> torch.Tensor:
        """Return the depth to align under, at the view's size.

        The measured pixels ``measured_px`` alone (inf elsewhere), unless
        ``refine_on_measured`` is off, stereo is off (``measured``, their fraction, is None),
        or it measured too little of the frame to align on (``MIN_ALIGNMENT_MEASURED``):
        then ``disparity`` (the fused or the network's, a fraction of the width), filled by
        the network.
        """
        fx = view.intrinsics[0, 0]
        if (
            measured is not None
            and self.config.refine_on_measured
            and measured >= MIN_ALIGNMENT_MEASURED
        ):
            low, high = self.min_disparity_px * view.scale, self.max_disparity_px * view.scale
            measured = torch.from_numpy(np.clip(measured_px, low, high)).to(self.device)
            depth = torch.where(torch.isfinite(measured), fx * baseline / measured, math.inf)
            return depth[None, None]
        size = view.image.shape[-2:]
        if disparity.shape[-2:] != size:
            disparity = F.interpolate(disparity, size=size, mode="bilinear", align_corners=False)
        return disparity_to_depth(disparity * size[1], fx.reshape(1, 1, 1, 1), baseline)

    def _k_tensor(self, intrinsics: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(intrinsics, dtype=torch.float32).to(self.device)

    def _to_tensor(self, image: np.ndarray) -> torch.Tensor:
        """``[h, w, 3]`` uint8 -> the network's ``[1, 3, h, w]`` float input in [0, 1]."""
        tensor = torch.from_numpy(np.ascontiguousarray(image)).to(self.device)
        return tensor.permute(2, 0, 1)[None].float().div_(255.0)

    def _fit(self, image: np.ndarray) -> InputFit:
        """How this input size reaches the network (``input_fit``); the same for every frame."""
        height, width = image.shape[:2]
        network_size = (self.network_width, self.network_height)
        return InputFit.choose((width, height), network_size, self.config.input_fit)

    def _align(
        self,
        view: AlignmentView,
        depth: torch.Tensor,
        start: torch.Tensor,
        stereo: float | None,
        fx_baseline: float,
    ) -> tuple[RefinementResult, RefinementResult | None, torch.Tensor, torch.Tensor | None]:
        """Refine the network's motion ``start``: against the keyframe, else the last frame.

        ``fx_baseline``: the rig's ``f_x b`` in the view's pixels, for the depth-noise weights.

        Returns the alignment, the one backwards (None unless it ran and was kept), the
        frame's motion ``T_prev_cur`` and ``T_key_cur`` (None when the keyframe did not carry
        the frame: then this frame becomes the next keyframe). The keyframe's alignment
        counts only when it is kept and not lost; otherwise the frame is aligned to the
        previous one, as without keyframes. An alignment to the previous frame is also run
        backwards when ``alignment_directions`` asks for it (:meth:`_align_backwards`).
        """
        blur_px = 0.0
        if self._slow_motion:  # against the warp's pixel locking at sub-pixel flow
            blur_px = min(MAX_BLUR_PX, self.config.slow_blur_px * view.scale)
        config = replace(
            self.refinement,
            levels=self.refinement.levels + view.extra_levels,
            depth_noise_px=self.config.depth_noise_px(fx_baseline / view.scale),
            occlusion_disparity_px=self.config.occlusion_px(fx_baseline / view.scale),
            blur_px=blur_px,
        )
        last = self._last_motion if self.config.try_last_motion else None
        others = _starts_without_a_last_motion(start) if last is None else [last]
        keyframe = self._keyframe
        if keyframe is not None and keyframe.image.shape == view.image.shape:
            t_key_prev = keyframe.t_key_prev
            # the previous frame's depth while it is the keyframe; an older one's is not kept
            key_depth = self._previous_depth if keyframe.image is self._previous_view else None
            guesses = [t_key_prev @ m.double() for m in [start, *others]]
            result = refine_motion(
                keyframe.image,
                view.image,
                depth,
                guesses[0],
                view.intrinsics,
                config,
                guesses[1:],
                still=t_key_prev,
                fx_baseline=fx_baseline,
                source_depth=key_depth,
            )
            tracked = result.kept and self._lost_reason(stereo, result) is None
            if keyframe.frames == 0:  # the keyframe is the previous frame
                backward, motion = self._align_backwards(
                    view, depth, config, result, stereo, fx_baseline
                )
                return result, backward, motion, motion if tracked else None
            if tracked:
                return result, None, torch.linalg.inv(t_key_prev) @ result.motion, result.motion
        result = refine_motion(
            self._previous_view,
            view.image,
            depth,
            start,
            view.intrinsics,
            config,
            others,
            fx_baseline=fx_baseline,
            source_depth=self._previous_depth,
        )
        backward, motion = self._align_backwards(view, depth, config, result, stereo, fx_baseline)
        return result, backward, motion, None

    def _align_backwards(
        self,
        view: AlignmentView,
        depth: torch.Tensor,
        config: RefinementConfig,
        forward: RefinementResult,
        stereo: float | None,
        fx_baseline: float,
    ) -> tuple[RefinementResult | None, torch.Tensor]:
        """Align the previous frame to this one too, if asked; return it and the motion.

        The motion is the midpoint of both directions (:mod:`sganvo_ros.vo.two_way`) when
        the alignment backwards ran, was kept and is not lost, else ``forward``'s. It starts
        from the inverse of ``forward``'s motion, under the previous frame's depth, with
        ``BACKWARD_ITERATIONS`` steps a level below full size; ``depth``, this frame's, hides
        the previous frame's points behind its nearer surfaces (``refine_occlusion_px``).
        """
        fx_baseline_net = fx_baseline / view.scale
        if (
            not forward.kept
            or self._lost_reason(stereo, forward) is not None
            or not self.config.aligns_both_ways(fx_baseline_net)
            or self._previous_depth is None
            or self._previous_depth.shape[-2:] != view.image.shape[-2:]
        ):
            return None, forward.motion
        iterations = min(config.iterations, BACKWARD_ITERATIONS)
        backward = refine_motion(
            view.image,
            self._previous_view,
            self._previous_depth,
            torch.linalg.inv(forward.motion),
            view.intrinsics,
            replace(config, iterations=iterations),
            fx_baseline=fx_baseline,
            source_depth=depth,
        )
        if not backward.kept or self._lost_reason(stereo, backward) is not None:
            return None, forward.motion
        inverted = torch.linalg.inv(backward.motion.double()).cpu().numpy()
        both = midpoint(forward.motion.double().cpu().numpy(), inverted)
        return backward, torch.from_numpy(both).to(forward.motion)

    def _follow_keyframe(
        self,
        view: AlignmentView,
        t_key_cur: torch.Tensor | None,
        depth: torch.Tensor | None,
        key_terms: CovarianceTerms | None,
    ) -> None:
        """After a tracked frame: keep the keyframe, or take this frame as the new one.

        ``key_terms``: the covariance terms of ``t_key_cur``'s alignment, which the next
        frame's step carries as its previous frame's error (:func:`step_from_keyframe`).

        Also note whether the camera moves slowly, for the next frame's alignment
        (``slow_blur_px``): the keyframe carried this frame, or it had carried one before.
        """
        limit = self.config.keyframe_max_flow_px
        keyframe = self._keyframe
        self._slow_motion = False
        if limit > 0 and t_key_cur is not None and keyframe is not None:
            flow = mean_flow_px(depth, t_key_cur, view.intrinsics, self.refinement.max_depth_m)
            carried = flow / view.scale <= limit
            self._slow_motion = carried or keyframe.frames > 0
            if carried:
                keyframe.t_key_prev = t_key_cur.double()
                keyframe.key_prev_terms = key_terms
                keyframe.frames += 1
                return
        self._keyframe = Keyframe.at(view.image, self._pose, self._pose_covariance)

    def _step_covariance(
        self,
        t_prev_cur: np.ndarray,
        refinement: RefinementResult | None,
        backward: RefinementResult | None,
        residual: float | None,
        t_key_cur: np.ndarray | None,
        fx_baseline: float,
        enlargement: float,
        noise: StereoNoise,
    ) -> _StepCovariance:
        """Return the step's covariance, that of ``T_key_cur``, their terms, the gain and the gap.

        The alignment's of a kept refinement (of ``T_key_cur`` when the keyframe carried
        the frame, the step's then carrying the previous frame's alignment against the
        keyframe too; ``fx_baseline`` of the aligned view in px m, ``enlargement`` its width
        over the camera crop's), with the alignment
        ``backward`` when it ran (:func:`~sganvo_ros.vo.two_way.midpoint_terms`), times the
        gain of the two-way disagreements so far, plus the frame's own gap when its two
        directions disagree beyond ``covariance_gap_threshold``
        (:mod:`~sganvo_ros.vo.covariance_gain`); else the fixed fallback.
        """
        cfg = self.config
        if refinement is None or not refinement.kept or refinement.normal_matrix is None:
            return _StepCovariance(fixed_step_covariance(cfg, residual))
        aligned = t_prev_cur if t_key_cur is None else t_key_cur
        # the step's or T_key_cur's
        aligned_terms = alignment_terms(refinement, aligned, fx_baseline, enlargement)
        frame_disagreement, gap = None, None
        if backward is not None and backward.normal_matrix is not None:
            t_cur_prev = np.linalg.inv(aligned)
            backward_terms = alignment_terms(backward, t_cur_prev, fx_baseline, enlargement)
            inverted = tuple(inverse_step_covariance(c, t_cur_prev) for c in backward_terms)
            forward_motion = rigid_float64(refinement.motion)
            backward_motion = np.linalg.inv(rigid_float64(backward.motion))
            frame_disagreement = disagreement(
                forward_motion,
                calibrated_covariance(*aligned_terms, cfg.covariance_scale, noise),
                backward_motion,
                calibrated_covariance(*inverted, cfg.covariance_scale, noise),
            )
            self._disagreements.record(frame_disagreement, cfg.covariance_gain_window)
            aligned_terms = midpoint_terms(aligned_terms, inverted)
            gap = gap_covariance(
                forward_motion, backward_motion, frame_disagreement, cfg.covariance_gap_threshold
            )
        gain = self._disagreements.gain(cfg.covariance_gain_reference)
        aligned_terms = tuple(gain * term for term in aligned_terms)
        aligned_covariance = calibrated_covariance(*aligned_terms, cfg.covariance_scale, noise)
        if gap is not None:
            aligned_covariance = aligned_covariance + gap
        if t_key_cur is None:
            return _StepCovariance(
                aligned_covariance, None, aligned_terms, None, gain, frame_disagreement, gap
            )
        t_key_prev = rigid_float64(self._keyframe.t_key_prev)
        previous_terms = self._keyframe.key_prev_terms or (None,) * len(aligned_terms)
        step_terms = tuple(
            step_from_keyframe(current, t_key_cur, previous, t_key_prev)
            for current, previous in zip(aligned_terms, previous_terms, strict=True)
        )
        step = calibrated_covariance(*step_terms, cfg.covariance_scale, noise)
        if gap is not None:  # of T_key_cur: the step's, moved into the previous frame's axes
            gap = step_from_keyframe(gap, t_key_cur, None, t_key_prev)
            step = step + gap
        return _StepCovariance(
            step, aligned_covariance, step_terms, aligned_terms, gain, frame_disagreement, gap
        )

    def _check_inputs(self, left, right, intrinsics, baseline) -> None:
        for name, image in (("left", left), ("right", right)):
            if image is None and name == "right":
                continue
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
                raise OdometerInputError(f"{name} image must be a uint8 numpy array")
            if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < 2:
                raise OdometerInputError(
                    f"{name} image must be [H, W, 3] RGB with H, W >= 2, got {image.shape}"
                )
        if right is not None and right.shape != left.shape:
            raise OdometerInputError(
                f"left image {left.shape[1]}x{left.shape[0]} and right image "
                f"{right.shape[1]}x{right.shape[0]} differ in size"
            )
        k = np.asarray(intrinsics, dtype=np.float64)
        if k.shape != (3, 3) or not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise OdometerInputError(f"intrinsics must be a finite 3x3 K with fx, fy > 0: {k}")
        if baseline is not None and not (math.isfinite(baseline) and baseline > 0):
            raise OdometerInputError(f"baseline must be a positive number of metres: {baseline}")

    def _check_stamp(self, stamp_ns: int) -> None:
        last = self._kept.stamp_ns
        if last is not None and stamp_ns <= last:
            raise OdometerInputError(
                f"stamp {stamp_ns} ns does not follow the previous {last} ns; "
                "call reset() to start a new sequence"
            )


def alignment_terms(
    refinement: RefinementResult,
    aligned: np.ndarray,
    fx_baseline: float,
    enlargement: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return an alignment's covariance terms at unit factors: photometric, depth, offset.

    ``aligned``: the transform it estimated, ``[4, 4]``; ``fx_baseline``: of the aligned view
    (px m); ``enlargement``: the view's width over the camera crop's, whose
    :func:`~sganvo_ros.vo.covariance.disparity_noise_gain` the depth terms carry. What
    :func:`~sganvo_ros.vo.covariance.calibrated_covariance` combines.
    """
    normal_matrix = refinement.normal_matrix.cpu().numpy()
    photometric = alignment_covariance(normal_matrix, refinement.residual_variance, aligned)
    offset = refinement.depth_offset_sensitivity.cpu().numpy()
    disparity_stddev = disparity_noise_gain(enlargement) / fx_baseline
    depth_terms = (
        alignment_covariance(
            normal_matrix,
            0.0,
            aligned,
            depth_sensitivity=sensitivity,
            disparity_variance=disparity_stddev**2,
        )
        for sensitivity in (refinement.depth_sensitivity.cpu().numpy(), np.outer(offset, offset))
    )
    return (photometric, *depth_terms)


def stereo_residual(left: torch.Tensor, right: torch.Tensor, disparity: torch.Tensor) -> float:
    """Mean ``|I_left(u, v) - I_right(u - d, v)|`` over pixels whose match lies in the image.

    ``left``/``right``: ``[1, 3, H, W]`` in [0, 1]; ``disparity``: ``[1, 1, h, w]`` as a
    fraction of the width (the network's output), resized to ``H x W`` if needed.
    """
    _, _, height, width = left.shape
    if disparity.shape[-2:] != (height, width):
        disparity = F.interpolate(disparity, size=(height, width), mode="bilinear")
    u = torch.arange(width, dtype=left.dtype, device=left.device).view(1, 1, width)
    v = torch.arange(height, dtype=left.dtype, device=left.device).view(1, height, 1)
    u_right = u - disparity[:, 0] * width
    v_norm = (2.0 * v / (height - 1) - 1.0).expand_as(u_right)
    grid = torch.stack([2.0 * u_right / (width - 1) - 1.0, v_norm], dim=-1)
    warped = F.grid_sample(right, grid, mode="bilinear", align_corners=True)
    inside = (u_right >= 0).unsqueeze(1).to(left.dtype)
    error = ((left - warped).abs().mean(1, keepdim=True) * inside).sum()
    return float(error / inside.sum().clamp_min(1.0))
