"""KITTI odometry metrics: devkit t_rel and r_rel, ATE and RPE, per sequence and pooled.

The drift metrics follow ``evaluate_odometry.cpp`` of the KITTI odometry development kit,
because that is what the published tables (the paper's Table III) were computed with:

- path length is the cumulative distance along the ground-truth trajectory;
- first frames are taken every 10 frames; for each length 100, 200, ..., 800 m the last
  frame is the first frame whose distance exceeds ``dist[first] + length``; segments with
  no such frame are skipped;
- the segment error is ``inv(inv(P_f) P_l) (inv(G_f) G_l)`` (``P`` estimate, ``G`` ground
  truth); its translation norm and rotation angle are each divided by the length;
- t_rel and r_rel are plain means over all segments, in % and deg/100 m.

ATE is the RMSE of the position residuals after alignment; RPE is the mean over pairs of
adjacent frames of ``inv(inv(G_i) G_i+1) (inv(P_i) P_i+1)``, translation in m and rotation
in deg. Both trajectories are first re-expressed relative to the first estimated frame;
alignment (``alignment.py``) is then fitted on the frames both have and applied before
every metric.

Where the devkit and common re-implementations (kitti-odom-eval above all) differ, this
module follows the devkit:

- Pooling: the devkit's summary is the mean over the segments of all sequences together;
  kitti-odom-eval reports each sequence only. ``pooled`` here is the devkit's
  segment-weighted mean (ATE pooled as one RMSE, RPE as one mean over pairs), not a mean
  of the sequences' means.
- The mean is over segments, not over the per-length means (a different number: there
  are more short segments than long ones). Per-length means are reported separately, as
  the devkit plots them.
- The devkit rejects a result that lacks any frame; it has no rule for missing frames.
  Here, as in kitti-odom-eval, a result may carry frame indices with gaps: segments whose
  first or last frame has no estimate are skipped and counted, path lengths still come
  from the whole ground truth. (kitti-odom-eval re-expresses only the ground-truth frames
  that the result has, so with missing frames its path lengths mix two frames of
  reference unless the first estimated frame's ground truth is the identity; here the
  whole ground truth moves.) RPE uses only adjacent frames that both have estimates,
  where kitti-odom-eval fails on a gap.
- The devkit has no alignment; kitti-odom-eval's ``scale``/``6dof``/``7dof`` are offered
  and, as there, apply to all metrics. ``none`` reproduces the devkit.
- The devkit computes in float32 and takes the angle as ``acos`` of the clamped trace
  term; here float64 and ``atan2(|vee(R - R^T)|, trace - 1)``, the same angle without the
  loss of precision of ``acos`` near zero. Differences are below the printed digits.

Non-finite result poses (a NaN or an infinity, how an estimator marks a frame it failed
on) are never averaged: they are left out like missing frames, counted (``nan_poses``, the
``non-finite`` column) and reported by frame index. Scoring the finite frames keeps what a
partly failed run did measurable, and the count keeps the failures in sight. A result with
no finite pose at all, with a frame that the ground truth lacks (longer than its ground
truth) or with no frame in common is an error naming the file; so is a non-finite
ground-truth pose. Pose files themselves are checked for plausible values on reading
(``sganvo_ros.pose_file``).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sganvo_ros.evaluate.alignment import ALIGNMENTS, Similarity, fit_alignment
from sganvo_ros.pose_file import read_poses

LOG = logging.getLogger(__name__)

SEGMENT_LENGTHS_M = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
FIRST_FRAME_STEP = 10


class TrajectoryError(ValueError):
    """Ground truth and result that cannot be evaluated together; names the files."""


@dataclass
class OdometryEvalConfig:
    """How to score a trajectory; the defaults are the KITTI devkit's."""

    alignment: str = "none"
    segment_lengths_m: tuple[float, ...] = SEGMENT_LENGTHS_M
    first_frame_step: int = FIRST_FRAME_STEP

    def __post_init__(self) -> None:
        if self.alignment not in ALIGNMENTS:
            raise TrajectoryError(
                f"alignment {self.alignment!r} is not one of {', '.join(ALIGNMENTS)}"
            )
        self.segment_lengths_m = tuple(float(x) for x in self.segment_lengths_m)
        if not self.segment_lengths_m or min(self.segment_lengths_m) <= 0:
            raise TrajectoryError("segment lengths must be positive")
        if int(self.first_frame_step) < 1:
            raise TrajectoryError("first_frame_step must be at least 1")

    def to_dict(self) -> dict:
        return {**asdict(self), "segment_lengths_m": list(self.segment_lengths_m)}

    @classmethod
    def from_dict(cls, values: dict) -> OdometryEvalConfig:
        unknown = sorted(set(values) - {"alignment", "segment_lengths_m", "first_frame_step"})
        if unknown:
            raise TrajectoryError(f"unknown odometry evaluation keys: {', '.join(unknown)}")
        return cls(**values)


