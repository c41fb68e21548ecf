"""Tiny KITTI folders of the layouts users have: odometry's gray set and a raw ``_sync`` drive.

:func:`gray_sequence` turns a rendered ``sganvo-synth`` sequence into the grayscale download
(``image_0``/``image_1``, P0/P1 with their own focal length, so a reader that takes P2 shows).
:func:`raw_drive` writes a made-up but valid raw drive: random images, ``timestamps.txt``,
``calib_*.txt`` in the date folder and OXTS packets of a car driving east, then turning.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import cv2
import numpy as np

from sganvo_ros.data.kitti import read_calibration, write_calibration
from sganvo_ros.data.oxts import EARTH_RADIUS_M
from sganvo_ros.data.synth import synthesize

GRAY_FOCAL_SCALE = 1.25  # P0/P1 differ from P2/P3 by this focal length factor

DATE = "2011_09_26"
DRIVE = f"{DATE}_drive_0001_sync"
FIRST_STAMP = "2011-09-26 13:02:25.964389445"
PERIOD_NS = 103_000_000
FOCAL_PX, BASELINE_M = 20.0, 0.54
LEFT_OFFSET_M = 0.06  # camera 2 sits 6 cm left of camera 0, as in KITTI
LATITUDE = 49.0
# Velodyne in camera 0 (x forward -> z forward), the IMU in the Velodyne, camera 0's R_rect.
VELO_TO_CAM = np.array([[0.0, -1, 0, 0], [0, 0, -1, -0.08], [1, 0, 0, -0.27], [0, 0, 0, 1]])
IMU_TO_VELO = np.array([[1.0, 0, 0, -0.81], [0, 1, 0, 0.32], [0, 0, 1, -0.8], [0, 0, 0, 1]])
R_RECT = cv2.Rodrigues(np.array([0.0, 0.01, 0.0]))[0]
# Per frame: metres driven east since the first, and the yaw (rad, 0 = facing east).
EAST_M = (0.0, 1.0, 2.0, 3.0)
YAW = (0.0, 0.0, 0.1, 0.1)


def gray_sequence(
    root: Path, frames: int, size: tuple[int, int], keep_color: bool = False
) -> Path:
    """Render sequence 00 under ``root`` as KITTI's grayscale set; return the sequence folder."""
    synthesize(root, "00", frames=frames, size=size, seed=3)
    folder = root / "sequences" / "00"
    for color, gray in (("image_2", "image_0"), ("image_3", "image_1")):
        (folder / gray).mkdir()
        for path in sorted((folder / color).glob("*.png")):
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            cv2.imwrite(str(folder / gray / path.name), cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
        if not keep_color:
            shutil.rmtree(folder / color)
    calibration = read_calibration(folder / "calib.txt")
    gray_left, gray_right = calibration.p_left.copy(), calibration.p_right.copy()
    for matrix in (gray_left, gray_right):
        matrix[:2] *= GRAY_FOCAL_SCALE
        matrix[:2, 2] /= GRAY_FOCAL_SCALE  # the principal point stays
    write_calibration(
        folder / "calib.txt",
        {
            "P0": gray_left,
            "P1": gray_right,
            "P2": calibration.p_left,
            "P3": calibration.p_right,
            "Tr": np.hstack([np.eye(3), np.zeros((3, 1))]),
        },
    )
    return folder


def raw_projection(camera: int, width: int, height: int) -> np.ndarray:
    """``P_rect_0X`` of the made-up rig: cameras 0/2 left, 1/3 right, 2/3 6 cm to the left."""
    offset = {0: 0.0, 1: -BASELINE_M, 2: LEFT_OFFSET_M, 3: LEFT_OFFSET_M - BASELINE_M}[camera]
    return np.array(
        [
            [FOCAL_PX, 0, width / 2, FOCAL_PX * offset],
            [0, FOCAL_PX, height / 2, 0],
            [0, 0, 1, 0],
        ]
    )


def _numbers(values) -> str:
    return " ".join(f"{v:.9e}" for v in np.asarray(values, dtype=np.float64).reshape(-1))


def write_cam_to_cam(path: Path, width: int, height: int) -> None:
    lines = ["calib_time: 09-Jan-2012 13:57:47", "corner_dist: 9.950000e-02"]
    for camera in range(4):
        lines += [
            f"S_{camera:02d}: 1.392000e+03 5.120000e+02",
            f"K_{camera:02d}: {_numbers(np.eye(3) * 700)}",
            f"D_{camera:02d}: {_numbers(np.zeros(5))}",
            f"R_{camera:02d}: {_numbers(np.eye(3))}",
            f"T_{camera:02d}: {_numbers(np.zeros(3))}",
            f"S_rect_{camera:02d}: {_numbers([width, height])}",
            f"R_rect_{camera:02d}: {_numbers(R_RECT if camera == 0 else np.eye(3))}",
            f"P_rect_{camera:02d}: {_numbers(raw_projection(camera, width, height))}",
        ]
    path.write_text("\n".join(lines) + "\n")


def _write_rigid(path: Path, transform: np.ndarray, extra: str = "") -> None:
    path.write_text(
        "calib_time: 15-Mar-2012 11:37:16\n"
        f"R: {_numbers(transform[:3, :3])}\nT: {_numbers(transform[:3, 3])}\n{extra}"
    )


def oxts_line(east_m: float, yaw: float) -> str:
    """One OXTS packet ``east_m`` east of the first at ``LATITUDE``, level, heading ``yaw``."""
    longitude = 8.4 + math.degrees(east_m / (math.cos(math.radians(LATITUDE)) * EARTH_RADIUS_M))
    fields = [LATITUDE, longitude, 116.4, 0.0, 0.0, yaw] + [0.0] * 19 + [4, 10, 4, 4, 0]
    return " ".join(f"{v:.12g}" for v in fields) + "\n"


def timestamp(frame: int) -> str:
    nanoseconds = 964_389_445 + frame * PERIOD_NS
    seconds = 25 + nanoseconds // 1_000_000_000
    return f"2011-09-26 13:02:{seconds:02d}.{nanoseconds % 1_000_000_000:09d}"


def raw_drive(
    root: Path,
    frames: int = 3,
    size: tuple[int, int] = (32, 16),
    cameras: tuple[int, ...] = (0, 1, 2, 3),
    oxts: bool = True,
    extrinsics: bool = True,
) -> Path:
    """Write ``root/DATE/DRIVE`` with ``frames`` frames of ``cameras``; return the drive folder."""
    width, height = size
    date = root / DATE
    drive = date / DRIVE
    rng = np.random.default_rng(0)
    for camera in cameras:
        folder = drive / f"image_{camera:02d}"
        (folder / "data").mkdir(parents=True)
        shape = (height, width) if camera < 2 else (height, width, 3)
        for frame in range(frames):
            image = rng.integers(0, 256, shape, np.uint8)
            cv2.imwrite(str(folder / "data" / f"{frame:010d}.png"), image)
        (folder / "timestamps.txt").write_text("".join(timestamp(i) + "\n" for i in range(frames)))
    write_cam_to_cam(date / "calib_cam_to_cam.txt", width, height)
    if extrinsics:
        _write_rigid(date / "calib_velo_to_cam.txt", VELO_TO_CAM, "delta_f: 0 0\ndelta_c: 0 0\n")
        _write_rigid(date / "calib_imu_to_velo.txt", IMU_TO_VELO)
    if oxts:
        (drive / "oxts" / "data").mkdir(parents=True)
        for frame in range(frames):
            packet = oxts_line(EAST_M[frame], YAW[frame])
            (drive / "oxts" / "data" / f"{frame:010d}.txt").write_text(packet)
        (drive / "oxts" / "timestamps.txt").write_text(
            "".join(timestamp(i) + "\n" for i in range(frames))
        )
    return drive
