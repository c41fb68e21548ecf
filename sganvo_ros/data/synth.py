"""``sganvo-synth``: a procedural stereo drive written as a KITTI odometry sequence.

Writes ``sequences/XX/{image_2,image_3,depth_2}/NNNNNN.png``, ``calib.txt``, ``times.txt`` and
``poses/XX.txt`` under ``--out``: the demo's default data, the tests' and the benchmarks'.
The same seed gives the same files. The drive is filmed through KITTI's rig, or through a
robot's stereo camera (``--rig``: a ZED, a RealSense D435, an OAK-D; see
:mod:`sganvo_ros.data.camera_rig`), which ``--size``, ``--fx``, ``--baseline`` and
``--camera-height`` adjust; ``calib.txt`` and ``depth_2`` follow the rig.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sganvo_ros.arguments import float_in_range, int_in_range, positive_float
from sganvo_ros.data.camera_rig import KITTI_DEFAULT_SIZE, RIGS, CameraRig, kitti_rig, make_rig
from sganvo_ros.data.depth_png import write_depth_png
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.kitti import write_calibration, write_rgb
from sganvo_ros.data.synth_drive import PROFILES, Drive, random_drive, trajectory_drive
from sganvo_ros.data.synth_sensor import SensorModel
from sganvo_ros.data.synth_world import SynthWorld
from sganvo_ros.pose_file import PoseFileError, read_poses, write_poses

LOG = logging.getLogger(__name__)

DEFAULT_RANDOM_FRAMES = 200
MAX_FRAMES = 1_000_000  # 28 hours at 10 Hz: more is a typo, not a drive
MAX_SIDE = 4096  # the renderer holds a few float64 images of this size per frame
SEQUENCE_NAME = re.compile(r"[0-9A-Za-z_-]+")
STAGED_POSES = "poses.txt"  # the poses file, in the hidden folder until it moves to poses/


def parse_size(text: str) -> tuple[int, int]:
    """``"416x128"`` -> ``(416, 128)`` (width x height), each side 8 to 4096 (argparse type)."""
    width, sep, height = text.lower().partition("x")
    if not sep or not width.isdigit() or not height.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT, e.g. 416x128")
    if not (8 <= int(width) <= MAX_SIDE and 8 <= int(height) <= MAX_SIDE):
        raise argparse.ArgumentTypeError(
            f"{text!r}: width and height must each be 8 to {MAX_SIDE} pixels"
        )
    return int(width), int(height)


def right_camera_pose(left_pose: np.ndarray, baseline: float) -> np.ndarray:
    """``T_world_right``: the right camera sits ``baseline`` along the left camera's x axis."""
    right = left_pose.copy()
    right[:3, 3] = left_pose[:3, 3] + baseline * left_pose[:3, 0]
    return right


def _check_finite(trajectory: Path, frames: np.ndarray, poses: np.ndarray) -> None:
    """Refuse a NaN or infinite pose (a pose file's mark of a failed frame): no camera to film."""
    finite = np.isfinite(poses).all(axis=(1, 2))
    if not finite.all():
        frame = int(frames[np.flatnonzero(~finite)[0]])
        raise DataError(
            f"{trajectory}: the pose of frame {frame} is not finite; a drive needs every pose"
        )


def make_drive(
    frames: int | None,
    seed: int,
    rig: CameraRig,
    trajectory: Path | None,
    start: int = 0,
    profile: str = "random",
) -> Drive:
    """Return a random drive of ``profile``, or ``trajectory`` from pose ``start``.

    ``profile`` names one of ``PROFILES``; ``trajectory`` is rebased at ``start`` if > 0.
    Rebasing keeps KITTI's convention that a sequence starts at the origin, so any stretch
    of a long trajectory is a drive of its own; from pose 0 the poses are kept as they are.
    """
    if profile not in PROFILES:
        raise DataError(f"unknown drive profile {profile!r} (use {', '.join(PROFILES)})")
    if trajectory is None:
        if start:
            raise DataError("--start needs --trajectory")
        return random_drive(frames or DEFAULT_RANDOM_FRAMES, seed, rig.rate_hz, PROFILES[profile])
    if profile != "random":
        raise DataError("--profile shapes a random drive; a --trajectory has its own")
    try:
        frames_in_file, poses = read_poses(trajectory)
    except PoseFileError as err:
        raise DataError(str(err)) from None
    if not 0 <= start < len(poses):
        raise DataError(f"{trajectory}: has {len(poses)} poses, --start {start} is outside")
    stop = len(poses) if frames is None else start + frames
    if stop > len(poses):
        raise DataError(
            f"{trajectory}: has {len(poses)} poses, {frames} frames from {start} asked for"
        )
    poses = poses[start:stop]
    _check_finite(trajectory, frames_in_file[start:stop], poses)
    if start:
        poses = np.linalg.inv(poses[0]) @ poses
    return trajectory_drive(poses, rig.rate_hz)


