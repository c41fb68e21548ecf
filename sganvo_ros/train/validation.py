"""Validation on held-out drives, through the :class:`~sganvo_ros.odometer.Odometer`.

The odometer is the one inference path users get (the node and ``sganvo-eval`` step it), so
validation scores exactly what a user would: the model run frame by frame over the whole drive
with the paper's state resets, poses chained, depth at the network size. Trajectories are
scored with the evaluation package (KITTI devkit ``t_rel``/``r_rel``, ATE, snippet ATE);
where the source has ground-truth depth (a KITTI folder's ``depth_2``) the Eigen-protocol depth
metrics are added. Results pool over all drives: segment errors and frames count, not drives.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from itertools import islice

import numpy as np
import torch

from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.stereo_source import open_stereo_source
from sganvo_ros.evaluate.depth import DepthEvalConfig, evaluate_depth_map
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
from sganvo_ros.odometer import Odometer, OdometerConfig
from sganvo_ros.train.config import TrainConfig

LOGGER = logging.getLogger(__name__)


@dataclass
class DriveResult:
    """What one held-out drive gave: its trajectory evaluation and per-image depth metrics."""

    name: str
    trajectory: SequenceEvaluation | None = None
    snippets: SnippetEvaluation | None = None
    depth: list[dict[str, float]] = field(default_factory=list)


def run_drive(
    model: SGANVO,
    frames: Iterable[StereoFrame],
    name: str,
    device: torch.device,
    depth_of: Callable[[int], np.ndarray | None] | None = None,
    snippet_length: int = 5,
    odometer_config: OdometerConfig | None = None,
) -> DriveResult:
    """Step the odometer over ``frames`` and score it against the frames' ground truth.

    ``depth_of(position)`` returns the ground-truth depth of the ``position``-th frame
    (or None); without it no depth metrics are computed.
    """
    odometer = Odometer(model, config=odometer_config, device=str(device))
    numbers, estimates, gt_numbers, gt_poses, depth = [], [], [], [], []
    depth_config = DepthEvalConfig()
    for position, frame in enumerate(frames):
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        numbers.append(frame.index)
        estimates.append(estimate.t_odom_cam)
        if frame.gt_pose is not None:
            gt_numbers.append(frame.index)
            gt_poses.append(frame.gt_pose)
        gt_depth = depth_of(position) if depth_of is not None else None
        if gt_depth is not None:
            scored = evaluate_depth_map(
                gt_depth, estimate.depth, depth_config, f"{name}:{position}"
            )
            if scored is not None:
                depth.append(scored.metrics)
    result = DriveResult(name=name, depth=depth)
    if len(gt_poses) >= 2:
        try:
            matched = match_trajectories(
                np.asarray(gt_numbers),
                np.stack(gt_poses),
                np.asarray(numbers),
                np.stack(estimates),
                name=name,
            )
            result.trajectory = evaluate_matched(matched, OdometryEvalConfig())
            if len(matched.gt_index) >= snippet_length:
                result.snippets = snippet_ate_matched(matched, snippet_length)
        except TrajectoryError as err:
            LOGGER.warning("validation drive %s: trajectory not scored (%s)", name, err)
    return result


def pool_results(results: list[DriveResult]) -> dict[str, float]:
    """Pool drives into the validation scalars (undefined metrics are left out)."""
    metrics: dict[str, float] = {}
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
        self.device = device

    def evaluate(self, model: SGANVO) -> dict[str, float]:
        """Return the pooled metrics over every held-out drive (empty without drives)."""
        results = []
        with torch.inference_mode():
            for bag in self.bags:
                source = open_stereo_source(bag, topics=self.topics, tolerance_s=self.tolerance_s)
                frames = islice(source, self.max_frames)
                results.append(
                    run_drive(
                        model, frames, bag, self.device, None, self.snippet_length, self.odometer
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
                    )
                )
        return pool_results(results)
