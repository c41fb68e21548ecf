"""Drive lists: YAML groups of synthetic drives (``config/shipped_drives.yaml``), rendered by name.

A drive names ``name``, ``frames`` and ``seed``, and either a ``trajectory`` (a KITTI pose
file's name, with ``start``) or a random ``profile`` (``sganvo-synth --profile``); ``noise``,
``exposure_step`` and ``pixel_samples`` set the sensor as ``--noise``, ``--exposure-steps`` and
``--pixel-samples`` do, and ``rig``
(a preset of :mod:`sganvo_ros.data.camera_rig`, default kitti), ``fx``, ``baseline`` and
``camera_height`` the camera as ``--rig``, ``--fx``, ``--baseline`` and ``--camera-height``
do. The training script, the benchmarks and the tests all render a drive from the same entry,
so a drive of one name is the same drive everywhere.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import yaml

from sganvo_ros.data.camera_rig import CameraRig, make_rig
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.synth import synthesize
from sganvo_ros.data.synth_sensor import SensorModel

GROUPS = ("train", "validation", "test")


def read_drive_list(path: str | Path) -> dict[str, list[dict]]:
    """Return the groups of a drive list, each a list of drive entries."""
    path = Path(path)
    try:
        groups = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise DataError(f"{path}: cannot read the drive list ({err})") from None
    if not isinstance(groups, dict) or not set(groups) <= set(GROUPS):
        raise DataError(f"{path}: a drive list has the groups {', '.join(GROUPS)}")
    return {group: list(groups.get(group) or []) for group in GROUPS}


def find_drive(groups: dict[str, list[dict]], name: str) -> dict:
    """Return the entry of the drive called ``name``."""
    for drives in groups.values():
        for drive in drives:
            if str(drive["name"]) == name:
                return drive
    raise DataError(f"no drive called {name!r} in the drive list")


def drive_rig(drive: dict) -> CameraRig:
    """Return the rig a drive entry films through (KITTI's at 416x128 where it names none)."""
    try:
        fx, baseline, camera_height = (
            None if drive.get(key) is None else float(drive[key])
            for key in ("fx", "baseline", "camera_height")
        )
        return make_rig(str(drive.get("rig", "kitti")), None, fx, baseline, camera_height)
    except (TypeError, ValueError) as err:
        raise DataError(f"drive {drive['name']}: {err}") from None


def render_drive(drive: dict, kitti_root: Path, poses: Path) -> Path:
    """Render ``drive`` into the KITTI folder ``kitti_root`` unless it is there; its folder."""
    name = str(drive["name"])
    folder = kitti_root / "sequences" / name
    if (kitti_root / "poses" / f"{name}.txt").exists():
        return folder
    shutil.rmtree(folder, ignore_errors=True)
    trajectory = drive.get("trajectory")
    return synthesize(
        kitti_root,
        name,
        frames=int(drive["frames"]),
        seed=int(drive["seed"]),
        trajectory=None if trajectory is None else poses / f"{trajectory}.txt",
        start=int(drive.get("start", 0)),
        profile=str(drive.get("profile", "random")),
        sensor=SensorModel(
            noise_sigma=float(drive.get("noise", SensorModel.noise_sigma)),
            exposure_step=float(drive.get("exposure_step", SensorModel.exposure_step)),
            pixel_samples=int(drive.get("pixel_samples", SensorModel.pixel_samples)),
        ),
        rig=drive_rig(drive),
    )