@dataclass
class MatchedTrajectory:
    """A result matched to its ground truth by frame index.

    Both are expressed relative to the first estimated frame. ``est_poses[k]`` estimates
    ``gt_poses[gt_index[k]]``; results with non-finite poses are left out and listed.
    """

    name: str
    gt_frames: np.ndarray
    gt_poses: np.ndarray
    gt_index: np.ndarray
    est_poses: np.ndarray
    result_frames: int
    nan_frames: np.ndarray


def match_trajectories(
    gt_frames: np.ndarray,
    gt_poses: np.ndarray,
    result_frames: np.ndarray,
    result_poses: np.ndarray,
    name: str = "",
    gt_label: str = "ground truth",
    result_label: str = "result",
) -> MatchedTrajectory:
    """Pair result poses with ground truth by frame index, relative to the first estimate."""
    gt_frames = np.asarray(gt_frames, dtype=np.int64)
    result_frames = np.asarray(result_frames, dtype=np.int64)
    gt_finite = np.isfinite(gt_poses).all(axis=(1, 2))
    if not gt_finite.all():
        bad = gt_frames[~gt_finite][:5].tolist()
        raise TrajectoryError(f"{gt_label}: non-finite ground-truth poses at frames {bad}")
    position = np.searchsorted(gt_frames, result_frames)
    position = np.minimum(position, len(gt_frames) - 1)
    known = gt_frames[position] == result_frames
    if not known.all():
        beyond = result_frames > gt_frames[-1]
        if beyond.any():
            raise TrajectoryError(
                f"{result_label} is longer than its ground truth: it has frame "
                f"{int(result_frames[-1])}, {gt_label} ends at frame {int(gt_frames[-1])}"
            )
        missing = result_frames[~known][:5].tolist()
        raise TrajectoryError(f"{result_label}: frames {missing} are not in {gt_label}")
    finite = np.isfinite(result_poses).all(axis=(1, 2))
    nan_frames = result_frames[~finite]
    if len(nan_frames):
        LOG.warning(
            "%s: %d non-finite poses left out (frames %s%s)",
            result_label,
            len(nan_frames),
            nan_frames[:5].tolist(),
            " ..." if len(nan_frames) > 5 else "",
        )
    if not finite.any():
        raise TrajectoryError(f"{result_label} has no finite pose in common with {gt_label}")
    gt_index = position[finite]
    estimates = result_poses[finite]
    est_relative = np.linalg.inv(estimates[0]) @ estimates
    gt_relative = np.linalg.inv(gt_poses[gt_index[0]]) @ gt_poses
    return MatchedTrajectory(
        name=name,
        gt_frames=gt_frames,
        gt_poses=gt_relative,
        gt_index=gt_index,
        est_poses=est_relative,
        result_frames=len(result_frames),
        nan_frames=nan_frames,
    )


