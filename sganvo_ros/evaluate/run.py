"""``sganvo-eval run``: the odometer over a bag or KITTI sequence, then its scores.

It steps :class:`~sganvo_ros.odometer.Odometer` (the node's inference path) frame by frame
and writes into ``--out``: ``trajectory.txt`` (KITTI form, the left camera in the first
frame's camera frame), ``times.txt``, ``depth/NNNNNN.png`` (KITTI 16-bit depth PNGs at the
network size), ``metrics.json`` and, with ground truth, ``gt.txt`` and ``top_view.png``.
Odometry is scored when the source has ground-truth poses; depth when it is a KITTI root
whose sequence has ``depth_2/`` (the synthetic drives).

The same pass also scores the network alone, the paper's method (its own motion chained
and its own depth, before the refinement and the stereo fusion): ``trajectory_network.txt``
and the ``network`` part of ``metrics.json``, a second row of the printed table. A whole
odometer that scores well can then never hide a network that stopped following the motion.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sganvo_ros.evaluate.alignment import ALIGNMENTS
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.motion import motion_agreement
from sganvo_ros.evaluate.plots import plot_top_view
from sganvo_ros.evaluate.trajectory import (
    OdometryEvalConfig,
    SequenceEvaluation,
    evaluate_matched,
    match_trajectories,
)
from sganvo_ros.pose_file import write_poses

LOG = logging.getLogger(__name__)
# The odometer as configured, and the network alone inside it (see the module docstring).
PATHS = ("odometer", "network")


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
    from sganvo_ros.evaluate.cli import format_table  # cli imports this module

    header = (
        "",
        "frames",
        "t_rel %",
        "r_rel deg/100m",
        "ATE m",
        "RPE m",
        "yaw corr",
        "Abs Rel",
        "d<1.25",
    )
    rows = []
    paths = [("odometer", report)]
    if report.get("network") is not None:
        paths.append(("network alone", report["network"]))
    for name, part in paths:
        odometry = part.get("odometry") or {}
        depth = part.get("depth") or {}
        motion = part.get("motion") or {}
        rows.append(
            [
                name,
                report["frames"],
                odometry.get("t_rel_percent"),
                odometry.get("r_rel_deg_per_100m"),
                odometry.get("ate_m"),
                odometry.get("rpe_trans_m"),
                motion.get("yaw_correlation"),
                depth.get("abs_rel"),
                depth.get("a1"),
            ]
        )
    return format_table(header, rows)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, type=Path, help="model checkpoint .pt")
    parser.add_argument(
        "--bag", required=True, type=Path, help="rosbag2 (folder, .mcap, .db3) or KITTI root"
    )
    parser.add_argument("--sequence", help="sequence of a KITTI root, e.g. 09")
    parser.add_argument("--out", type=Path, help="output folder (default runs/eval_<name>)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument(
        "--reset-every",
        type=int,
        default=-1,
        help="reset the recurrent state every k frames; -1 = the model's window, 0 = never",
    )
    parser.add_argument(
        "--refine-iterations",
        type=int,
        help="photometric motion refinement iterations per level (default: the odometer's); "
        "0 = the raw network",
    )
    parser.add_argument(
        "--no-stereo-depth",
        action="store_true",
        help="the network's depth alone, without the odometer's stereo depth fusion",
    )
    parser.add_argument(
        "--depth-every", type=int, default=1, help="write a depth PNG every k frames"
    )
    parser.add_argument(
        "--align", choices=ALIGNMENTS, default="none", help="trajectory alignment before scoring"
    )


def run(args: argparse.Namespace) -> int:
    """Run the odometer over the source, write the outputs and print the scores."""
    # torch, OpenCV and rosbags only here: the other sganvo-eval subcommands stay light
    from sganvo_ros.data.depth_png import write_depth_png
    from sganvo_ros.data.kitti import KittiSequence
    from sganvo_ros.data.stereo_source import is_kitti_root, open_stereo_source
    from sganvo_ros.odometer import Odometer, OdometerConfig

    if args.depth_every < 1:
        raise ValueError(f"--depth-every must be >= 1, got {args.depth_every}")
    name = args.bag.stem if args.sequence is None else f"{args.bag.name}_{args.sequence}"
    out = args.out or Path("runs") / f"eval_{name}"
    refinement = (
        {} if args.refine_iterations is None else {"refine_iterations": args.refine_iterations}
    )
    odometer = Odometer.from_checkpoint(
        args.checkpoint,
        args.device,
        OdometerConfig(
            reset_every=args.reset_every, stereo_depth=not args.no_stereo_depth, **refinement
        ),
    )
    kitti = (
        KittiSequence(args.bag, args.sequence)
        if args.sequence is not None and is_kitti_root(args.bag)
        else None
    )
    depth_config = DepthEvalConfig()
    depth_scores = {path: DepthEvaluation(depth_config) for path in PATHS}
    frames, stamps, gt_poses, times = [], [], [], []
    poses: dict[str, list[np.ndarray]] = {path: [] for path in PATHS}
    source = open_stereo_source(args.bag, args.sequence)
    for position, frame in enumerate(tqdm(source, desc=f"odometry {name}", unit="frame")):
        start = time.perf_counter()
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        times.append(time.perf_counter() - start)
        frames.append(frame.index)
        poses["odometer"].append(estimate.t_odom_cam)
        poses["network"].append(estimate.network_t_odom_cam)
        stamps.append(frame.stamp_ns)
        gt_poses.append(frame.gt_pose)
        if position % args.depth_every:
            continue
        write_depth_png(out / "depth" / f"{frame.index:06d}.png", estimate.depth)
        gt_depth = None if kitti is None else kitti.depth(position)
        if gt_depth is None:
            continue
        for path, depth in (("odometer", estimate.depth), ("network", estimate.network_depth)):
            scored = evaluate_depth_map(gt_depth, depth, depth_config, f"{frame.index}")
            if scored is not None:
                depth_scores[path].images.append(scored)
    if not frames:
        raise ValueError(f"{args.bag}: no stereo frames")
    frame_array = np.asarray(frames)
    write_trajectory(out / "trajectory.txt", frame_array, np.stack(poses["odometer"]))
    write_trajectory(out / "trajectory_network.txt", frame_array, np.stack(poses["network"]))
    first = stamps[0]
    (out / "times.txt").write_text("".join(f"{(s - first) * 1e-9:.6f}\n" for s in stamps))
    parts = {
        path: {
            "odometry": None,
            "motion": None,
            "depth": depth_scores[path].to_dict() if depth_scores[path].images else None,
        }
        for path in PATHS
    }
    if all(p is not None for p in gt_poses):
        gt_array = np.stack(gt_poses)
        write_trajectory(out / "gt.txt", frame_array, gt_array)
        for path in PATHS:
            matched = match_trajectories(
                frame_array, gt_array, frame_array, np.stack(poses[path]), name=name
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
    report: dict = {
        "checkpoint": str(args.checkpoint),
        "source": str(args.bag),
        "sequence": args.sequence,
        "frames": len(frames),
        "odometer": odometer.config.to_dict(),
        "seconds_per_frame": {
            "mean": float(np.mean(times)),
            "p95": float(np.percentile(times, 95)),
        },
        **parts["odometer"],
        "network": parts["network"],
    }
    (out / "metrics.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    print(summary_table(report))
    print(f"wrote {out}")
    return 0
