"""PNG plots of an odometry evaluation: the path seen from above and the error per length.

Drawn on a bare ``Figure`` (the Agg canvas), so plotting needs no display and changes no
global matplotlib state of the program that calls it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def plot_top_view(
    path: str | Path, gt_positions: np.ndarray, est_positions: np.ndarray, title: str
) -> None:
    """Write the x-z top view of ground truth against the estimate (camera frame, metres)."""
    figure = Figure(figsize=(6, 6), dpi=100)
    axes = figure.add_subplot()
    axes.plot(gt_positions[:, 0], gt_positions[:, 2], "k-", linewidth=1.5, label="ground truth")
    axes.plot(est_positions[:, 0], est_positions[:, 2], "r-", linewidth=1.0, label="estimate")
    axes.plot(gt_positions[0, 0], gt_positions[0, 2], "ks", label="start")
    axes.set_xlabel("x [m]")
    axes.set_ylabel("z [m]")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="best")
    axes.set_title(title)
    figure.tight_layout()
    figure.savefig(Path(path))


def plot_segment_errors(path: str | Path, per_length: dict, title: str) -> None:
    """Write t_rel and r_rel against segment length from ``summarise()['per_length']``."""
    lengths = [float(k) for k in per_length]
    t_rel = [
        np.nan if v["t_rel_percent"] is None else v["t_rel_percent"] for v in per_length.values()
    ]
    r_rel = [
        np.nan if v["r_rel_deg_per_100m"] is None else v["r_rel_deg_per_100m"]
        for v in per_length.values()
    ]
    figure = Figure(figsize=(10, 4), dpi=100)
    left, right = figure.subplots(1, 2)
    left.plot(lengths, t_rel, "bo-")
    left.set_xlabel("segment length [m]")
    left.set_ylabel("translation error [%]")
    right.plot(lengths, r_rel, "bo-")
    right.set_xlabel("segment length [m]")
    right.set_ylabel("rotation error [deg/100 m]")
    for axes in (left, right):
        axes.grid(True, linewidth=0.3)
        axes.set_ylim(bottom=0)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(Path(path))
