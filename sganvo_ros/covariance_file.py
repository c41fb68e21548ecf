"""``covariance.txt``: each frame's 6x6 step covariance, beside ``trajectory.txt``.

One line per line of the trajectory file, in the same form: 36 numbers (the covariance,
row-major), or a frame index and 36 when the trajectory's lines carry frame indices. The
covariance is that of the frame's motion since the previous estimated frame, in the previous
camera's optical axes, ordered ``[x, y, z, rx, ry, rz]`` with rotation as axis-angle
(:mod:`sganvo_ros.vo.covariance`). The first frame has no motion: all zeros.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

ENTRIES = 36


class CovarianceFileError(ValueError):
    """A covariance file that cannot be read; the text names the file and line."""


def write_covariances(
    path: str | Path, covariances: np.ndarray, frames: np.ndarray | None = None
) -> None:
    """Write ``[N, 6, 6]`` covariances; with ``frames``, each line starts with its index."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    flat = np.asarray(covariances, dtype=np.float64).reshape(-1, ENTRIES)
    with path.open("w") as out:
        for i, row in enumerate(flat):
            numbers = " ".join(f"{v:.12e}" for v in row)
            out.write(f"{int(frames[i])} {numbers}\n" if frames is not None else numbers + "\n")


def read_covariances(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(frames, covariances [N, 6, 6])`` of a covariance file in either form."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise CovarianceFileError(f"{path}: cannot read ({err})") from None
    frames: list[int] = []
    rows: list[list[float]] = []
    for number, line in enumerate(lines, start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) not in (ENTRIES, ENTRIES + 1):
            raise CovarianceFileError(
                f"{path}:{number}: expected {ENTRIES} numbers (or a frame index and "
                f"{ENTRIES}), found {len(fields)}"
            )
        try:
            values = [float(field) for field in fields]
        except ValueError:
            raise CovarianceFileError(f"{path}:{number}: not a number") from None
        if not np.isfinite(values).all():
            raise CovarianceFileError(f"{path}:{number}: a covariance must be finite")
        frames.append(int(values.pop(0)) if len(values) > ENTRIES else len(frames))
        rows.append(values)
    if not rows:
        raise CovarianceFileError(f"{path}: no covariances")
    return np.asarray(frames, dtype=np.int64), np.asarray(rows).reshape(-1, 6, 6)
