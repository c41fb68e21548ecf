"""SGANVO against a classical stereo VO peer on the same synthetic drives, in one run.

Each SGANVO model is scored twice: as the node runs it (the odometer with its stereo depth
fusion and motion refinement) and as the network alone (the paper's method: no refinement,
no fusion), so a good composite cannot hide the network inside it.

Drives: a random drive and drives along the real KITTI 09 and 10 trajectories from
``../shared`` (skipped when absent), rendered by ``sganvo-synth`` into a cache folder. Each
method runs in its own child process (this script with ``--worker``), so its peak memory is
its own; frames/s is the time of the method's per-frame step alone (image decoding
excluded), on one thread (torch and OpenCV), measured in that child during this run.
Metrics come from ``sganvo_ros.evaluate`` with no alignment: both methods are stereo, so
their scale is metric.

    .venv/bin/python bench/compare.py [--frames N] [--out bench/results]
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from sganvo_ros.data import KittiSequence, open_stereo_source
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.snippets import snippet_ate_matched
from sganvo_ros.evaluate.trajectory import OdometryEvalConfig, evaluate_matched, match_trajectories
from sganvo_ros.pose_file import read_poses, write_poses

LOG = logging.getLogger("compare")
ROOT = Path(__file__).resolve().parents[1]
SHARED_POSES = ROOT.parent / "shared/data/kitti_odometry_gt_poses"
MODELS = ROOT / "sganvo_ros" / "models"
RANDOM_DRIVE_SEED = 909  # no training or validation drive uses it


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker(method: str, drive: Path, checkpoint: str | None, out: Path) -> dict:
    """Run one method over one drive in this process; write its trajectory, return figures."""
    import cv2
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    sys.path.insert(0, str(ROOT / "bench"))
    frames = list(open_stereo_source(drive, sequence="00"))
    step_seconds: list[float] = []
    poses = []
    depth_scores = DepthEvaluation(DepthEvalConfig())
    if method == "peer":
        from peers.stereo_vo import StereoVO, StereoVOConfig

        vo = StereoVO(frames[0].intrinsics, frames[0].baseline, StereoVOConfig())
        for frame in frames:
            start = time.perf_counter()
            poses.append(vo.step(frame.left, frame.right))
            step_seconds.append(time.perf_counter() - start)
    else:
        from sganvo_ros.vo.odometer import Odometer, OdometerConfig

        config = OdometerConfig(refine_iterations=0, stereo_depth=False)
        odometer = Odometer.from_checkpoint(
            checkpoint, config=config if method == "network" else None
        )
        kitti = KittiSequence(drive, "00")
        with torch.inference_mode():
            for position, frame in enumerate(frames):
                start = time.perf_counter()
                estimate = odometer.step(
                    frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
                )
                step_seconds.append(time.perf_counter() - start)
                poses.append(estimate.t_odom_cam)
                scored = evaluate_depth_map(
                    kitti.depth(position), estimate.depth, depth_scores.config, str(position)
                )
                if scored is not None:
                    depth_scores.images.append(scored)
    write_poses(out, np.stack(poses))
    warm = step_seconds[5:] or step_seconds
    depth = depth_scores.metrics() if depth_scores.images else None
    return {
        "frames_per_s": 1.0 / float(np.mean(warm)),
        "peak_rss_mb": _peak_rss_mb(),
        "depth": depth,
    }


def _drives(work: Path, frames: int | None) -> list[tuple[str, Path]]:
    """Render (or reuse) the benchmark drives; KITTI-trajectory drives need ../shared."""
    from sganvo_ros.data.synth import synthesize

    specs = [("random", None, frames or 600)]
    for seq in ("09", "10"):
        if (SHARED_POSES / f"{seq}.txt").is_file():
            specs.append((f"kitti{seq}", SHARED_POSES / f"{seq}.txt", frames))
        else:
            LOG.warning("%s absent: drive kitti%s skipped", SHARED_POSES, seq)
    drives = []
    for name, trajectory, count in specs:
        root = work / f"{name}_{count or 'all'}"
        if not (root / "poses" / "00.txt").is_file():
            LOG.info("rendering drive %s into %s", name, root)
            synthesize(root, "00", count, (416, 128), RANDOM_DRIVE_SEED, trajectory)
        drives.append((name, root))
    return drives


def _methods(args: argparse.Namespace) -> list[tuple[str, str, str | None]]:
    """(label, method, checkpoint): ``sganvo`` is the node's odometer, ``network`` the net."""
    methods = [
        ("SGANVO lite (shipped)", "sganvo", str(args.checkpoint)),
        ("SGANVO lite, network alone", "network", str(args.checkpoint)),
    ]
    if args.paper_checkpoint.is_file():
        methods.append(("SGANVO paper", "sganvo", str(args.paper_checkpoint)))
        methods.append(("SGANVO paper, network alone", "network", str(args.paper_checkpoint)))
    else:
        LOG.warning("%s absent: the paper preset is not compared", args.paper_checkpoint)
    methods.append(("classical stereo VO (OpenCV)", "peer", None))
    return methods