def _render(
    folder: Path, sequence: str, drive: Drive, rig: CameraRig, sensor: SensorModel, seed: int
) -> None:
    """Write the drive's images, depth, ``calib.txt``, ``times.txt`` and poses into ``folder``."""
    world = SynthWorld.build(drive.path, seed, rig.camera_height)
    gains = sensor.exposures(drive.times, seed)
    for name in ("image_2", "image_3", "depth_2"):
        (folder / name).mkdir(parents=True)
    left_p, right_p = rig.projection_matrices()
    identity = np.hstack([np.eye(3), np.zeros((3, 1))])
    write_calibration(
        folder / "calib.txt",
        {"P0": left_p, "P1": right_p, "P2": left_p, "P3": right_p, "Tr": identity},
    )
    (folder / "times.txt").write_text("".join(f"{t:.6e}\n" for t in drive.times))
    write_poses(folder / STAGED_POSES, drive.poses)
    samples = sensor.pixel_samples
    for i, pose in enumerate(tqdm(drive.poses, desc=f"rendering {sequence}", unit="frame")):
        left, depth = world.render(pose, rig.intrinsics, rig.width, rig.height, samples)
        right, _ = world.render(
            right_camera_pose(pose, rig.baseline), rig.intrinsics, rig.width, rig.height, samples
        )
        name = f"{i:06d}.png"
        write_rgb(folder / "image_2" / name, sensor.capture(left, gains[i], seed, i, 0))
        write_rgb(folder / "image_3" / name, sensor.capture(right, gains[i], seed, i, 1))
        write_depth_png(folder / "depth_2" / name, depth)


