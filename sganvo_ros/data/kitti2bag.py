"""``sganvo-kitti2bag``: a KITTI odometry sequence or raw drive -> a ROS 2 Jazzy bag.

Per frame: both ``CameraInfo`` (K, P with the baseline in the right camera's ``P[0,3]``, zero
D), both ``Image`` (rgb8 on ``/kitti/camera_color_*`` for the colour pair, mono8 on
``/kitti/camera_gray_*`` for the gray one) and, where the source has poses, the ground truth as
``nav_msgs/Odometry``. Stamps are an odometry sequence's ``times.txt`` (from 0 s, plus
``--start-time``) or a raw drive's ``timestamps.txt`` (real times), as header stamps and as bag
receive times. Bags are written as rosbag2 version 9, the format Jazzy records and plays.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.rosbag2.errors import WriterError
from tqdm import tqdm

from sganvo_ros.arguments import non_negative_float
from sganvo_ros.data import ros_messages as msgs
from sganvo_ros.data.camera_pair import CAMERA_CHOICES, COLOR, CameraPair
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.kitti_raw import KittiRawDrive, is_raw_drive
from sganvo_ros.data.topics import StereoTopics

LOG = logging.getLogger(__name__)

JAZZY_BAG_VERSION = 9
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
# builtin_interfaces/Time holds whole seconds in an int32.
STAMP_LIMIT_S = 2**31


def write_stereo_bag(
    out: str | Path,
    frames: Iterable[StereoFrame],
    right_projection: np.ndarray,
    storage: str = "mcap",
    topics: StereoTopics | None = None,
    with_ground_truth: bool = True,
    total: int | None = None,
    cameras: CameraPair = COLOR,
) -> int:
    """Write stereo frames to a new bag at ``out``; return the number of frames written.

    ``right_projection`` is the right camera's rectified ``P`` relative to the left
    (``P[0,3] = -fx b``); its 3x3 part is the right ``K``. The left ``K`` and ``P = [K|0]``
    come from each frame. ``with_ground_truth`` adds the odometry topic (frames then need
    ``gt_pose``). ``cameras`` gives the encoding, the frame ids and the default topics. A
    failure part-way (a damaged image, an interrupt) removes the partial bag,
    so no bag is left that looks complete and is not.
    """
    out = Path(out)
    topics = topics or cameras.topics
    left_id, right_id = cameras.left_frame_id, cameras.right_frame_id
    if storage not in STORAGES:
        raise DataError(f"unknown bag storage {storage!r} (use {' or '.join(STORAGES)})")
    store = msgs.typestore()
    try:
        writer = Writer(out, version=JAZZY_BAG_VERSION, storage_plugin=STORAGES[storage])
        writer.open()
    except WriterError as err:
        raise DataError(f"{out}: cannot create bag ({err})") from None
    written = 0
    try:
        # A non-empty map: Jazzy's metadata reader rejects a null custom_data.
        writer.set_custom_data("sganvo_ros.writer", "sganvo-kitti2bag")
        connections = {
            "left_info": writer.add_connection(
                topics.left_info, msgs.CAMERA_INFO, typestore=store
            ),
            "right_info": writer.add_connection(
                topics.right_info, msgs.CAMERA_INFO, typestore=store
            ),
            "left": writer.add_connection(topics.left_image, msgs.IMAGE, typestore=store),
            "right": writer.add_connection(topics.right_image, msgs.IMAGE, typestore=store),
        }
        if with_ground_truth:
            connections["odom"] = writer.add_connection(
                topics.ground_truth, msgs.ODOMETRY, typestore=store
            )
        right_intrinsics = right_projection[:, :3]
        for frame in tqdm(frames, total=total, desc=f"writing {out.name}", unit="frame"):
            height, width = frame.left.shape[:2]
            stamp = frame.stamp_ns
            left_projection = np.hstack([frame.intrinsics, np.zeros((3, 1))])
            messages = [
                (
                    "left_info",
                    msgs.CAMERA_INFO,
                    msgs.camera_info_message(
                        frame.intrinsics, left_projection, width, height, stamp, left_id
                    ),
                ),
                (
                    "right_info",
                    msgs.CAMERA_INFO,
                    msgs.camera_info_message(
                        right_intrinsics,
                        right_projection,
                        width,
                        height,
                        stamp,
                        right_id,
                    ),
                ),
                (
                    "left",
                    msgs.IMAGE,
                    msgs.image_message(frame.left, stamp, left_id, cameras.encoding),
                ),
                (
                    "right",
                    msgs.IMAGE,
                    msgs.image_message(frame.right, stamp, right_id, cameras.encoding),
                ),
            ]
            if with_ground_truth:
                if frame.gt_pose is None:
                    raise DataError(f"frame {frame.index} has no ground-truth pose")
                messages.append(
                    (
                        "odom",
                        msgs.ODOMETRY,
                        msgs.odometry_message(
                            frame.gt_pose, stamp, msgs.GROUND_TRUTH_FRAME_ID, left_id
                        ),
                    )
                )
            for key, msgtype, message in messages:
                writer.write(connections[key], stamp, store.serialize_cdr(message, msgtype))
            written += 1
        writer.close()
    except BaseException:
        writer.abort()
        shutil.rmtree(out, ignore_errors=True)
        raise
    return written


def _check_stamps(path: Path, first_s: float, last_s: float, how: str) -> None:
    if not 0 <= first_s <= last_s < STAMP_LIMIT_S:
        raise DataError(
            f"{path}: stamps from {first_s} to {last_s} s{how} do not fit a ROS stamp, "
            f"0 to {STAMP_LIMIT_S} s"
        )


def convert(
    root: str | Path,
    sequence: str,
    out: str | Path,
    storage: str = "mcap",
    topics: StereoTopics | None = None,
    start_time_s: float = 0.0,
    cameras: str = "auto",
) -> int:
    """Convert one KITTI sequence; return the number of stereo frames written."""
    kitti = KittiSequence(root, sequence, cameras)
    _check_stamps(
        kitti.folder / "times.txt",
        kitti.times[kitti.numbers[0]] + start_time_s,
        kitti.times[kitti.numbers[-1]] + start_time_s,
        f" (with start time {start_time_s} s)",
    )
    offset_ns = int(round(start_time_s * 1e9))

    def shifted() -> Iterable[StereoFrame]:
        for frame in kitti.frames():
            frame.stamp_ns += offset_ns
            yield frame

    return write_stereo_bag(
        out,
        shifted(),
        kitti.calibration.right_projection,
        storage=storage,
        topics=topics,
        with_ground_truth=kitti.poses is not None,
        total=len(kitti),
        cameras=kitti.cameras,
    )


def convert_raw(
    drive: str | Path,
    out: str | Path,
    storage: str = "mcap",
    topics: StereoTopics | None = None,
    cameras: str = "auto",
) -> int:
    """Convert one KITTI raw ``_sync`` drive, at its real stamps; return the frames written."""
    raw = KittiRawDrive(drive, cameras)
    _check_stamps(
        raw.folder / f"image_{raw.cameras.left:02d}" / "timestamps.txt",
        raw.stamps_ns[raw.numbers[0]] * 1e-9,
        raw.stamps_ns[raw.numbers[-1]] * 1e-9,
        "",
    )
    return write_stereo_bag(
        out,
        raw.frames(),
        raw.calibration.stereo.right_projection,
        storage=storage,
        topics=topics,
        with_ground_truth=raw.poses is not None,
        total=len(raw),
        cameras=raw.cameras,
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sganvo-kitti2bag",
        description="Convert a KITTI odometry sequence or a KITTI raw drive to a ROS 2 bag.",
    )
    parser.add_argument(
        "root",
        type=Path,
        help="KITTI odometry root (holds sequences/, poses/) or a raw drive folder "
        "(DATE_drive_XXXX_sync, holds image_0X/data/)",
    )
    parser.add_argument("--sequence", help="sequence number of an odometry root, e.g. 09")
    parser.add_argument("--out", required=True, type=Path, help="bag folder to create")
    parser.add_argument("--storage", choices=sorted(STORAGES), default="mcap")
    parser.add_argument(
        "--cameras",
        choices=CAMERA_CHOICES,
        default="auto",
        help="the colour pair (2, 3) or the gray one (0, 1); auto: colour where it exists",
    )
    parser.add_argument(
        "--start-time",
        type=non_negative_float,
        default=0.0,
        metavar="SECONDS",
        help="added to an odometry sequence's times.txt for the stamps (default 0)",
    )
    return parser


def _convert_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """Convert what ``args.root`` holds: a raw drive, or an odometry root's ``--sequence``."""
    if is_raw_drive(args.root):
        if args.sequence is not None:
            parser.error(f"--sequence: {args.root} is a KITTI raw drive, which has no sequences")
        if args.start_time:
            parser.error("--start-time: a KITTI raw drive is stamped with its own timestamps")
        return convert_raw(args.root, args.out, storage=args.storage, cameras=args.cameras)
    if args.sequence is None:
        parser.error(
            f"--sequence: {args.root} is not a KITTI raw drive (no image_0X/data/), "
            "so it needs the sequence of an odometry root"
        )
    return convert(
        args.root,
        args.sequence,
        args.out,
        storage=args.storage,
        start_time_s=args.start_time,
        cameras=args.cameras,
    )


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        count = _convert_args(parser, args)
    except DataError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {count} stereo frames to {args.out} ({args.storage})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
