"""The calibration files of a KITTI raw date folder: ``calib_cam_to_cam.txt`` and extrinsics.

``calib_cam_to_cam.txt`` gives each camera's rectified ``P_rect_0X`` (relative to rectified
camera 0), its rectified image size ``S_rect_0X`` and camera 0's rectifying rotation
``R_rect_00``. ``calib_velo_to_cam.txt`` (the Velodyne in camera 0) and
``calib_imu_to_velo.txt`` (the IMU in the Velodyne) give ``R`` and ``T``; chained, they place
the IMU in a rectified camera, which turns OXTS poses into camera poses. Each line is
``KEY: numbers``; errors name the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sganvo_ros.data.camera_pair import CameraPair
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.kitti import (
    KittiCalibration,
    check_projection,
    read_text,
    stereo_calibration,
)

# Lines whose value is text, not numbers (``calib_time: 09-Jan-2012 13:57:47``).
TEXT_KEYS = {"calib_time"}
ROTATION_TOLERANCE = 1e-3  # the files hold 7 significant digits


def read_calib_file(path: Path) -> dict[str, tuple[np.ndarray, int]]:
    """Every ``KEY: numbers`` line of a raw calibration file, with its line number."""
    if not path.is_file():
        raise DataError(f"{path}: no such calibration file")
    table: dict[str, tuple[np.ndarray, int]] = {}
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        key, colon, rest = line.partition(":")
        key = key.strip()
        if not colon:
            raise DataError(f"{path}:{number}: not a 'KEY: values' line: {line.strip()!r}")
        if key in TEXT_KEYS:
            continue
        try:
            values = np.array([float(v) for v in rest.split()], dtype=np.float64)
        except ValueError:
            raise DataError(f"{path}:{number}: not a number in {line.strip()!r}") from None
        if not np.isfinite(values).all():
            raise DataError(f"{path}:{number}: {key} has a value that is not finite")
        table[key] = (values, number)
    return table


def _values(path: Path, table: dict, key: str, count: int) -> tuple[np.ndarray, int]:
    if key not in table:
        raise DataError(f"{path}: missing {key}")
    values, number = table[key]
    if values.size != count:
        raise DataError(f"{path}:{number}: {key} has {values.size} numbers, not {count}")
    return values, number


def _rotation(path: Path, table: dict, key: str) -> np.ndarray:
    values, number = _values(path, table, key, 9)
    rotation = values.reshape(3, 3)
    if not (
        np.allclose(rotation @ rotation.T, np.eye(3), atol=ROTATION_TOLERANCE)
        and np.linalg.det(rotation) > 0
    ):
        raise DataError(f"{path}:{number}: {key} is not a rotation matrix")
    return rotation


def read_rigid(path: Path) -> np.ndarray:
    """Return the 4x4 transform of ``R`` (9 numbers) and ``T`` (3) in an extrinsics file."""
    table = read_calib_file(path)
    transform = np.eye(4)
    transform[:3, :3] = _rotation(path, table, "R")
    transform[:3, 3] = _values(path, table, "T", 3)[0]
    return transform


@dataclass(frozen=True)
class RawCameraCalibration:
    """A stereo pair of ``calib_cam_to_cam.txt``: its P, its image size, camera 0's R_rect."""

    path: Path
    stereo: KittiCalibration
    size: tuple[int, int]  # width, height of the rectified images
    size_key: str
    size_line: int
    rectification: np.ndarray  # R_rect_00 as 4x4: unrectified camera 0 -> rectified camera 0

    def imu_in_camera(self, velo_to_cam: Path, imu_to_velo: Path) -> np.ndarray:
        """``T_cam_imu``: IMU coordinates -> the pair's rectified left camera's (pykitti's)."""
        offset = np.eye(4)  # rectified camera 0 -> the left camera: K^-1 P[:, 3]
        offset[:3, 3] = np.linalg.solve(self.stereo.left_intrinsics, self.stereo.p_left[:, 3])
        return offset @ self.rectification @ read_rigid(velo_to_cam) @ read_rigid(imu_to_velo)


def read_cam_to_cam(path: Path, cameras: CameraPair) -> RawCameraCalibration:
    """Parse ``calib_cam_to_cam.txt`` for one pair: ``P_rect``, ``S_rect`` and ``R_rect_00``."""
    table = read_calib_file(path)
    keys = (f"P_rect_{cameras.left:02d}", f"P_rect_{cameras.right:02d}")
    matrices, lines = {}, {}
    for key in keys:
        values, number = _values(path, table, key, 12)
        matrices[key], lines[key] = values.reshape(3, 4), number
        check_projection(path, number, key, matrices[key])
    stereo = stereo_calibration(path, matrices, lines, keys)
    size_key = f"S_rect_{cameras.left:02d}"
    size, size_line = _values(path, table, size_key, 2)
    if not (np.all(size >= 1) and np.all(size == np.round(size))):
        raise DataError(f"{path}:{size_line}: {size_key} {size.tolist()} is not an image size")
    rectification = np.eye(4)
    rectification[:3, :3] = _rotation(path, table, "R_rect_00")
    return RawCameraCalibration(
        path=path,
        stereo=stereo,
        size=(int(size[0]), int(size[1])),
        size_key=size_key,
        size_line=size_line,
        rectification=rectification,
    )
