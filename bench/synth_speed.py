"""Stereo frames per second of ``sganvo-synth`` on one CPU core.

Two figures: rendering alone (left and right radiance and the left depth), and the whole
``synthesize`` path (rendering, sensor model, three PNGs a frame). Thread pools are pinned to
one thread before numpy loads, so the figure is per core; on a shared machine the CPU-time
column is the one that other processes do not distort. Prints a markdown table.

    .venv/bin/python bench/synth_speed.py [--frames 60] [--size 416x128] [--trajectory POSES]

With ``--trajectory`` (a KITTI poses file) the world is built along that whole trajectory and
frames are spread over it, which is a bigger world to cull than a short random drive.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from machine import cpu_name  # noqa: E402

from sganvo_ros.data.camera_rig import kitti_rig  # noqa: E402
from sganvo_ros.data.synth import parse_size, right_camera_pose, synthesize  # noqa: E402
from sganvo_ros.data.synth_drive import random_drive, trajectory_drive  # noqa: E402
from sganvo_ros.data.synth_world import SynthWorld  # noqa: E402
from sganvo_ros.pose_file import read_poses  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", default="416x128")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trajectory", type=Path, default=None)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    width, height = parse_size(args.size)
    rig = kitti_rig(width, height)

    if args.trajectory:
        full = trajectory_drive(read_poses(args.trajectory)[1])
        world = SynthWorld.build(full.path, args.seed)
        poses = full.poses[np.linspace(0, len(full.poses) - 1, args.frames).astype(int)]
    else:
        drive = random_drive(args.frames + 5, args.seed)
        world = SynthWorld.build(drive.path, args.seed)
        poses = drive.poses[5:]
    world.render(poses[0], rig.intrinsics, width, height)  # warm-up
    start, cpu_start = time.perf_counter(), time.process_time()
    for pose in poses:
        world.render(pose, rig.intrinsics, width, height)
        world.render(right_camera_pose(pose, rig.baseline), rig.intrinsics, width, height)
    render_fps = args.frames / (time.perf_counter() - start)
    render_cpu_fps = args.frames / (time.process_time() - cpu_start)

    with tempfile.TemporaryDirectory() as out:
        start, cpu_start = time.perf_counter(), time.process_time()
        synthesize(out, "00", args.frames, (width, height), args.seed, args.trajectory)
        total_fps = args.frames / (time.perf_counter() - start)
        total_cpu_fps = args.frames / (time.process_time() - cpu_start)

    drive_name = args.trajectory.name if args.trajectory else "random drive"
    print(
        f"sganvo-synth speed, {drive_name}, {width}x{height}, {args.frames} frames, 1 thread, "
        f"{cpu_name()}"
    )
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print()
    print("| what | stereo frames/s (wall clock) | stereo frames/s (CPU time) |")
    print("|---|---|---|")
    print(f"| render (left + right + depth) | {render_fps:.1f} | {render_cpu_fps:.1f} |")
    print(f"| synthesize (render, sensor, 3 PNGs) | {total_fps:.1f} | {total_cpu_fps:.1f} |")


if __name__ == "__main__":
    main()
