"""The KITTI-like stereo rig that synthetic drives are filmed with.

KITTI odometry sequence 00's rectified colour camera (1241x376, fx = fy = 718.856) scaled to
the requested size, the way every resize in the project scales intrinsics (``fx, cx`` by the
width ratio, ``fy, cy`` by the height ratio), with KITTI's 0.54 m baseline, the camera 1.65 m
above the road and frames at 10 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KITTI_00_SIZE = (1241, 376)
KITTI_00_INTRINSICS = np.array(
    [[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]], dtype=np.float64
)
KITTI_BASELINE_M = 0.54
KITTI_CAMERA_HEIGHT_M = 1.65
KITTI_RATE_HZ = 10.0


@dataclass(frozen=True)
class CameraRig:
    width: int
    height: int
    intrinsics: np.ndarray
    baseline: float = KITTI_BASELINE_M
    camera_height: float = KITTI_CAMERA_HEIGHT_M
    rate_hz: float = KITTI_RATE_HZ

    def projection_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Rectified ``P_left = K [I|0]`` and ``P_right = K [I|0]`` with ``P[0,3] = -fx b``."""
        left = np.hstack([self.intrinsics, np.zeros((3, 1))])
        right = left.copy()
        right[0, 3] = -self.intrinsics[0, 0] * self.baseline
        return left, right


def kitti_rig(width: int, height: int) -> CameraRig:
    """Return KITTI sequence 00's rig with its intrinsics scaled to ``width`` x ``height``."""
    if width < 8 or height < 8:
        raise ValueError(f"image size {width}x{height} is too small (at least 8x8)")
    scale_x = width / KITTI_00_SIZE[0]
    scale_y = height / KITTI_00_SIZE[1]
    intrinsics = KITTI_00_INTRINSICS * np.array(
        [[scale_x, scale_x, scale_x], [1.0, scale_y, scale_y], [1.0, 1.0, 1.0]]
    )
    return CameraRig(width=width, height=height, intrinsics=intrinsics)
