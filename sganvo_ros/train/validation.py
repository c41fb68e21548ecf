"""Validation on held-out drives, through the :class:`~sganvo_ros.vo.odometer.Odometer`.

The odometer is the one inference path users get (the node and ``sganvo-eval`` step it), so
validation scores exactly what a user would: the model run frame by frame over the whole drive
with the paper's state resets, poses chained, depth at the network size. Each pass scores two
paths side by side (:data:`PATHS`): the network alone, the paper's method, which picks
``best.pt`` by default, and the odometer around it, so a good composite can never hide a
network that stopped following the motion. Trajectories are
scored with the evaluation package (KITTI devkit ``t_rel``/``r_rel``, ATE, snippet ATE);
where the source has ground-truth depth (a KITTI folder's ``depth_2``) the Eigen-protocol depth
metrics are added. Results pool over all drives: segment errors and frames count, not drives.
With ``validation.reversal_every`` the network alone also runs every k-th pair backwards
(:mod:`sganvo_ros.evaluate.reversal`): whether it reads the motion or guesses it from the scene.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import islice

import numpy as np
import torch

from sganvo_ros.data.bag_reader import StereoBagReader
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.stereo_source import open_stereo_source
from sganvo_ros.evaluate.depth import DepthEvalConfig, evaluate_depth_map
from sganvo_ros.evaluate.motion import MotionAgreement, motion_agreement
from sganvo_ros.evaluate.reversal import ReversalAgreement, reversal_agreement
from sganvo_ros.evaluate.snippets import SnippetEvaluation, snippet_ate_matched
from sganvo_ros.evaluate.trajectory import (
    OdometryEvalConfig,
    SequenceEvaluation,
    TrajectoryError,
    evaluate_matched,
    match_trajectories,
    pooled_metrics,
)
from sganvo_ros.model import SGANVO
from sganvo_ros.train.config import TrainConfig
from sganvo_ros.vo.network_input import cropped
from sganvo_ros.vo.odometer import FrameFailure, Odometer, OdometerConfig

LOGGER = logging.getLogger(__name__)


# The two inference paths validation scores, from one pass over each drive: the network
# alone (the paper's method: its own motion chained, its own depth) and the odometer as
# ``validation.odometer`` configures it (the network plus refinement, and fusion if on).
PATHS = ("network", "odometer")
# float32: the network's validation figures, and so best.pt, the same on every machine
NETWORK_ALONE = OdometerConfig(
    refine_iterations=0, stereo_depth=False, network_precision="float32"
)


@dataclass
class DriveResult:
    """What one held-out drive gave one path: its trajectory score and per-image depth metrics."""

    name: str
    trajectory: SequenceEvaluation | None = None
    snippets: SnippetEvaluation | None = None
    motion: MotionAgreement | None = None
    depth: list[dict[str, float]] = field(default_factory=list)
    failed_frames: int = 0  # frames the odometer refused as non-finite; left out of scores
    reversal: ReversalAgreement | None = None  # the network alone's pairs run both ways


def _score_trajectory(
    result: DriveResult,
    gt_numbers: list[int],
    gt_poses: list[np.ndarray],
    numbers: list[int],
    estimates: list[np.ndarray],
    snippet_length: int,
) -> None:
    if len(gt_poses) < 2:
        return
    try:
        matched = match_trajectories(
            np.asarray(gt_numbers),
            np.stack(gt_poses),
            np.asarray(numbers),
            np.stack(estimates),
            name=result.name,
        )
        result.trajectory = evaluate_matched(matched, OdometryEvalConfig())
        result.motion = motion_agreement(matched)
        if len(matched.gt_index) >= snippet_length:
            result.snippets = snippet_ate_matched(matched, snippet_length)
    except TrajectoryError as err:
        LOGGER.warning("validation drive %s: trajectory not scored (%s)", result.name, err)


def run_drive(
    model: SGANVO,
    frames: Iterable[StereoFrame],
    name: str,
    device: torch.device,
    depth_of: Callable[[int], np.ndarray | None] | None = None,
    snippet_length: int = 5,
    odometer_config: OdometerConfig | None = None,
    reversal_every: int = 0,
) -> dict[str, DriveResult]:
    """Step the odometer over ``frames``; score both :data:`PATHS` against the ground truth.

    ``depth_of(position)`` returns the ground-truth depth of the ``position``-th frame
    (or None); without it no depth metrics are computed. ``reversal_every`` > 0 keeps the
    frames and runs every such pair forwards and backwards through the network alone.
    """
    config = odometer_config or OdometerConfig(network_precision="float32")
    odometer = Odometer(model, config=config, device=str(device))
    numbers: list[int] = []
    estimates: dict[str, list[np.ndarray]] = {path: [] for path in PATHS}
    results = {path: DriveResult(name=name) for path in PATHS}
    gt_numbers, gt_poses = [], []
    kept: list[StereoFrame] = []
    depth_config = DepthEvalConfig()
    for position, frame in enumerate(frames):
        if reversal_every > 0:
            kept.append(frame)
        try:
            estimate = odometer.step(
                frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
            )
        except FrameFailure:
            for result in results.values():
                result.failed_frames += 1
            continue
        numbers.append(frame.index)
        estimates["network"].append(estimate.network_t_odom_cam)
        estimates["odometer"].append(estimate.t_odom_cam)
        if frame.gt_pose is not None:
            gt_numbers.append(frame.index)
            gt_poses.append(frame.gt_pose)
        gt_depth = depth_of(position) if depth_of is not None else None
        if gt_depth is None:
            continue
        gt_depth = cropped(gt_depth, estimate.input_crop)  # what the network saw
        for path, depth in (("network", estimate.network_depth), ("odometer", estimate.depth)):
            scored = evaluate_depth_map(gt_depth, depth, depth_config, f"{name}:{position}")
            if scored is not None:
                results[path].depth.append(scored.metrics)
    for path in PATHS:
        _score_trajectory(
            results[path], gt_numbers, gt_poses, numbers, estimates[path], snippet_length
        )
    if reversal_every > 0:
        results["network"].reversal = _reversal(model, kept, name, device, reversal_every)
    return results


def _reversal(
    model: SGANVO, frames: list[StereoFrame], name: str, device: torch.device, every: int
) -> ReversalAgreement | None:
    """Run the network alone on every ``every``-th pair both ways; None without poses."""
    if len(frames) < 2 or any(frame.gt_pose is None for frame in frames):
        LOGGER.warning("validation drive %s: no reversal figures (needs poses)", name)
        return None
    odometer = Odometer(model, config=NETWORK_ALONE, device=str(device))
    poses = np.stack([frame.gt_pose for frame in frames])
    try:
        return reversal_agreement(odometer, frames, poses, every=every)
    except FrameFailure as err:  # the main pass counted the frame: never a best.pt
        LOGGER.warning("validation drive %s: no reversal figures (%s)", name, err)
        return None


def pool_results(results: list[DriveResult]) -> dict[str, float]:
    """Pool drives into the validation scalars (undefined metrics are left out).

    ``failed_frames`` is always there: scores cover only the frames that succeeded, so a
    network that fails on most frames must show it beside its (flattering) scores.
    """
    metrics: dict[str, float] = {"failed_frames": float(sum(r.failed_frames for r in results))}
    evaluations = [r.trajectory for r in results if r.trajectory is not None]
    if evaluations:
        pooled = pooled_metrics(evaluations)
        for key, name in (
            ("t_rel_percent", "t_rel"),
            ("r_rel_deg_per_100m", "r_rel"),
            ("ate_m", "ate"),
            ("rpe_trans_m", "rpe_trans"),
            ("rpe_rot_deg", "rpe_rot"),
        ):
            if pooled.get(key) is not None:
                metrics[name] = float(pooled[key])
    motions = [r.motion for r in results if r.motion is not None]
    if motions:
        agreement = MotionAgreement.pool(motions).to_dict()
        for key, name in (("yaw_correlation", "yaw_corr"), ("speed_error_percent", "speed_err")):
            if agreement[key] is not None:
                metrics[name] = float(agreement[key])
    reversals = [r.reversal for r in results if r.reversal is not None]
    if reversals:
        figures = ReversalAgreement.pool(reversals).to_dict()
        for key, name in (
            ("reversal_correlation", "reversal_corr"),
            ("motion_yaw_correlation", "motion_yaw_corr"),
            ("appearance_share", "appearance_share"),
        ):
            if figures[key] is not None:
                metrics[name] = float(figures[key])
    snippets = [r.snippets for r in results if r.snippets is not None]
    if snippets:
        pooled_snippets = SnippetEvaluation.pool(snippets).to_dict()
        if pooled_snippets["ate_mean_m"] is not None:
            metrics["snippet_ate"] = float(pooled_snippets["ate_mean_m"])
    depth = [m for r in results for m in r.depth]
    if depth:
        for key, name in (
            ("abs_rel", "abs_rel"),
            ("sq_rel", "sq_rel"),
            ("rmse", "rmse"),
            ("a1", "delta_1.25"),
        ):
            values = [m[key] for m in depth if math.isfinite(m[key])]
            if values:
                metrics[name] = float(np.mean(values))
    return metrics


class Validator:
    """Scores a model on the config's held-out bags and KITTI folders."""

    def __init__(self, config: TrainConfig, device: torch.device) -> None:
        self.bags = list(config.data.val_bags)
        self.topics = config.data.topics
        self.tolerance_s = config.data.tolerance_s
        self.kitti = list(config.data.val_kitti)
        self.max_frames = config.validation.max_frames
        self.snippet_length = config.validation.snippet_length
        self.odometer = config.validation.odometer
        self.reversal_every = config.validation.reversal_every
        self.device = device
        # Open every drive now: a missing or damaged one fails before the first iteration.
        for bag in self.bags:
            StereoBagReader(bag, topics=self.topics, tolerance_s=self.tolerance_s)
        for folder in self.kitti:
            KittiSequence(folder.path, folder.sequence)

    def evaluate(self, model: SGANVO) -> dict[str, float]:
        """Return ``PATH/metric`` pooled over every held-out drive (empty without drives)."""
        results: list[dict[str, DriveResult]] = []
        with torch.inference_mode():
            for bag in self.bags:
                source = open_stereo_source(bag, topics=self.topics, tolerance_s=self.tolerance_s)
                frames = islice(source, self.max_frames)
                results.append(
                    run_drive(
                        model,
                        frames,
                        bag,
                        self.device,
                        None,
                        self.snippet_length,
                        self.odometer,
                        self.reversal_every,
                    )
                )
            for folder in self.kitti:
                sequence = KittiSequence(folder.path, folder.sequence)
                frames = islice(sequence.frames(), self.max_frames)
                results.append(
                    run_drive(
                        model,
                        frames,
                        f"{folder.path}:{folder.sequence}",
                        self.device,
                        sequence.depth,
                        self.snippet_length,
                        self.odometer,
                        self.reversal_every,
                    )
                )
        metrics = {}
        for path in PATHS:
            pooled = pool_results([drive[path] for drive in results])
            metrics.update({f"{path}/{name}": value for name, value in pooled.items()})
        return metrics
