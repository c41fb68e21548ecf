"""``sganvo-eval run``: the odometer over a bag or KITTI sequence, then its scores.

It steps :class:`~sganvo_ros.vo.odometer.Odometer` (the node's inference path) frame by frame
over a bag, a KITTI odometry sequence or a KITTI raw drive, colour or gray (``--cameras``;
gray enters the network as three equal channels), and writes into ``--out``:
``trajectory.txt`` (KITTI form, the left camera in the first frame's camera frame),
``times.txt`` (a line per trajectory pose, seconds from the first frame),
``covariance.txt`` (a line per trajectory pose, its step covariance:
:mod:`sganvo_ros.covariance_file`),
``depth/NNNNNN.png`` (KITTI 16-bit depth PNGs at the network size), ``metrics.json`` and,
with ground truth, ``gt.txt``, ``top_view.png`` and the covariance's consistency with the
error (NEES, :mod:`sganvo_ros.evaluate.consistency`) in ``metrics.json``. Odometry is
scored when the source has ground-truth poses; depth when it is a KITTI root whose colour
sequence has ``depth_2/`` (the synthetic drives). The files appear only when the run
succeeds: a run that fails part-way leaves ``--out`` as it was.

A frame the odometer fails on (:class:`~sganvo_ros.vo.odometer.FrameFailure`: a non-finite
motion or depth) has no pose, no depth and no score; the odometer goes on from the last
good pose. Such frames are counted in the ``failed`` column and ``failed_frames`` of
``metrics.json``, and every score is over the frames that succeeded, missing ones as in
``sganvo-eval odometry``. A run in which every frame failed is an error, never a score.

The same pass also scores the network alone, the paper's method (its own motion chained
and its own depth, before the refinement and the stereo fusion): ``trajectory_network.txt``
and the ``network`` part of ``metrics.json``, a second row of the printed table. A whole
odometer that scores well can then never hide a network that stopped following the motion.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from sganvo_ros.arguments import int_in_range, non_negative_float
from sganvo_ros.checkpoint import checkpoint_path
from sganvo_ros.covariance_file import write_covariances
from sganvo_ros.evaluate.alignment import ALIGNMENTS
from sganvo_ros.evaluate.consistency import CovarianceConsistency
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.motion import motion_agreement
from sganvo_ros.evaluate.plots import plot_top_view
from sganvo_ros.evaluate.table import format_table
from sganvo_ros.evaluate.trajectory import (
    OdometryEvalConfig,
    SequenceEvaluation,
    evaluate_matched,
    match_trajectories,
)
from sganvo_ros.pose_file import write_poses

if TYPE_CHECKING:  # torch, imported only by a run
    from sganvo_ros.model import SGANVO
    from sganvo_ros.vo.odometer import Odometer

LOG = logging.getLogger(__name__)
# The odometer as configured, and the network alone inside it (see the module docstring).
PATHS = ("odometer", "network")


class RunError(ValueError):
    """A run that gave nothing to score; the message names the source."""


@contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Yield a folder beside ``out`` whose files move into ``out`` only if the block succeeds.

    A run that fails half-way (a damaged bag, every frame failed) then leaves nothing in
    ``out`` that could pass for its result.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    try:
        yield staging
        for file in sorted(p for p in staging.rglob("*") if p.is_file()):
            target = out / file.relative_to(staging)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(file, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def score_odometry(
    frames: np.ndarray,
    poses: np.ndarray,
    gt_frames: np.ndarray,
    gt_poses: np.ndarray,
    alignment: str = "none",
    name: str = "run",
) -> SequenceEvaluation:
    """Score an estimated trajectory against ground truth, matched by frame index."""
    matched = match_trajectories(gt_frames, gt_poses, frames, poses, name=name)
    return evaluate_matched(matched, OdometryEvalConfig(alignment=alignment))


def write_trajectory(path: Path, frames: np.ndarray, poses: np.ndarray) -> None:
    """KITTI form: 12 numbers a line when frames run 0..N-1, else with the frame index."""
    contiguous = np.array_equal(frames, np.arange(len(frames)))
    write_poses(path, poses, None if contiguous else frames)


def summary_table(report: dict) -> str:
    """Return the headline numbers of a report, a row per path scored (``-``: not scored)."""
    header = (
        "",
        "frames",
        "failed",
        "t_rel %",
        "r_rel deg/100m",
        "ATE m",
        "RPE m",
        "yaw corr",
        "Abs Rel",
        "d<1.25",
        "NEES",
    )
    rows = []
    paths = [("odometer", report)]
    if report.get("network") is not None:
        paths.append(("network alone", report["network"]))
    for name, part in paths:
        odometry = part.get("odometry") or {}
        depth = part.get("depth") or {}
        motion = part.get("motion") or {}
        consistency = (part.get("covariance_consistency") or {}).get("full") or {}
        rows.append(
            [
                name,
                report["frames"],
                report["failed_frames"],
                odometry.get("t_rel_percent"),
                odometry.get("r_rel_deg_per_100m"),
                odometry.get("ate_m"),
                odometry.get("rpe_trans_m"),
                motion.get("yaw_correlation"),
                depth.get("abs_rel"),
                depth.get("a1"),
                consistency.get("mean_nees"),
            ]
        )
    return format_table(header, rows)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--checkpoint",
        required=True,
        type=checkpoint_path,
        help="model checkpoint .pt, or a shipped model: lite (the default one) or robot",
    )
    parser.add_argument(
        "--bag",
        required=True,
        type=Path,
        help="rosbag2 (folder, .mcap, .db3), KITTI odometry root or KITTI raw drive folder",
    )
    parser.add_argument("--sequence", help="sequence of a KITTI root, e.g. 09")
    parser.add_argument(
        "--cameras",
        # camera_pair.CAMERA_CHOICES; spelt out so the light subcommands never load OpenCV
        choices=("auto", "color", "gray"),
        default="auto",
        help="KITTI's colour pair (2, 3; /kitti/camera_color_* in a bag) or gray pair (0, 1; "
        "/kitti/camera_gray_*); auto: colour where it exists",
    )
    parser.add_argument("--out", type=Path, help="output folder (default runs/eval_<name>)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument(
        "--reset-every",
        type=int_in_range(-1),
        default=-1,
        help="reset the recurrent state every k frames; -1 = the model's window, 0 = never",
    )
    parser.add_argument(
        "--refine-iterations",
        type=int_in_range(0),
        help="photometric motion refinement iterations per level (default: the odometer's); "
        "0 = the raw network",
    )
    parser.add_argument(
        "--align-width",
        type=int_in_range(0),
        default=0,
        help="stereo matching and the motion alignment at up to this width (0 = the network's "
        "input; wider is more accurate on big images and slower)",
    )
    parser.add_argument(
        "--keyframe-max-flow-px",
        type=non_negative_float,
        help="align against a keyframe until the mean flow from it passes this many pixels "
        "(default: the odometer's; 0 = always the previous frame)",
    )
    parser.add_argument(
        "--refine-depth-noise-px",
        type=float,
        help="the disparity noise (px) the alignment's pixel weights assume (default: the "
        "odometer's, -1 = auto: 0.05 on a narrow stereo pair, off on a wide one; 0 = off)",
    )
    parser.add_argument(
        "--refine-occlusion-px",
        type=non_negative_float,
        help="leave out of the alignment the points hidden behind a surface nearer by this "
        "disparity (px) in the image they are warped into (default: the odometer's, -1 = auto: "
        "1 px on a narrow stereo pair, off on a wide one; 0 = off)",
    )
    parser.add_argument(
        "--alignment-directions",
        # odometer.ALIGNMENT_DIRECTIONS; spelt out so the light subcommands never load torch
        choices=("auto", "forward", "both"),
        help="align each step forward, or both ways and take the mean (default: the "
        "odometer's, auto: both ways on a narrow stereo pair, forward on a wide one)",
    )
    parser.add_argument(
        "--network-precision",
        # network_precision.NETWORK_PRECISIONS; spelt out so the light subcommands never load torch
        choices=("auto", "float32", "bfloat16"),
        help="the network's arithmetic (default: the odometer's, auto: bfloat16 on a CPU with "
        "bfloat16 instructions, float32 elsewhere)",
    )
    parser.add_argument(
        "--slow-blur-px",
        type=non_negative_float,
        help="blur both images by this Gaussian sigma (px) before aligning while the keyframe "
        "carries the frames (default: the odometer's, 1; 0 = off)",
    )
    parser.add_argument(
        "--refine-finest-level",
        type=int_in_range(0),
        help="the last refinement level aligned (default: the odometer's; 0 = full size)",
    )
    parser.add_argument(
        "--refine-full-size-iterations",
        type=int_in_range(-1),
        help="Gauss-Newton iterations at full size (default: the odometer's; -1 = as the others)",
    )
    parser.add_argument(
        "--no-stereo-depth",
        action="store_true",
        help="the network's depth alone, without the odometer's stereo depth fusion",
    )
    parser.add_argument(
        "--no-ground-floor",
        action="store_true",
        help="the depth image without the ground floor (where matches cannot be trusted, "
        "nothing beyond the ground fitted to them); the motion is the same",
    )
    parser.add_argument(
        "--depth-every",
        type=int_in_range(1),
        default=1,
        help="write a depth PNG every k frames",
    )
    parser.add_argument(
        "--align", choices=ALIGNMENTS, default="none", help="trajectory alignment before scoring"
    )
    parser.add_argument(
        "--reversal-every",
        type=int_in_range(0),
        default=0,
        help="also run every k-th frame pair forwards and backwards through the network alone: "
        "does it read the motion or guess it from the scene? (0 = off; a second pass, four "
        "network steps a pair)",
    )
    parser.add_argument(
        "--threads",
        type=int_in_range(0),
        default=0,
        help="torch and OpenCV threads (default 0: all cores; 1 beside other busy work)",
    )


def run(args: argparse.Namespace) -> int:
    """Run the odometer over the source, write the outputs and print the scores."""
    import cv2
    import torch

    from sganvo_ros.vo.odometer import Odometer, OdometerConfig  # torch only here

    if args.threads:  # all cores' spinning threads beside another busy process cost 10x
        torch.set_num_threads(args.threads)
        cv2.setNumThreads(args.threads)
    name = args.bag.stem if args.sequence is None else f"{args.bag.name}_{args.sequence}"
    out = args.out or Path("runs") / f"eval_{name}"
    given = {
        "refine_iterations": args.refine_iterations,
        "refine_finest_level": args.refine_finest_level,
        "refine_full_size_iterations": args.refine_full_size_iterations,
        "keyframe_max_flow_px": args.keyframe_max_flow_px,
        "refine_depth_noise_px": args.refine_depth_noise_px,
        "refine_occlusion_px": args.refine_occlusion_px,
        "slow_blur_px": args.slow_blur_px,
        "alignment_directions": args.alignment_directions,
        "network_precision": args.network_precision,
    }
    chosen = {key: value for key, value in given.items() if value is not None}
    odometer = Odometer.from_checkpoint(
        args.checkpoint,
        args.device,
        OdometerConfig(
            reset_every=args.reset_every,
            stereo_depth=not args.no_stereo_depth,
            ground_floor=not args.no_ground_floor,
            align_width=args.align_width,
            **chosen,
        ),
    )
    with staged_output(out) as staging:
        report = _run_into(args, odometer, name, staging)
    print(summary_table(report))
    print(f"wrote {out}")
    return 0


@dataclass
class OdometerPass:
    """What one pass of the odometer over a source gave: every frame, and the good ones."""

    frames: list[int] = field(default_factory=list)
    gt_poses: list[np.ndarray | None] = field(default_factory=list)
    first_stamp_ns: int = 0
    failed: list[int] = field(default_factory=list)
    estimated: list[int] = field(default_factory=list)
    stamps: list[int] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    poses: dict[str, list[np.ndarray]] = field(
        default_factory=lambda: {path: [] for path in PATHS}
    )
    depth_scores: dict[str, DepthEvaluation] = field(
        default_factory=lambda: {path: DepthEvaluation(DepthEvalConfig()) for path in PATHS}
    )
    covariances: list[np.ndarray] = field(default_factory=list)  # of each estimated step
    consistency: CovarianceConsistency = field(default_factory=CovarianceConsistency.empty)


def _step_source(
    args: argparse.Namespace, odometer: Odometer, name: str, out: Path
) -> OdometerPass:
    """Step ``odometer`` over every frame, writing depth PNGs into ``out`` as it goes."""
    # OpenCV and rosbags only here: the other sganvo-eval subcommands stay light
    from sganvo_ros.data.depth_png import write_depth_png
    from sganvo_ros.data.kitti import KittiSequence
    from sganvo_ros.data.stereo_source import is_kitti_root, open_stereo_source
    from sganvo_ros.vo.network_input import cropped
    from sganvo_ros.vo.odometer import FrameFailure

    kitti = (
        KittiSequence(args.bag, args.sequence, args.cameras)
        if args.sequence is not None and is_kitti_root(args.bag)
        else None
    )
    result = OdometerPass()
    tracked_gt = None  # ground truth of the frame the next motion starts from
    source = open_stereo_source(args.bag, args.sequence, cameras=args.cameras)
    for position, frame in enumerate(tqdm(source, desc=f"odometry {name}", unit="frame")):
        if not result.frames:
            result.first_stamp_ns = frame.stamp_ns
        result.frames.append(frame.index)
        result.gt_poses.append(frame.gt_pose)
        start = time.perf_counter()
        try:
            estimate = odometer.step(
                frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
            )
        except FrameFailure as failure:
            if not result.failed:
                LOG.warning("%s frame %d: %s", args.bag, frame.index, failure)
            result.failed.append(frame.index)
            continue
        result.seconds.append(time.perf_counter() - start)
        result.estimated.append(frame.index)
        result.stamps.append(frame.stamp_ns)
        result.poses["odometer"].append(estimate.t_odom_cam)
        result.poses["network"].append(estimate.network_t_odom_cam)
        result.covariances.append(estimate.step_covariance)
        if estimate.covariance_source in ("first", "lost"):
            result.consistency.skip(estimate.covariance_source)
        elif tracked_gt is not None and frame.gt_pose is not None:
            truth = np.linalg.inv(tracked_gt) @ frame.gt_pose
            result.consistency.add(estimate.t_prev_cur, truth, estimate.step_covariance)
        if not estimate.tracking_lost:
            tracked_gt = frame.gt_pose
        if position % args.depth_every:
            continue
        write_depth_png(out / "depth" / f"{frame.index:06d}.png", estimate.depth)
        gt_depth = None if kitti is None else kitti.depth(position)
        if gt_depth is None:
            continue
        gt_depth = cropped(gt_depth, estimate.input_crop)  # what the network saw
        for path, depth in (("odometer", estimate.depth), ("network", estimate.network_depth)):
            scores = result.depth_scores[path]
            scored = evaluate_depth_map(gt_depth, depth, scores.config, f"{frame.index}")
            if scored is not None:
                scores.images.append(scored)
    return result


def _run_into(args: argparse.Namespace, odometer: Odometer, name: str, out: Path) -> dict:
    """Run the odometer over the source and write every output into ``out``; the report."""
    result = _step_source(args, odometer, name, out)
    if not result.frames:
        raise RunError(f"{args.bag}: no stereo frames")
    if not result.estimated:
        raise RunError(
            f"{args.bag}: the odometer failed on all {len(result.frames)} frames "
            "(non-finite motion or depth), nothing to score"
        )
    if result.failed:
        LOG.warning(
            "%s: the odometer failed on %d of %d frames; they are left out of every score",
            args.bag,
            len(result.failed),
            len(result.frames),
        )
    estimated = np.asarray(result.estimated)
    write_trajectory(out / "trajectory.txt", estimated, np.stack(result.poses["odometer"]))
    write_trajectory(out / "trajectory_network.txt", estimated, np.stack(result.poses["network"]))
    contiguous = np.array_equal(estimated, np.arange(len(estimated)))
    write_covariances(
        out / "covariance.txt", np.stack(result.covariances), None if contiguous else estimated
    )
    (out / "times.txt").write_text(
        "".join(f"{(s - result.first_stamp_ns) * 1e-9:.6f}\n" for s in result.stamps)
    )
    parts = {
        path: {
            "odometry": None,
            "motion": None,
            "depth": scores.to_dict() if scores.images else None,
        }
        for path, scores in result.depth_scores.items()
    }
    if all(p is not None for p in result.gt_poses):
        frames, gt_poses = np.asarray(result.frames), np.stack(result.gt_poses)
        write_trajectory(out / "gt.txt", frames, gt_poses)
        for path in PATHS:
            matched = match_trajectories(
                frames,
                gt_poses,
                estimated,
                np.stack(result.poses[path]),
                name=name,
                gt_label=f"{args.bag} ground truth",
                result_label=f"{args.bag} {path} trajectory",
            )
            evaluation = evaluate_matched(matched, OdometryEvalConfig(alignment=args.align))
            parts[path]["odometry"] = evaluation.to_dict()
            parts[path]["motion"] = motion_agreement(matched).to_dict()
            if path == "odometer":
                plot_top_view(
                    out / "top_view.png",
                    evaluation.gt_positions,
                    evaluation.est_positions,
                    f"{name} (alignment: {args.align})",
                )
    else:
        LOG.warning("%s has no ground-truth poses: odometry is not scored", args.bag)
    scored = parts["network"]["motion"] is not None
    parts["network"]["reversal"] = (
        _reversal(args, odometer.model) if args.reversal_every and scored else None
    )
    report: dict = {
        "checkpoint": str(args.checkpoint),
        "source": str(args.bag),
        "sequence": args.sequence,
        "frames": len(result.frames),
        "failed_frames": len(result.failed),
        "failed_frame_indices": result.failed,
        "odometer": odometer.config.to_dict(),
        "seconds_per_frame": {
            "mean": float(np.mean(result.seconds)),
            "p95": float(np.percentile(result.seconds, 95)),
        },
        **parts["odometer"],
        "covariance_consistency": (
            result.consistency.to_dict() if result.consistency.errors else None
        ),
        "network": parts["network"],
    }
    (out / "metrics.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    return report


def _reversal(args: argparse.Namespace, model: SGANVO) -> dict:
    """Run the network alone on every ``--reversal-every``-th pair, forwards and backwards."""
    from sganvo_ros.data.stereo_source import open_stereo_source
    from sganvo_ros.evaluate.reversal import reversal_of_pairs
    from sganvo_ros.vo.odometer import Odometer, OdometerConfig

    network_alone = Odometer(
        model, config=OdometerConfig(refine_iterations=0, stereo_depth=False), device=args.device
    )

    def pairs():
        source = open_stereo_source(args.bag, args.sequence, cameras=args.cameras)
        previous = None
        for position, frame in enumerate(tqdm(source, desc="pairs both ways", unit="frame")):
            if previous is not None and (position - 1) % args.reversal_every == 0:
                yield previous, frame, np.linalg.inv(previous.gt_pose) @ frame.gt_pose
            previous = frame

    return reversal_of_pairs(network_alone, pairs()).to_dict()