def rotation_angle(rotations: np.ndarray) -> np.ndarray:
    """Return the angle (rad) of each ``[..., 3, 3]`` rotation."""
    trace = np.trace(rotations, axis1=-2, axis2=-1)
    axis = np.stack(
        [
            rotations[..., 2, 1] - rotations[..., 1, 2],
            rotations[..., 0, 2] - rotations[..., 2, 0],
            rotations[..., 1, 0] - rotations[..., 0, 1],
        ],
        axis=-1,
    )
    return np.arctan2(np.linalg.norm(axis, axis=-1), trace - 1.0)


def path_distances(poses: np.ndarray) -> np.ndarray:
    """Return the cumulative distance (m) along ``[N, 4, 4]`` poses, 0 at the first."""
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


@dataclass
class SegmentErrors:
    """The devkit's segment errors: per segment, translation m/m and rotation rad/m."""

    first_frame: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    length_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_err: np.ndarray = field(default_factory=lambda: np.zeros(0))
    r_err: np.ndarray = field(default_factory=lambda: np.zeros(0))
    skipped_missing: int = 0

    @staticmethod
    def concatenate(parts: list[SegmentErrors]) -> SegmentErrors:
        return SegmentErrors(
            first_frame=np.concatenate([p.first_frame for p in parts]),
            length_m=np.concatenate([p.length_m for p in parts]),
            t_err=np.concatenate([p.t_err for p in parts]),
            r_err=np.concatenate([p.r_err for p in parts]),
            skipped_missing=sum(p.skipped_missing for p in parts),
        )


def segment_errors(
    matched: MatchedTrajectory,
    est_poses: np.ndarray,
    lengths_m: tuple[float, ...] = SEGMENT_LENGTHS_M,
    step: int = FIRST_FRAME_STEP,
) -> SegmentErrors:
    """Compute the devkit's segment errors of ``est_poses`` (aligned ``matched.est_poses``)."""
    gt = matched.gt_poses
    count = len(gt)
    by_gt = np.full((count, 4, 4), np.nan)
    by_gt[matched.gt_index] = est_poses
    present = np.zeros(count, dtype=bool)
    present[matched.gt_index] = True
    dist = path_distances(gt)
    firsts_all = np.arange(0, count, step)
    parts = []
    skipped = 0
    for length in lengths_m:
        lasts = np.searchsorted(dist, dist[firsts_all] + length, side="right")
        reachable = lasts < count
        firsts, lasts = firsts_all[reachable], lasts[reachable]
        have = present[firsts] & present[lasts]
        skipped += int((~have).sum())
        firsts, lasts = firsts[have], lasts[have]
        delta_gt = np.linalg.inv(gt[firsts]) @ gt[lasts]
        delta_est = np.linalg.inv(by_gt[firsts]) @ by_gt[lasts]
        error = np.linalg.inv(delta_est) @ delta_gt
        parts.append(
            SegmentErrors(
                first_frame=matched.gt_frames[firsts],
                length_m=np.full(len(firsts), length),
                t_err=np.linalg.norm(error[:, :3, 3], axis=1) / length,
                r_err=rotation_angle(error[:, :3, :3]) / length,
            )
        )
    merged = SegmentErrors.concatenate(parts)
    merged.skipped_missing = skipped
    return merged


def _number(value: float) -> float | None:
    """JSON has no NaN: an undefined mean (no segment, no pair) is written as null."""
    return None if value is None or not math.isfinite(value) else float(value)


