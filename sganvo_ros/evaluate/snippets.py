"""Snippet ATE, the SfMLearner protocol of the paper's Table IV.

Every run of ``length`` (5) consecutive frames that the result has is a snippet. Both the
estimate and the ground truth of a snippet are re-expressed relative to its first frame,
the first positions are matched, and the estimate is scaled by the least-squares factor
``sum(gt . est) / sum(est . est)``. The table reports mean and standard deviation over
snippets.

This reproduces ``compute_ate`` of SfMLearner's ``kitti_eval/pose_evaluation_utils.py``,
the script behind the published numbers, including its definition of the per-snippet
error as ``sqrt(sum |e|^2) / n`` (not the RMSE ``sqrt(sum |e|^2 / n)``) and the
population standard deviation. SfMLearner reads snippet files that the network wrote;
here the snippets are cut from one trajectory, which for a chained estimate is the same
relative motion. Snippets with a missing or non-finite frame are skipped and counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sganvo_ros.evaluate.trajectory import (
    MatchedTrajectory,
    TrajectoryError,
    match_pose_files,
)

SNIPPET_LENGTH = 5


@dataclass
class SnippetEvaluation:
    """Snippet ATE of one sequence (or of several pooled)."""

    name: str
    snippet_length: int
    errors: np.ndarray
    skipped: int
    nan_frames: np.ndarray

    def to_dict(self) -> dict:
        has = len(self.errors) > 0
        return {
            "snippet_length": self.snippet_length,
            "snippets": int(len(self.errors)),
            "snippets_skipped_missing": int(self.skipped),
            "nan_poses": len(self.nan_frames),
            "ate_mean_m": float(self.errors.mean()) if has else None,
            "ate_std_m": float(self.errors.std()) if has else None,
        }

    @staticmethod
    def pool(parts: list[SnippetEvaluation]) -> SnippetEvaluation:
        return SnippetEvaluation(
            name="all",
            snippet_length=parts[0].snippet_length,
            errors=np.concatenate([p.errors for p in parts]),
            skipped=sum(p.skipped for p in parts),
            nan_frames=np.concatenate([p.nan_frames for p in parts]),
        )


def snippet_error(gt_positions: np.ndarray, est_positions: np.ndarray) -> float:
    """Return SfMLearner's error of one snippet of ``[n, 3]`` positions."""
    est = est_positions + (gt_positions[0] - est_positions[0])
    energy = float((est**2).sum())
    scale = float((gt_positions * est).sum()) / energy if energy > 0 else 0.0
    residual = est * scale - gt_positions
    return math.sqrt(float((residual**2).sum())) / len(gt_positions)


def snippet_ate_matched(
    matched: MatchedTrajectory, length: int = SNIPPET_LENGTH
) -> SnippetEvaluation:
    """Compute the snippet ATE of a result matched to its ground truth."""
    if length < 2:
        raise TrajectoryError(f"snippet length must be at least 2, got {length}")
    frames = matched.gt_frames[matched.gt_index]
    runs = np.flatnonzero(frames[length - 1 :] - frames[: len(frames) - length + 1] == length - 1)
    errors = np.empty(len(runs))
    for i, start in enumerate(runs):
        window = slice(start, start + length)
        gt = matched.gt_poses[matched.gt_index[window]]
        est = matched.est_poses[window]
        gt_rel = np.linalg.inv(gt[0]) @ gt
        est_rel = np.linalg.inv(est[0]) @ est
        errors[i] = snippet_error(gt_rel[:, :3, 3], est_rel[:, :3, 3])
    possible = max(len(matched.gt_frames) - length + 1, 0)
    return SnippetEvaluation(
        name=matched.name,
        snippet_length=length,
        errors=errors,
        skipped=possible - len(runs),
        nan_frames=matched.nan_frames,
    )


def snippet_ate(
    gt_path: str | Path,
    result_path: str | Path,
    length: int = SNIPPET_LENGTH,
    name: str | None = None,
) -> SnippetEvaluation:
    """Read a ground-truth and a result pose file and compute their snippet ATE."""
    matched = match_pose_files(gt_path, result_path, name)
    return snippet_ate_matched(matched, length)
