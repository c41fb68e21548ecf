"""The stereo rigs that synthetic drives are filmed with: KITTI's, and robots' cameras.

``kitti`` is KITTI odometry sequence 00's rectified colour camera (1241x376, fx = fy =
718.856) scaled to the requested size (``fx, cx`` by the width ratio, ``fy, cy`` by the
height ratio: a camera defined at that size, which the renderer films exactly, not an image
resized; every drive since the first was rendered so), with KITTI's 0.54 m baseline,
the camera 1.65 m above the road and frames at 10 Hz. The other presets (``RIGS``) are stereo
cameras robots carry, with square pixels and the principal point at the image centre, mounted
lower than a car's; :func:`make_rig` resizes one and replaces its focal length, baseline or
height, so a drive can be filmed the way a given robot sees it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

KITTI_00_SIZE = (1241, 376)
KITTI_00_INTRINSICS = np.array(
    [[718.856, 0.0, 607.1928], [0.0, 718.856, 185.2157], [0.0, 0.0, 1.0]], dtype=np.float64
)
KITTI_BASELINE_M = 0.54
KITTI_CAMERA_HEIGHT_M = 1.65
KITTI_RATE_HZ = 10.0
KITTI_DEFAULT_SIZE = (416, 128)  # the project's training size
MAX_BASELINE_M = 2.0  # wider is no stereo camera, a typo of millimetres for metres
MAX_CAMERA_HEIGHT_M = 5.0  # higher than a truck's roof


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


@dataclass(frozen=True)
class RigPreset:
    """A stereo camera as calibrated: its intrinsics at ``size``, baseline and mounting height.

    ``default_size`` is the size a rig gets when none is asked for (None: ``size``); KITTI's
    calibration is at its full 1241x376 but the project films it at 416x128.
    """

    size: tuple[int, int]
    intrinsics: np.ndarray
    baseline: float
    camera_height: float
    default_size: tuple[int, int] | None = None

    def at_size(self, width: int, height: int) -> CameraRig:
        """Return the rig with its intrinsics scaled to ``width`` x ``height``."""
        if width < 8 or height < 8:
            raise ValueError(f"image size {width}x{height} is too small (at least 8x8)")
        scale_x = width / self.size[0]
        scale_y = height / self.size[1]
        intrinsics = self.intrinsics * np.array(
            [[scale_x, scale_x, scale_x], [1.0, scale_y, scale_y], [1.0, 1.0, 1.0]]
        )
        return CameraRig(width, height, intrinsics, self.baseline, self.camera_height)


def _centred(
    width: int, height: int, focal: float, baseline: float, camera_height: float
) -> RigPreset:
    """Return a preset with square pixels and the principal point at the image centre."""
    intrinsics = np.array(
        [[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]]
    )
    return RigPreset((width, height), intrinsics, baseline, camera_height)


RIGS = {
    # 81.6 deg horizontal field of view at any size; a car's roof. KITTI's own principal
    # point, and at 416x128 pixels 1.6 % wider than tall (fy = 1.016 fx: 1241x376 squeezed).
    "kitti": RigPreset(
        KITTI_00_SIZE,
        KITTI_00_INTRINSICS,
        KITTI_BASELINE_M,
        KITTI_CAMERA_HEIGHT_M,
        KITTI_DEFAULT_SIZE,
    ),
    # 80.2 deg: a ZED-like camera (VGA) on a small wheeled robot.
    "zed": _centred(640, 480, 380.0, 0.12, 0.5),
    # 90.0 deg: an Intel RealSense D435's infrared pair, low on a small robot.
    "realsense_d435": _centred(848, 480, 424.0, 0.05, 0.3),
    # 72.1 deg: a Luxonis OAK-D's mono pair.
    "oak_d": _centred(640, 400, 440.0, 0.075, 0.4),
    # 84.9 deg: a ZED at HD720 on a larger robot, a metre up.
    "zed_hd720": _centred(1280, 720, 700.0, 0.12, 1.0),
}


def kitti_rig(width: int, height: int) -> CameraRig:
    """Return KITTI sequence 00's rig with its intrinsics scaled to ``width`` x ``height``."""
    return RIGS["kitti"].at_size(width, height)


def make_rig(
    name: str,
    size: tuple[int, int] | None = None,
    fx: float | None = None,
    baseline: float | None = None,
    camera_height: float | None = None,
) -> CameraRig:
    """Return preset ``name`` at ``size`` with ``fx`` (= fy), ``baseline`` or height replaced.

    A ``size`` other than the preset's scales its intrinsics; ``fx`` is the focal length at
    the final size and keeps the principal point. None keeps the preset's value.
    """
    if name not in RIGS:
        raise ValueError(f"unknown rig {name!r} (use {', '.join(RIGS)})")
    if fx is not None and not (math.isfinite(fx) and fx > 0):
        raise ValueError(f"fx must be a finite number of pixels > 0, got {fx:g}")
    if baseline is not None and not 0 < baseline <= MAX_BASELINE_M:
        raise ValueError(f"baseline must be in (0, {MAX_BASELINE_M:g}] m, got {baseline:g}")
    if camera_height is not None and not 0 < camera_height <= MAX_CAMERA_HEIGHT_M:
        raise ValueError(
            f"camera_height must be in (0, {MAX_CAMERA_HEIGHT_M:g}] m, got {camera_height:g}"
        )
    preset = RIGS[name]
    rig = preset.at_size(*(size or preset.default_size or preset.size))
    if fx is not None:
        intrinsics = rig.intrinsics.copy()
        intrinsics[0, 0] = intrinsics[1, 1] = fx
        rig = dataclasses.replace(rig, intrinsics=intrinsics)
    if baseline is not None:
        rig = dataclasses.replace(rig, baseline=baseline)
    if camera_height is not None:
        rig = dataclasses.replace(rig, camera_height=camera_height)
    return rig