def _score(drive: Path, trajectory: Path) -> dict:
    gt_frames, gt_poses = read_poses(drive / "poses" / "00.txt")
    est_frames, est_poses = read_poses(trajectory)
    matched = match_trajectories(gt_frames, gt_poses, est_frames, est_poses, name=drive.name)
    evaluation = evaluate_matched(matched, OdometryEvalConfig(alignment="none"))
    snippets = snippet_ate_matched(matched)
    return {"odometry": evaluation.metrics(), "snippets": snippets.to_dict()}


def _cell(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def _markdown(rows: list[dict]) -> str:
    header = (
        "| drive | method | t_rel % | r_rel deg/100m | ATE m | snippet ATE m "
        "| Abs Rel | δ<1.25 | frames/s | peak MB |\n|" + "---|" * 10 + "\n"
    )
    lines = []
    for row in rows:
        odo, snip, depth = row["odometry"], row["snippets"], row["depth"] or {}
        lines.append(
            f"| {row['drive']} | {row['method']} | {_cell(odo['t_rel_percent'], '.2f')} "
            f"| {_cell(odo['r_rel_deg_per_100m'], '.2f')} | {_cell(odo['ate_m'], '.2f')} "
            f"| {_cell(snip['ate_mean_m'], '.4f')} ± {_cell(snip['ate_std_m'], '.4f')} "
            f"| {_cell(depth.get('abs_rel'), '.3f')} | {_cell(depth.get('a1'), '.3f')} "
            f"| {row['frames_per_s']:.1f} | {row['peak_rss_mb']:.0f} |"
        )
    return header + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=MODELS / "sganvo_lite.pt")
    parser.add_argument("--paper-checkpoint", type=Path, default=MODELS / "sganvo_paper.pt")
    parser.add_argument("--frames", type=int, help="frames per drive (default: whole drives)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/sganvo_compare"))
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--worker", nargs=4, metavar=("METHOD", "DRIVE", "CKPT", "OUT"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.worker:
        method, drive, checkpoint, out = args.worker
        figures = _worker(method, Path(drive), checkpoint, Path(out))
        sys.stdout.write(json.dumps(figures) + "\n")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for drive_name, drive in _drives(args.work, args.frames):
        for label, method, checkpoint in _methods(args):
            trajectory = args.work / f"{drive.name}_{method}_{Path(checkpoint or 'peer').stem}.txt"
            LOG.info("%s on %s", label, drive_name)
            child = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--worker",
                    method,
                    str(drive),
                    str(checkpoint),
                    str(trajectory),
                ],
                check=True,
                capture_output=True,
                text=True,
            )
            figures = json.loads(child.stdout.strip().splitlines()[-1])
            rows.append(
                {"drive": drive_name, "method": label, **figures, **_score(drive, trajectory)}
            )
    (args.out / "compare.json").write_text(json.dumps(rows, indent=2) + "\n")
    table = _markdown(rows)
    (args.out / "compare.md").write_text(table)
    sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