def synthesize(
    out: str | Path,
    sequence: str = "00",
    frames: int | None = None,
    size: tuple[int, int] | None = None,
    seed: int = 0,
    trajectory: str | Path | None = None,
    sensor: SensorModel | None = None,
    start: int = 0,
    profile: str = "random",
    rig: CameraRig | None = None,
) -> Path:
    """Render a drive into the KITTI odometry layout under ``out``; return the sequence folder.

    ``frames`` defaults to the rest of ``trajectory`` from pose ``start``, or 200 frames of a
    random drive of ``profile``. The drive is filmed through ``rig`` (``camera_rig.make_rig``),
    or KITTI's rig at ``size`` (default 416x128); a rig has its own size, so a ``size`` given
    with one must be the rig's. The sequence is rendered into a hidden folder beside its own
    and renamed into place at the end, so a failure or an interrupt never leaves a sequence
    that looks complete; a file system error is a :class:`DataError` naming the path.
    """
    out = Path(out)
    sensor = sensor or SensorModel()
    if not SEQUENCE_NAME.fullmatch(sequence):
        raise DataError(f"sequence {sequence!r} is not a folder name such as 00")
    folder = out / "sequences" / sequence
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: exists and is not a folder")
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise DataError(f"{folder}: already exists and is not empty")
    if frames is not None and frames < 1:
        raise DataError(f"--frames must be at least 1, got {frames}")
    if rig is None:
        rig = kitti_rig(*(size or KITTI_DEFAULT_SIZE))
    elif size is not None and tuple(size) != (rig.width, rig.height):
        raise DataError(
            f"size {size[0]}x{size[1]} differs from the rig's {rig.width}x{rig.height}; "
            "pass the size to make_rig instead"
        )
    drive = make_drive(frames, seed, rig, Path(trajectory) if trajectory else None, start, profile)
    staging = folder.with_name(f".{sequence}.partial")
    shutil.rmtree(staging, ignore_errors=True)  # left by a run that was killed
    try:
        _render(staging, sequence, drive, rig, sensor, seed)
        poses = out / "poses" / f"{sequence}.txt"
        poses.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / STAGED_POSES, poses)
        os.replace(staging, folder)
    except OSError as err:
        raise DataError(f"{folder}: cannot write the sequence ({err.strerror})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    LOG.info("wrote %d stereo frames to %s", len(drive.poses), folder)
    return folder


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sganvo-synth",
        description="Render a procedural stereo drive as a KITTI odometry sequence.",
    )
    parser.add_argument("--out", required=True, type=Path, help="KITTI odometry root to write")
    parser.add_argument("--sequence", default="00", help="sequence number (default 00)")
    parser.add_argument(
        "--frames",
        type=int_in_range(1, MAX_FRAMES),
        default=None,
        help=f"frames to render (default: the whole trajectory, or {DEFAULT_RANDOM_FRAMES})",
    )
    parser.add_argument(
        "--rig",
        choices=list(RIGS),
        default="kitti",
        help="the stereo camera to film with (default kitti: KITTI's, 0.54 m baseline, "
        "1.65 m up; zed, realsense_d435, oak_d, zed_hd720: robots' cameras)",
    )
    parser.add_argument(
        "--size",
        type=parse_size,
        default=None,
        help="WIDTHxHEIGHT, the rig's intrinsics scaled to it (default: the rig's own; "
        "416x128 for kitti)",
    )
    parser.add_argument(
        "--fx",
        type=positive_float,
        default=None,
        metavar="PIXELS",
        help="focal length fx = fy at the final size, principal point kept (default: the rig's)",
    )
    parser.add_argument(
        "--baseline",
        type=positive_float,
        default=None,
        metavar="M",
        help="stereo baseline in metres, at most 2 (default: the rig's)",
    )
    parser.add_argument(
        "--camera-height",
        type=positive_float,
        default=None,
        metavar="M",
        help="the camera's height above the road in metres, at most 5 (default: the rig's)",
    )
    parser.add_argument("--seed", type=int_in_range(0), default=0)
    parser.add_argument(
        "--trajectory", type=Path, default=None, help="KITTI poses file to drive along"
    )
    parser.add_argument(
        "--start",
        type=int_in_range(0),
        default=0,
        help="first pose of --trajectory to drive from (rebased to the origin; default 0)",
    )
    parser.add_argument(
        "--profile",
        choices=sorted(PROFILES),
        default="random",
        help="the random drive's shape (default random: mixed turns and speeds; still: a "
        "camera that never moves; slow_start: stands 2-4 s, then creeps off at walking pace)",
    )
    parser.add_argument(
        "--clean", action="store_true", help="no sensor noise and no exposure drift"
    )
    parser.add_argument(
        "--noise",
        type=float_in_range(0.0, 1.0),
        default=None,
        help=f"sensor noise sigma, in full-scale units (default {SensorModel.noise_sigma})",
    )
    parser.add_argument(
        "--exposure-steps",
        type=float_in_range(0.0, 0.9),
        default=0.0,
        metavar="STEP",
        help="sudden gain steps of +-STEP (0.3: +-30 %%, a tunnel exit) every "
        f"{SensorModel.exposure_step_period_s:g} s (default 0: none)",
    )
    parser.add_argument(
        "--pixel-samples",
        type=int_in_range(1),
        default=SensorModel.pixel_samples,
        metavar="N",
        help="rays along each side of a pixel, averaged as a real pixel integrates light "
        "(odd; default 1, the centre ray alone, which leaves the edges of objects aliased; "
        "3 costs nine times the rendering)",
    )
    return parser


def _sensor(args: argparse.Namespace) -> SensorModel:
    """Build the sensor the options ask for: ``--clean``, then ``--noise`` and the steps."""
    base = SensorModel(0.0, 0.0) if args.clean else SensorModel()
    noise = base.noise_sigma if args.noise is None else args.noise
    return dataclasses.replace(
        base,
        noise_sigma=noise,
        exposure_step=args.exposure_steps,
        pixel_samples=args.pixel_samples,
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        rig = make_rig(args.rig, args.size, args.fx, args.baseline, args.camera_height)
        folder = synthesize(
            args.out,
            args.sequence,
            args.frames,
            None,
            args.seed,
            args.trajectory,
            _sensor(args),
            args.start,
            args.profile,
            rig,
        )
    except (DataError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
