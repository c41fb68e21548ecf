"""KITTI odometry pose files: one 3x4 ``T_world_cam`` a line, 12 numbers row-major.

Evaluation files may carry a leading frame index (13 numbers) and skip frames, so a file
reads into a frame-index array and an ``[N, 4, 4]`` pose array. Every program that reads or
writes trajectories goes through here, so both forms and their errors behave the same.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


class PoseFileError(ValueError):
    """A pose file that cannot be read; the message names the file and line."""


def read_poses(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI pose file in either form.

    Returns ``(frames, poses)``: frame indices ``[N]`` (0..N-1 for the 12-number form) and
    ``[N, 4, 4]`` float64 poses. NaN poses are kept, so evaluation can report them.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise PoseFileError(f"{path}: cannot read pose file ({err.strerror})") from None
    frames: list[int] = []
    rows: list[list[float]] = []
    form: int | None = None
    for number, line in enumerate(lines, start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) not in (12, 13):
            raise PoseFileError(
                f"{path}:{number}: expected 12 numbers (or a frame index and 12), "
                f"found {len(fields)}"
            )
        if form is None:
            form = len(fields)
        elif len(fields) != form:
            raise PoseFileError(f"{path}:{number}: mixes {form}- and {len(fields)}-number lines")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise PoseFileError(f"{path}:{number}: not a number in {line.strip()!r}") from None
        if form == 13:
            if not values[0].is_integer() or values[0] < 0:
                raise PoseFileError(
                    f"{path}:{number}: frame index {fields[0]!r} is not an integer"
                )
            frames.append(int(values[0]))
            values = values[1:]
        else:
            frames.append(len(frames))
        rows.append(values)
    if not rows:
        raise PoseFileError(f"{path}: no poses")
    frame_array = np.asarray(frames, dtype=np.int64)
    if np.any(np.diff(frame_array) <= 0):
        bad = int(np.argmax(np.diff(frame_array) <= 0)) + 1
        raise PoseFileError(f"{path}: frame indices must increase (entry {bad + 1})")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = np.asarray(rows, dtype=np.float64).reshape(-1, 3, 4)
    return frame_array, poses


def write_poses(path: str | Path, poses: np.ndarray, frames: np.ndarray | None = None) -> None:
    """Write ``[N, 4, 4]`` poses; with ``frames``, each line starts with its frame index."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flat = np.asarray(poses, dtype=np.float64)[:, :3, :].reshape(-1, 12)
    with path.open("w") as out:
        for i, row in enumerate(flat):
            numbers = " ".join(f"{v:.9e}" for v in row)
            out.write(f"{int(frames[i])} {numbers}\n" if frames is not None else numbers + "\n")
