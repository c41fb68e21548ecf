"""The stereo bag topic names, DESIGN's defaults (those of the common kitti2bag converters)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict


@dataclass(frozen=True)
class StereoTopics:
    left_image: str = "/kitti/camera_color_left/image_rect"
    right_image: str = "/kitti/camera_color_right/image_rect"
    left_info: str = "/kitti/camera_color_left/camera_info"
    right_info: str = "/kitti/camera_color_right/camera_info"
    ground_truth: str = "/kitti/ground_truth/odom"

    def to_dict(self) -> dict[str, Any]:
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> StereoTopics:
        return from_plain_dict(cls, values)
