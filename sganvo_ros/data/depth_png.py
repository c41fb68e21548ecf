"""KITTI depth PNGs: 16-bit, metres x 256, 0 where there is no depth."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from sganvo_ros.data.errors import DataError

DEPTH_SCALE = 256.0
MAX_DEPTH_M = 65535.0 / DEPTH_SCALE


def read_depth_png(path: str | Path) -> np.ndarray:
    """Read a KITTI depth PNG as float32 metres (``HxW``), 0 where there is none."""
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise DataError(f"{path}: cannot read depth PNG")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise DataError(
            f"{path}: a depth PNG must be 16-bit single-channel, got {raw.dtype} {raw.shape}"
        )
    return raw.astype(np.float32) / DEPTH_SCALE


def write_depth_png(path: str | Path, depth_m: np.ndarray) -> None:
    """Write metres as a KITTI depth PNG; depths <= 0, non-finite or beyond 256 m become 0."""
    depth = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(depth) & (depth > 0) & (depth <= MAX_DEPTH_M)
    raw = np.zeros(depth.shape, dtype=np.uint16)
    raw[valid] = np.round(depth[valid] * DEPTH_SCALE).astype(np.uint16)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), raw):
        raise DataError(f"{path}: cannot write depth PNG")
