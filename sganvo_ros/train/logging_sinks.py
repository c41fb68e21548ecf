"""Where a run's numbers and pictures go: a progress bar, TensorBoard and a CSV file.

The CSV holds exactly the scalars TensorBoard gets, one ``step,tag,value`` row each (long form,
so validation metrics and loss terms share one file without a fixed header). On resume both
files are cut back to the checkpoint's step, so a resumed run's logs read like an uninterrupted
run's.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import matplotlib
import numpy as np
import torch
from tqdm import tqdm

CSV_HEADER = ["step", "tag", "value", "wall_time"]


class CsvScalars:
    """Append-only ``scalars.csv``; flushed each write so a SIGKILL keeps what was logged."""

    def __init__(self, path: Path, resume_step: int | None) -> None:
        self.path = path
        if resume_step is not None and path.exists():
            _truncate_after(path, resume_step)
        fresh = not path.exists() or path.stat().st_size == 0
        self._file = path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if fresh:
            self._writer.writerow(CSV_HEADER)
            self._file.flush()

    def write(self, step: int, scalars: dict[str, float]) -> None:
        now = time.time()
        for tag, value in scalars.items():
            self._writer.writerow([step, tag, repr(float(value)), f"{now:.3f}"])
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def _truncate_after(path: Path, step: int) -> None:
    """Drop rows logged after ``step`` (they belong to iterations the resume repeats)."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    kept = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) <= step] if rows else []
    with path.open("w", newline="") as handle:
        csv.writer(handle).writerows(kept)


def read_scalars(path: str | Path) -> dict[str, list[tuple[int, float]]]:
    """Read ``scalars.csv`` back as ``{tag: [(step, value), ...]}`` (for tests and plots)."""
    series: dict[str, list[tuple[int, float]]] = {}
    with Path(path).open(newline="") as handle:
        for row in csv.DictReader(handle):
            series.setdefault(row["tag"], []).append((int(row["step"]), float(row["value"])))
    return series


def depth_colormap(depth: torch.Tensor, max_depth: float | None = None) -> torch.Tensor:
    """Colour a ``[1,H,W]`` depth map by inverse depth (near is bright), as ``[3,H,W]``."""
    inverse = 1.0 / depth.detach().float().clamp_min(1e-3)
    if max_depth is not None:
        inverse = inverse.clamp_min(1.0 / max_depth)
    low, high = inverse.min(), inverse.max()
    normalised = ((inverse - low) / (high - low).clamp_min(1e-8)).squeeze(0).cpu().numpy()
    rgb = matplotlib.colormaps["magma"](normalised)[..., :3]
    return torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))).float()


class RunLog:
    """The rank-0 sinks of one run; other ranks build it with ``enabled=False`` (silent)."""

    def __init__(
        self,
        out_dir: Path,
        *,
        enabled: bool,
        tensorboard: bool,
        csv_file: bool,
        progress_bar: bool,
        total: int,
        initial: int,
        resume_step: int | None,
    ) -> None:
        self.enabled = enabled
        self._writer = None
        self._csv = None
        self._bar = None
        if not enabled:
            return
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(
                str(out_dir / "tensorboard"),
                purge_step=resume_step + 1 if resume_step is not None else None,
            )
        if csv_file:
            self._csv = CsvScalars(out_dir / "scalars.csv", resume_step)
        if progress_bar:
            self._bar = tqdm(total=total, initial=initial, unit="it", dynamic_ncols=True)

    def scalars(self, step: int, values: dict[str, float]) -> None:
        if not self.enabled:
            return
        finite = {k: v for k, v in values.items() if v is not None}
        if self._writer is not None:
            for tag, value in finite.items():
                self._writer.add_scalar(tag, value, step)
        if self._csv is not None:
            self._csv.write(step, finite)

    def images(self, step: int, images: dict[str, torch.Tensor]) -> None:
        """Add ``[3,H,W]`` images in [0, 1] to TensorBoard."""
        if not self.enabled or self._writer is None:
            return
        for tag, image in images.items():
            self._writer.add_image(tag, image.detach().float().clamp(0, 1).cpu(), step)

    def progress(self, postfix: dict[str, float], windows_per_s: float) -> None:
        """Advance the bar by one iteration, showing the losses and the throughput."""
        if self._bar is None:
            return
        shown = {k: f"{v:.4g}" for k, v in postfix.items() if math.isfinite(v)}
        shown["win/s"] = f"{windows_per_s:.2f}"
        self._bar.set_postfix(shown, refresh=False)
        self._bar.update(1)

    def flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        if self._writer is not None:
            self._writer.close()
        if self._csv is not None:
            self._csv.close()
