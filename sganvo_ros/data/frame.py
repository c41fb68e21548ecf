"""One rectified stereo frame, the unit every data source yields."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class StereoFrame:
    """A left/right pair with its calibration and, where known, its ground-truth pose.

    ``left`` and ``right`` are ``HxWx3`` uint8 RGB; ``intrinsics`` is the left camera's 3x3
    (float64, for this image size); ``baseline`` is in metres; ``gt_pose`` is the 4x4
    ``T_world_cam`` of the left camera or ``None``; ``index`` counts frames from 0 in the source.
    """

    left: np.ndarray
    right: np.ndarray
    intrinsics: np.ndarray
    baseline: float
    stamp_ns: int
    gt_pose: np.ndarray | None
    index: int
