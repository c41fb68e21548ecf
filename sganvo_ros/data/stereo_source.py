"""One entry point for stereo frames, whatever holds them: a bag, a KITTI root or raw drive."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from sganvo_ros.data.bag_reader import DEFAULT_TOLERANCE_S, StereoBagReader
from sganvo_ros.data.camera_pair import PAIRS
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.kitti_raw import KittiRawDrive, is_raw_drive
from sganvo_ros.data.topics import StereoTopics


def is_kitti_root(path: Path) -> bool:
    return (path / "sequences").is_dir()


def open_stereo_source(
    path: str | Path,
    sequence: str | None = None,
    topics: StereoTopics | None = None,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
    cameras: str = "auto",
) -> Iterator[StereoFrame]:
    """Stream the stereo frames of a bag (folder, ``.mcap``, ``.db3``) or a KITTI folder.

    A KITTI odometry root (a folder holding ``sequences/``) needs ``sequence``; a KITTI raw
    drive (``image_0X/data/``) has none. ``cameras`` (``auto``, ``color``, ``gray``) picks a
    KITTI folder's pair, or a bag's DESIGN topics where ``topics`` is not given; ``topics`` and
    ``tolerance_s`` apply to bags. Errors in the input raise :class:`DataError`.
    """
    path = Path(path)
    if path.is_dir() and is_kitti_root(path):
        if sequence is None:
            raise DataError(f"{path}: a KITTI odometry root needs a sequence (e.g. 09)")
        return KittiSequence(path, sequence, cameras).frames()
    if sequence is not None:
        raise DataError(
            f"{path}: not a KITTI odometry root (no sequences/), but a sequence was given"
        )
    if path.is_dir() and is_raw_drive(path):
        return KittiRawDrive(path, cameras).frames()
    if cameras not in (*PAIRS, "auto"):
        raise DataError(f"unknown cameras {cameras!r} (use auto, {', '.join(PAIRS)})")
    if topics is None and cameras in PAIRS:
        topics = PAIRS[cameras].topics
    return iter(StereoBagReader(path, topics=topics, tolerance_s=tolerance_s))
