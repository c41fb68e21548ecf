"""OXTS GPS/IMU packets of KITTI raw drives -> IMU poses, as the KITTI devkit and pykitti do.

A packet (``oxts/data/NNNNNNNNNN.txt``) is one line of 30 numbers: latitude and longitude
(degrees), altitude (m), roll, pitch and yaw (rad), then velocities, accelerations, angular
rates, accuracies and status fields. Positions come from a Mercator projection whose scale is
the cosine of the first packet's latitude, with the first packet's position as the origin; the
rotation is ``Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from sganvo_ros.data.errors import DataError
from sganvo_ros.data.kitti import read_text

EARTH_RADIUS_M = 6378137.0
OXTS_FIELDS = 30
# What a packet must hold to be a pose: the name of each of the first six fields.
POSE_FIELDS = ("lat", "lon", "alt", "roll", "pitch", "yaw")


def read_oxts_packet(path: Path) -> np.ndarray:
    """Read one OXTS packet file's 30 numbers; the pose fields must be finite and in range."""
    lines = [
        (number, line)
        for number, line in enumerate(read_text(path).splitlines(), start=1)
        if line.strip()
    ]
    if len(lines) != 1:
        raise DataError(f"{path}: {len(lines)} lines, an OXTS packet is one line")
    number, line = lines[0]
    try:
        values = np.array([float(v) for v in line.split()], dtype=np.float64)
    except ValueError:
        raise DataError(f"{path}:{number}: not a number in {line.strip()!r}") from None
    if values.size != OXTS_FIELDS:
        raise DataError(f"{path}:{number}: {values.size} numbers, an OXTS packet has 30")
    for name, value in zip(POSE_FIELDS, values, strict=False):
        if not math.isfinite(value):
            raise DataError(f"{path}:{number}: {name} {value} is not finite")
    latitude, longitude = values[0], values[1]
    if not (-90 < latitude < 90 and -180 <= longitude <= 180):
        raise DataError(
            f"{path}:{number}: latitude {latitude:g} and longitude {longitude:g} are not on "
            "Earth (degrees, -90 < lat < 90, -180 <= lon <= 180)"
        )
    return values


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def imu_poses(packets: np.ndarray) -> np.ndarray:
    """``T_world_imu`` (N x 4 x 4) of OXTS packets (N x 30): east-north-up, first at the origin."""
    scale = math.cos(math.radians(packets[0, 0]))
    latitude, longitude, altitude = packets[:, 0], packets[:, 1], packets[:, 2]
    positions = np.stack(
        [
            scale * EARTH_RADIUS_M * np.radians(longitude),
            scale * EARTH_RADIUS_M * np.log(np.tan(np.radians(90.0 + latitude) / 2)),
            altitude,
        ],
        axis=1,
    )
    poses = np.tile(np.eye(4), (len(packets), 1, 1))
    poses[:, :3, 3] = positions - positions[0]
    for pose, (roll, pitch, yaw) in zip(poses, packets[:, 3:6], strict=True):
        pose[:3, :3] = _rotation(roll, pitch, yaw)
    return poses
