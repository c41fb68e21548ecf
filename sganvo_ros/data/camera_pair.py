"""KITTI's two rectified stereo pairs: the colour cameras 2 and 3, the grayscale cameras 0 and 1.

A folder (odometry or raw) may hold either set or both; ``auto`` takes the colour pair where
both its image folders exist and the grayscale pair otherwise, and says which in the log.
The pair fixes the image folders, the calibration keys, the bag topics, the frame ids and the
encoding the bag carries (``rgb8`` or ``mono8``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from sganvo_ros.data.errors import DataError
from sganvo_ros.data.topics import StereoTopics

LOG = logging.getLogger(__name__)

CAMERA_CHOICES = ("auto", "color", "gray")


@dataclass(frozen=True)
class CameraPair:
    """One KITTI stereo pair: ``name`` (``color`` or ``gray``) and its camera numbers."""

    name: str
    left: int
    right: int
    encoding: str

    @property
    def left_frame_id(self) -> str:
        return f"camera_{self.name}_left"

    @property
    def right_frame_id(self) -> str:
        return f"camera_{self.name}_right"

    @property
    def topics(self) -> StereoTopics:
        """DESIGN's bag topics for this pair (``/kitti/camera_gray_left/...`` for gray)."""
        return StereoTopics(
            left_image=f"/kitti/{self.left_frame_id}/image_rect",
            right_image=f"/kitti/{self.right_frame_id}/image_rect",
            left_info=f"/kitti/{self.left_frame_id}/camera_info",
            right_info=f"/kitti/{self.right_frame_id}/camera_info",
        )


COLOR = CameraPair("color", 2, 3, "rgb8")
GRAY = CameraPair("gray", 0, 1, "mono8")
PAIRS = {"color": COLOR, "gray": GRAY}


def choose_cameras(choice: str, has_pair: Callable[[CameraPair], bool], where: str) -> CameraPair:
    """Resolve ``choice`` (``auto``, ``color``, ``gray``) for the folder ``where``.

    ``has_pair`` tells whether the folder holds a pair's images; ``auto`` prefers colour.
    """
    if choice in PAIRS:
        return PAIRS[choice]
    if choice != "auto":
        raise DataError(f"unknown cameras {choice!r} (use {', '.join(CAMERA_CHOICES)})")
    for pair in (COLOR, GRAY):
        if has_pair(pair):
            LOG.info("%s: reading the %s cameras %d, %d", where, pair.name, pair.left, pair.right)
            return pair
    raise DataError(
        f"{where}: no stereo images of either pair (colour cameras 2 and 3, gray cameras 0 and 1)"
    )
