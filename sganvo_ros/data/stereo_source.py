"""One entry point for stereo frames, whatever holds them: a bag or a KITTI odometry root."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from sganvo_ros.data.bag_reader import DEFAULT_TOLERANCE_S, StereoBagReader
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.topics import StereoTopics


def is_kitti_root(path: Path) -> bool:
    return (path / "sequences").is_dir()


def open_stereo_source(
    path: str | Path,
    sequence: str | None = None,
    topics: StereoTopics | None = None,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
) -> Iterator[StereoFrame]:
    """Stream the stereo frames of a bag (folder, ``.mcap``, ``.db3``) or a KITTI root.

    A KITTI root (a folder holding ``sequences/``) needs ``sequence``; ``topics`` and
    ``tolerance_s`` apply to bags. Errors in the input raise :class:`DataError`.
    """
    path = Path(path)
    if path.is_dir() and is_kitti_root(path):
        if sequence is None:
            raise DataError(f"{path}: a KITTI odometry root needs a sequence (e.g. 09)")
        return KittiSequence(path, sequence).frames()
    if sequence is not None:
        raise DataError(
            f"{path}: not a KITTI odometry root (no sequences/), but a sequence was given"
        )
    return iter(StereoBagReader(path, topics=topics, tolerance_s=tolerance_s))
