"""What each stage of the odometer costs and buys: network, motion refinement, stereo fusion.

Runs the shipped model through the ``Odometer`` over one synthetic drive with every inference
configuration, in this one process and on the same frames (decoded once): each frame is
stepped by every configuration before the next frame, in an order that turns by one each
frame, so that a machine whose speed drifts over the run slows every row alike. It prints
a markdown table of per-frame time and, from the drive's ground truth, t_rel, r_rel (they
need drives of over 100 m), ATE and depth Abs Rel. The first row is the baseline: the
network alone, as the paper runs it.

Time, one frame after the other on one thread: ``frame`` is the ``step`` call, what a frame
waits for from its images to its estimate (mean, p95); ``ahead`` is
``Odometer.prepare_next`` after it, the network's work for the next frame that needs no new
image, which the node runs between frames; ``work`` is the two together, what bounds the
frame rate of one thread. The row "nothing run ahead" is the default with every frame's
whole network step inside its ``step``, as before ``prepare_next``.

    .venv/bin/python bench/odometer_stages.py [--frames 300] [--threads 1] [--trajectory POSES]

The drive is rendered by ``sganvo-synth`` (seed 909, which no training used) along the first
``--frames`` poses of ``--trajectory`` (default: the real KITTI 10 in ``../shared``, or a
random drive when that is absent) into a temporary folder.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from machine import cpu_name, default_network_arithmetic

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.trajectory import (
    OdometryEvalConfig,
    evaluate_matched,
    match_trajectories,
)
from sganvo_ros.vo.network_input import cropped
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TRAJECTORY = ROOT.parent / "shared" / "data" / "kitti_odometry_gt_poses" / "10.txt"
# the means added one by one: each row has those of the rows above it
_NO_FLOOR = {"ground_floor": False}  # the depth image without the ground floor
_PARABOLA = {"stereo_subpixel_iterations": 0, **_NO_FLOOR}  # the matcher's own sub-pixel ones
_HALF_SIZE = {"refine_finest_level": 1, **_PARABOLA}
_BEFORE = {
    "try_last_motion": False, "refine_on_measured": False, "keyframe_max_flow_px": 0.0,
    **_HALF_SIZE,
}  # fmt: skip
_FRAME_TO_FRAME = {"keyframe_max_flow_px": 0.0, **_HALF_SIZE}
STAGES = {
    "network alone (the paper)": OdometerConfig(refine_iterations=0, stereo_depth=False),
    "+ motion refinement, 8 steps/level": OdometerConfig(
        refine_iterations=8, stereo_depth=False, **_BEFORE
    ),
    "+ motion refinement, 20 steps/level": OdometerConfig(stereo_depth=False, **_BEFORE),
    "+ the last motion as a second start": OdometerConfig(
        stereo_depth=False, refine_on_measured=False, **_FRAME_TO_FRAME
    ),
    "+ stereo depth fusion, semi-global matching (the first default)": OdometerConfig(
        stereo_matcher="semi-global", **_BEFORE
    ),
    "+ stereo depth fusion, block matching": OdometerConfig(**_BEFORE),
    "+ block matching, the last motion as a second start": OdometerConfig(
        refine_on_measured=False, **_FRAME_TO_FRAME
    ),
    "+ aligned under the measured pixels alone (the default before)": OdometerConfig(
        **_FRAME_TO_FRAME
    ),
    "+ aligned against a keyframe (the default before)": OdometerConfig(**_HALF_SIZE),
    "+ finished at full size by two steps (the default before)": OdometerConfig(**_PARABOLA),
    "+ sub-pixel disparities refined on the pair (the default before)": OdometerConfig(
        stereo_prior_noise=0.0, **_NO_FLOOR
    ),
    "+ each match averaged with the scaled network (the default before)": OdometerConfig(
        **_NO_FLOOR
    ),
    "+ the ground as a floor for the depth image (the node's default)": OdometerConfig(),
    "the node's default, the network in float32": OdometerConfig(network_precision="float32"),
    "the node's default, the network in bfloat16": OdometerConfig(network_precision="bfloat16"),
    "the node's default, twenty steps at full size": OdometerConfig(
        refine_full_size_iterations=-1
    ),
    "the node's default, nothing run ahead (before)": OdometerConfig(),
}
NOT_AHEAD = {"the node's default, nothing run ahead (before)"}


@dataclass
class _StageRun:
    """One configuration's odometer and what it measured, frame by frame."""

    odometer: Odometer
    depth_scores: DepthEvaluation = field(
        default_factory=lambda: DepthEvaluation(DepthEvalConfig())
    )
    poses: list[np.ndarray] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    ahead_seconds: list[float] = field(default_factory=list)

    def step(self, frame, depth: np.ndarray | None, ahead: bool) -> None:
        """Time one frame's step (and ``prepare_next`` after it when ``ahead``), score it."""
        start = time.perf_counter()
        estimate = self.odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        self.seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        if ahead:
            self.odometer.prepare_next()
        self.ahead_seconds.append(time.perf_counter() - start)
        self.poses.append(estimate.t_odom_cam)
        seen = cropped(depth, estimate.input_crop)
        scored = evaluate_depth_map(seen, estimate.depth, self.depth_scores.config)
        if scored is not None:
            self.depth_scores.images.append(scored)

    def figures(self, name: str, frames) -> tuple[float, ...]:
        """Frame ms mean and p95, ahead and work ms means, t_rel, r_rel, ATE and Abs Rel."""
        numbers = np.array([f.index for f in frames])
        gt = np.stack([f.gt_pose for f in frames])
        matched = match_trajectories(numbers, gt, numbers, np.stack(self.poses), name=name)
        odometry = evaluate_matched(matched, OdometryEvalConfig(alignment="none")).metrics()
        ms = 1000.0 * np.asarray(self.seconds[1:])
        ahead_ms = 1000.0 * np.asarray(self.ahead_seconds[1:])
        return (
            ms.mean(),
            np.percentile(ms, 95),
            ahead_ms.mean(),
            (ms + ahead_ms).mean(),
            odometry["t_rel_percent"],
            odometry["r_rel_deg_per_100m"],
            odometry["ate_m"],
            self.depth_scores.metrics()["abs_rel"],
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--threads", type=int, default=1, help="torch and OpenCV threads")
    parser.add_argument("--trajectory", type=Path, default=DEFAULT_TRAJECTORY)
    parser.add_argument("--checkpoint", type=Path, default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    checkpoint = args.checkpoint or shipped_checkpoint()
    trajectory = args.trajectory if args.trajectory.is_file() else None

    with tempfile.TemporaryDirectory() as folder:
        synthesize(Path(folder), "00", args.frames, (416, 128), 909, trajectory=trajectory)
        sequence = KittiSequence(folder, "00")
        frames = list(sequence.frames())
        truth = [sequence.depth(i) for i in range(len(sequence))]

    runs = {
        name: _StageRun(Odometer.from_checkpoint(checkpoint, config=config))
        for name, config in STAGES.items()
    }
    names = list(runs)
    for index, (frame, depth) in enumerate(zip(frames, truth, strict=True)):
        # every configuration steps this frame before any steps the next, each frame in
        # another order, so a machine that slows down for a minute slows every row alike
        turn = index % len(names)
        for name in names[turn:] + names[:turn]:
            runs[name].step(frame, depth, ahead=name not in NOT_AHEAD)
    rows = [(name, *run.figures(name, frames)) for name, run in runs.items()]

    print(
        f"{len(frames)} frames at 416x128, {args.threads} thread(s), {cpu_name()}, "
        f"torch {torch.__version__}, {checkpoint.name}, {default_network_arithmetic()}\n"
    )
    print(
        "| odometer | frame ms mean | frame ms p95 | ahead ms mean | work ms mean "
        "| t_rel % | r_rel deg/100m | ATE m | Abs Rel |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    formats = (".1f", ".1f", ".1f", ".1f", ".2f", ".2f", ".2f", ".3f")
    for name, *values in rows:
        cells = ["-" if v is None else format(v, f) for v, f in zip(values, formats, strict=True)]
        print(f"| {name} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
