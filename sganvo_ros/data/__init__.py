"""Data layer: KITTI folders, synthetic drives, kitti2bag, bags -> frames and training windows.

The names below are the API the odometer, node, trainer and evaluator use. The torch-based
window dataset loads on first use, so frame readers and the CLIs start without torch.
"""

from __future__ import annotations

from typing import Any

from sganvo_ros.data.bag_reader import DEFAULT_TOLERANCE_S, StereoBagReader
from sganvo_ros.data.depth_png import read_depth_png, write_depth_png
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.frame import StereoFrame
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.stereo_source import open_stereo_source
from sganvo_ros.data.topics import StereoTopics

_LAZY = {
    "AugmentConfig": "sganvo_ros.data.augment",
    "StereoWindowDataset": "sganvo_ros.data.bag_dataset",
    "WindowConfig": "sganvo_ros.data.bag_dataset",
}

__all__ = [
    "DEFAULT_TOLERANCE_S",
    "AugmentConfig",
    "DataError",
    "KittiSequence",
    "StereoBagReader",
    "StereoFrame",
    "StereoTopics",
    "StereoWindowDataset",
    "WindowConfig",
    "open_stereo_source",
    "read_depth_png",
    "write_depth_png",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
