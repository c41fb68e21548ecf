"""KITTI odometry pose files: one 3x4 ``T_world_cam`` a line, 12 numbers row-major.

Evaluation files may carry a leading frame index (13 numbers) and skip frames, so a file
reads into a frame-index array and an ``[N, 4, 4]`` pose array. Every program that reads or
writes trajectories goes through here, so both forms and their errors behave the same.

What a line may hold, checked at read time so that later math never meets it:

- A pose with a NaN or an infinity (``1e309`` reads as one) is kept as it is: it marks a
  frame the estimator failed on, and evaluation counts such poses and leaves them out.
- A finite pose must be rigid: its rotation part orthonormal within ``ROTATION_TOLERANCE``
  with a positive determinant (so 12 zeros, a projection matrix or a transposed line are
  refused), and its position within ``MAX_POSITION_M`` of the origin (so ``1e308`` never
  overflows into a distance or a squared error).
- A frame index is an integer from 0 to ``MAX_FRAME_INDEX``.

Every error is a :class:`PoseFileError` that names the file, and the line where one is at
fault.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_POSITION_M = 1e6  # a thousand kilometres: beyond any drive, far below float overflow
ROTATION_TOLERANCE = 1e-2  # on |R^T R - I|; printed digits and float32 chaining stay far below
MAX_FRAME_INDEX = 10**9  # three years of frames at 10 Hz


class PoseFileError(ValueError):
    """A pose file that cannot be read; the message names the file and line."""


def _text_lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except OSError as err:
        raise PoseFileError(f"{path}: cannot read pose file ({err.strerror})") from None
    try:
        return data.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError as err:
        line = data[: err.start].count(b"\n") + 1
        raise PoseFileError(
            f"{path}:{line}: not a text pose file (byte 0x{data[err.start]:02x} is not UTF-8)"
        ) from None


def _check_plausible(path: Path, line_numbers: list[int], poses: np.ndarray) -> None:
    """Refuse the first finite pose that is not rigid or lies beyond ``MAX_POSITION_M``."""
    finite = np.isfinite(poses).all(axis=(1, 2))
    rotations = poses[:, :3, :3]
    too_far = finite & (np.abs(poses[:, :3, 3]).max(axis=1) > MAX_POSITION_M)
    if too_far.any():
        at = int(np.argmax(too_far))
        raise PoseFileError(
            f"{path}:{line_numbers[at]}: position {poses[at, :3, 3].tolist()} is beyond "
            f"{MAX_POSITION_M:g} m"
        )
    # Entries of a rotation lie in [-1, 1]; checking that first keeps R^T R from overflowing.
    largest = np.abs(rotations).max(axis=(1, 2))
    safe = np.where(
        (finite & (largest <= 1 + ROTATION_TOLERANCE))[:, None, None], rotations, np.eye(3)
    )
    deviation = np.abs(np.swapaxes(safe, 1, 2) @ safe - np.eye(3)).max(axis=(1, 2))
    determinant = np.linalg.det(safe)
    not_rigid = finite & (
        (largest > 1 + ROTATION_TOLERANCE) | (deviation > ROTATION_TOLERANCE) | (determinant <= 0)
    )
    if not_rigid.any():
        at = int(np.argmax(not_rigid))
        found = (
            f"an entry of {largest[at]:.3g}"
            if largest[at] > 1 + ROTATION_TOLERANCE
            else f"|R^T R - I| = {deviation[at]:.2g}, det {determinant[at]:.3g}"
        )
        raise PoseFileError(
            f"{path}:{line_numbers[at]}: the rotation part (numbers 1-3, 5-7, 9-11) is not a "
            f"rotation ({found})"
        )


def read_poses(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI pose file in either form.

    Returns ``(frames, poses)``: frame indices ``[N]`` (0..N-1 for the 12-number form) and
    ``[N, 4, 4]`` float64 poses. Non-finite poses are kept, so evaluation can report them.
    """
    path = Path(path)
    frames: list[int] = []
    rows: list[list[float]] = []
    line_numbers: list[int] = []
    form: int | None = None
    for number, line in enumerate(_text_lines(path), start=1):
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
            index = values[0]
            if not (index.is_integer() and 0 <= index <= MAX_FRAME_INDEX):
                raise PoseFileError(
                    f"{path}:{number}: frame index {fields[0]!r} is not an integer "
                    f"from 0 to {MAX_FRAME_INDEX}"
                )
            frames.append(int(index))
            values = values[1:]
        else:
            frames.append(len(frames))
        rows.append(values)
        line_numbers.append(number)
    if not rows:
        raise PoseFileError(f"{path}: no poses")
    frame_array = np.asarray(frames, dtype=np.int64)
    if np.any(np.diff(frame_array) <= 0):
        bad = int(np.argmax(np.diff(frame_array) <= 0)) + 1
        raise PoseFileError(f"{path}:{line_numbers[bad]}: frame indices must increase")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = np.asarray(rows, dtype=np.float64).reshape(-1, 3, 4)
    _check_plausible(path, line_numbers, poses)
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