def _mean(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else math.nan


def summarise(
    segments: SegmentErrors,
    position_errors: np.ndarray,
    rpe_trans: np.ndarray,
    rpe_rot: np.ndarray,
    lengths_m: tuple[float, ...],
) -> dict:
    """Return the metrics of a sequence or of several pooled, as a JSON-ready dict."""
    per_length = {}
    for length in lengths_m:
        chosen = segments.length_m == length
        per_length[f"{length:g}"] = {
            "segments": int(chosen.sum()),
            "t_rel_percent": _number(100.0 * _mean(segments.t_err[chosen])),
            "r_rel_deg_per_100m": _number(100.0 * math.degrees(_mean(segments.r_err[chosen]))),
        }
    ate = math.sqrt(float((position_errors**2).mean())) if len(position_errors) else math.nan
    return {
        "t_rel_percent": _number(100.0 * _mean(segments.t_err)),
        "r_rel_deg_per_100m": _number(100.0 * math.degrees(_mean(segments.r_err))),
        "segments": int(len(segments.t_err)),
        "segments_skipped_missing": int(segments.skipped_missing),
        "ate_m": _number(ate),
        "rpe_trans_m": _number(_mean(rpe_trans)),
        "rpe_rot_deg": _number(math.degrees(_mean(rpe_rot))),
        "rpe_pairs": int(len(rpe_trans)),
        "per_length": per_length,
    }


@dataclass
class SequenceEvaluation:
    """Every metric of one sequence, with the arrays that pooling and plots need."""

    name: str
    config: OdometryEvalConfig
    gt_frames: int
    result_frames: int
    evaluated_frames: int
    nan_frames: np.ndarray
    alignment: Similarity
    segments: SegmentErrors
    position_errors: np.ndarray
    rpe_trans: np.ndarray
    rpe_rot: np.ndarray
    gt_positions: np.ndarray
    est_positions: np.ndarray

    @property
    def missing_frames(self) -> int:
        """Ground-truth frames with no finite estimate (missing or non-finite)."""
        return self.gt_frames - self.evaluated_frames

    def metrics(self) -> dict:
        return summarise(
            self.segments,
            self.position_errors,
            self.rpe_trans,
            self.rpe_rot,
            self.config.segment_lengths_m,
        )

    def to_dict(self) -> dict:
        return {
            "gt_frames": self.gt_frames,
            "result_frames": self.result_frames,
            "evaluated_frames": self.evaluated_frames,
            "missing_frames": self.missing_frames,
            "nan_poses": len(self.nan_frames),
            "nan_frames": self.nan_frames.tolist(),
            "alignment": self.alignment.to_dict(),
            **self.metrics(),
        }


def evaluate_matched(matched: MatchedTrajectory, config: OdometryEvalConfig) -> SequenceEvaluation:
    """Align ``matched`` as ``config`` says and compute all trajectory metrics."""
    gt_at_est = matched.gt_poses[matched.gt_index]
    try:
        similarity = fit_alignment(
            matched.est_poses[:, :3, 3], gt_at_est[:, :3, 3], config.alignment
        )
    except ValueError as err:
        raise TrajectoryError(f"sequence {matched.name}: {err}") from None
    aligned = similarity.apply_to_poses(matched.est_poses)
    segments = segment_errors(matched, aligned, config.segment_lengths_m, config.first_frame_step)
    position_errors = np.linalg.norm(aligned[:, :3, 3] - gt_at_est[:, :3, 3], axis=1)
    frames = matched.gt_frames[matched.gt_index]
    adjacent = np.flatnonzero(np.diff(frames) == 1)
    step_gt = np.linalg.inv(gt_at_est[adjacent]) @ gt_at_est[adjacent + 1]
    step_est = np.linalg.inv(aligned[adjacent]) @ aligned[adjacent + 1]
    step_error = np.linalg.inv(step_gt) @ step_est
    return SequenceEvaluation(
        name=matched.name,
        config=config,
        gt_frames=len(matched.gt_frames),
        result_frames=matched.result_frames,
        evaluated_frames=len(matched.gt_index),
        nan_frames=matched.nan_frames,
        alignment=similarity,
        segments=segments,
        position_errors=position_errors,
        rpe_trans=np.linalg.norm(step_error[:, :3, 3], axis=1),
        rpe_rot=rotation_angle(step_error[:, :3, :3]),
        gt_positions=matched.gt_poses[:, :3, 3],
        est_positions=aligned[:, :3, 3],
    )


def evaluate_sequence(
    gt_path: str | Path,
    result_path: str | Path,
    config: OdometryEvalConfig | None = None,
    name: str | None = None,
) -> SequenceEvaluation:
    """Read a ground-truth and a result pose file and evaluate them."""
    matched = match_pose_files(gt_path, result_path, name)
    return evaluate_matched(matched, config or OdometryEvalConfig())


def match_pose_files(
    gt_path: str | Path, result_path: str | Path, name: str | None = None
) -> MatchedTrajectory:
    """Read a ground-truth and a result pose file and match them by frame index."""
    gt_path, result_path = Path(gt_path), Path(result_path)
    gt_frames, gt_poses = read_poses(gt_path)
    result_frames, result_poses = read_poses(result_path)
    return match_trajectories(
        gt_frames,
        gt_poses,
        result_frames,
        result_poses,
        name=name or result_path.stem,
        gt_label=str(gt_path),
        result_label=str(result_path),
    )


def pooled_metrics(evaluations: list[SequenceEvaluation]) -> dict:
    """Pool sequences the devkit's way: one mean over all their segments (and pairs)."""
    if not evaluations:
        raise TrajectoryError("no sequences to pool")
    lengths = evaluations[0].config.segment_lengths_m
    return {
        "sequences": [e.name for e in evaluations],
        "gt_frames": sum(e.gt_frames for e in evaluations),
        "result_frames": sum(e.result_frames for e in evaluations),
        "evaluated_frames": sum(e.evaluated_frames for e in evaluations),
        "missing_frames": sum(e.missing_frames for e in evaluations),
        "nan_poses": sum(len(e.nan_frames) for e in evaluations),
        **summarise(
            SegmentErrors.concatenate([e.segments for e in evaluations]),
            np.concatenate([e.position_errors for e in evaluations]),
            np.concatenate([e.rpe_trans for e in evaluations]),
            np.concatenate([e.rpe_rot for e in evaluations]),
            lengths,
        ),
    }


_SEQUENCE_FILE = re.compile(r"^(.+)\.txt$")


def _sequence_name(requested: str, available: set[str]) -> str:
    """Accept ``9`` for ``09``, as people type KITTI sequence numbers either way."""
    if requested not in available and requested.isdigit():
        padded = f"{int(requested):02d}"
        if padded in available:
            return padded
    return requested


def pair_sequence_files(
    gt: str | Path, result: str | Path, seqs: list[str] | None = None
) -> list[tuple[str, Path, Path]]:
    """Pair ground-truth and result pose files as ``(name, gt_file, result_file)``.

    Each of ``gt`` and ``result`` is a pose file or a folder of ``NAME.txt`` files. A result
    file against a folder finds ``folder/NAME.txt`` by its own name. ``seqs`` picks names,
    each of which must be present; without it, every result with a ground truth is paired.
    """
    gt, result = Path(gt), Path(result)
    for path, role in ((gt, "ground truth"), (result, "result")):
        if not path.exists():
            raise TrajectoryError(f"{role} {path} does not exist")
    if result.is_file():
        gt_file = gt / result.name if gt.is_dir() else gt
        if not gt_file.is_file():
            raise TrajectoryError(f"no ground truth {gt_file} for result {result}")
        pairs = [(result.stem, gt_file, result)]
    elif gt.is_file():
        raise TrajectoryError(f"result {result} is a folder but ground truth {gt} is a file")
    else:
        results = {
            m.group(1): p
            for p in sorted(result.iterdir())
            if p.is_file() and (m := _SEQUENCE_FILE.match(p.name))
        }
        without_gt = sorted(n for n in results if not (gt / f"{n}.txt").is_file())
        if seqs is None and without_gt:
            LOG.warning("results without ground truth in %s, not evaluated: %s", gt, without_gt)
        pairs = [(n, gt / f"{n}.txt", p) for n, p in results.items() if n not in without_gt]
    if seqs is not None:
        available = {name for name, _, _ in pairs}
        chosen = [_sequence_name(s, available) for s in seqs]
        absent = [s for s in chosen if s not in available]
        if absent:
            raise TrajectoryError(
                f"sequences {absent} need both a result in {result} and a ground truth in {gt}"
            )
        pairs = [p for p in pairs if p[0] in chosen]
    if not pairs:
        raise TrajectoryError(f"no result in {result} has a ground truth in {gt}")
    return pairs
