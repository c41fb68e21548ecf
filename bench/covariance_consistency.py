"""Does the odometer's covariance match its error? NEES on held-out drives, and its calibration.

A filter such as robot_localization's EKF trusts the covariance of every odometry message.
This runs the odometer over drives of ``config/shipped_drives.yaml`` (rendered into
``--data`` when missing) and compares each frame's motion error with its reported
covariance (:mod:`sganvo_ros.evaluate.consistency`):

1. **Calibration**, on training drives (``--calibrate``): the alignment's covariance is
   ``kappa sigma^2 H^-1`` plus ``s^2 t t^T`` along the step (:mod:`sganvo_ros.vo.covariance`);
   ``kappa`` and ``s`` are fitted so that the median NEES of the translation and of the
   rotation part each equal the chi-square median of 3 degrees of freedom. The median, not the
   likelihood: the errors have heavy tails (a sharp corner where the alignment settles in the
   wrong minimum), and a Gaussian fit lets those few frames inflate every other frame's
   covariance (maximum likelihood gave kappa 178 and a held-out NEES of 0.2 on the drives
   without such corners).
2. **Consistency**, on the held-out test drives (``--test``), one row per covariance:
   the network alone (the paper's method, no refinement and no fusion) with the fixed
   fallback, which is all it has; the default odometer with the fixed fallback (what the
   node published before), with the raw ``sigma^2 H^-1``, with the factors fitted in step 1,
   and with the factors ``OdometerConfig`` ships.

Every row scores the same frames: a frame without an alignment covariance (the refinement
was not kept) carries the fixed fallback in every row of the odometer, as the odometer does.
The first frame and lost frames are counted, not scored.

    .venv/bin/python bench/covariance_consistency.py [--frames 300] [--calibration-frames 150]

Writes ``bench/results/covariance_consistency.{json,md,png}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from machine import cpu_name
from tqdm import tqdm

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data.drive_list import find_drive, read_drive_list, render_drive
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.evaluate.consistency import CovarianceConsistency, motion_error
from sganvo_ros.evaluate.table import format_table
from sganvo_ros.vo.covariance import calibrated_covariance
from sganvo_ros.vo.odometer import Odometer, OdometerConfig, fixed_step_covariance

LOG = logging.getLogger("covariance_consistency")
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
KAPPAS = np.logspace(0.0, 3.0, 121)
SCALE_STDDEVS = np.linspace(0.0, 0.06, 61)
CHI2_MEDIAN_3 = 2.365973884375338  # the median of chi-square with 3 degrees of freedom


@dataclass
class Frame:
    """One scored frame: its estimated and true motion, and the pieces of its covariance."""

    estimate: np.ndarray
    truth: np.ndarray
    raw: np.ndarray  # the odometer's covariance with kappa 1 and s 0
    from_alignment: bool
    fixed: np.ndarray  # the fixed fallback for this frame


@dataclass
class DrivePass:
    frames: list[Frame] = field(default_factory=list)
    unscored: CovarianceConsistency = field(default_factory=CovarianceConsistency.empty)


def run_drive(odometer: Odometer, sequence: KittiSequence, frames: int) -> DrivePass:
    """Step the odometer over the first ``frames`` frames, keeping what NEES needs."""
    odometer.reset()
    result = DrivePass()
    previous_gt = None
    for position in tqdm(range(min(frames, len(sequence))), desc="frames", leave=False):
        frame = sequence.frame(position)
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        if estimate.covariance_source in ("first", "lost"):
            result.unscored.skip(estimate.covariance_source)
        else:
            result.frames.append(
                Frame(
                    estimate.t_prev_cur,
                    np.linalg.inv(previous_gt) @ frame.gt_pose,
                    estimate.step_covariance,
                    estimate.covariance_source == "alignment",
                    fixed_step_covariance(odometer.config, estimate.stereo_residual),
                )
            )
        if estimate.covariance_source != "lost":
            previous_gt = frame.gt_pose
    return result


def calibrated(frame: Frame, kappa: float, scale_stddev: float) -> np.ndarray:
    """Return the covariance the odometer reports for this frame with these factors."""
    if not frame.from_alignment:
        return frame.fixed
    return calibrated_covariance(frame.raw, frame.estimate[:3, 3], kappa, scale_stddev)


def fit_factors(frames: list[Frame]) -> tuple[float, float]:
    """``kappa`` and ``s`` whose median translation and rotation NEES match chi-square's."""
    aligned = [f for f in frames if f.from_alignment]
    if not aligned:
        raise SystemExit("error: no calibration frame has an alignment covariance")
    raw = np.stack([f.raw for f in aligned])
    errors = np.stack([motion_error(f.estimate, f.truth) for f in aligned])
    translations = np.stack([f.estimate[:3, 3] for f in aligned])
    along = translations[:, :, None] * translations[:, None, :]

    def median_nees(block: np.ndarray, error: np.ndarray) -> float:
        solved = np.linalg.solve(block, error[..., None])[..., 0]
        return float(np.median(np.einsum("ni,ni->n", error, solved))) / 3

    best, best_miss = (1.0, 0.0), np.inf
    for scale_stddev in SCALE_STDDEVS:
        for kappa in KAPPAS:
            translation = kappa * raw[:, :3, :3] + scale_stddev**2 * along
            rotation = kappa * raw[:, 3:, 3:]
            miss = sum(
                np.log(median_nees(block, error) * 3 / CHI2_MEDIAN_3) ** 2
                for block, error in ((translation, errors[:, :3]), (rotation, errors[:, 3:]))
            )
            if miss < best_miss:
                best, best_miss = (float(kappa), float(scale_stddev)), miss
    return best


def score(passes: list[DrivePass], covariance_of) -> dict:
    """NEES of the passes with each frame's covariance from ``covariance_of(frame)``."""
    consistency = CovarianceConsistency.empty()
    for drive in passes:
        consistency.merge(drive.unscored)
        for frame in drive.frames:
            consistency.add(frame.estimate, frame.truth, covariance_of(frame))
    return consistency.to_dict()


def plot(path: Path, frames: list[Frame], kappa: float, scale_stddev: float) -> None:
    """Predicted standard deviation against the actual error, forward and yaw, log-log."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 4), dpi=110)
    for column, (axis, label, unit) in enumerate(((2, "forward z", "m"), (4, "yaw", "rad"))):
        ax = figure.add_subplot(1, 2, column + 1)
        sigma = np.array([np.sqrt(calibrated(f, kappa, scale_stddev)[axis, axis]) for f in frames])
        error = np.array([abs(motion_error(f.estimate, f.truth)[axis]) for f in frames])
        ax.loglog(sigma, np.maximum(error, 1e-9), ".", ms=3, alpha=0.5)
        low, high = sigma.min() * 0.5, sigma.max() * 2
        ax.plot([low, high], [low, high], "k-", lw=1, label="|error| = sigma")
        ax.plot([low, high], [2 * low, 2 * high], "k--", lw=1, label="|error| = 2 sigma")
        ax.set_xlabel(f"reported sigma, {unit}")
        ax.set_ylabel(f"|error|, {unit}")
        ax.set_title(f"{label}, per frame")
        ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path)


def row(drive: str, covariance: str, result: dict) -> list[str]:
    def cell(part: str, key: str) -> str:
        value = result[part][key]
        return "-" if value is None else f"{value:.2f}"

    unscored = result["unscored"]
    return [
        drive,
        covariance,
        str(result["frames"]),
        f"{unscored['first']} / {unscored['lost']}",
        *(cell(part, "mean_nees") for part in ("full", "translation", "rotation")),
        *(cell(part, "inside_95") for part in ("full", "translation", "rotation")),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=None, help="default: the shipped model")
    parser.add_argument("--drives", type=Path, default=ROOT / "config/shipped_drives.yaml")
    parser.add_argument("--data", type=Path, default=ROOT / "runs/shipped_data/kitti")
    parser.add_argument(
        "--poses", type=Path, default=ROOT.parent / "shared/data/kitti_odometry_gt_poses"
    )
    parser.add_argument("--calibrate", nargs="+", default=["k00a", "r00", "s00"])
    parser.add_argument("--test", nargs="+", default=["10", "t10b", "t01", "t02"])
    parser.add_argument("--calibration-frames", type=int, default=150)
    parser.add_argument("--frames", type=int, default=300, help="frames of each test drive")
    parser.add_argument("--out", type=Path, default=RESULTS / "covariance_consistency")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    checkpoint = args.checkpoint or shipped_checkpoint()
    groups = read_drive_list(args.drives)
    shipped = OdometerConfig()
    raw_config = dataclasses.replace(shipped, covariance_scale=1.0, covariance_scale_stddev=0.0)
    network_config = dataclasses.replace(shipped, refine_iterations=0, stereo_depth=False)
    odometer = Odometer.from_checkpoint(checkpoint, config=raw_config)

    def drive_pass(name: str, frames: int) -> DrivePass:
        render_drive(find_drive(groups, name), args.data, args.poses)
        LOG.info("drive %s", name)
        return run_drive(odometer, KittiSequence(args.data, name), frames)

    calibration = [drive_pass(name, args.calibration_frames) for name in args.calibrate]
    kappa, scale_stddev = fit_factors([f for p in calibration for f in p.frames])
    LOG.info("fitted on %s: kappa %.4g, s %.4g", ", ".join(args.calibrate), kappa, scale_stddev)
    tests = {name: drive_pass(name, args.frames) for name in args.test}
    odometer.reconfigure(network_config)
    networks = {name: drive_pass(name, args.frames) for name in args.test}

    covariances = {
        "the network alone: fixed fallback": None,
        "default odometer: fixed fallback": lambda f: f.fixed,
        "default odometer: sigma^2 H^-1": lambda f: calibrated(f, 1.0, 0.0),
        f"default odometer: fitted (kappa {kappa:.3g}, s {scale_stddev:.3g})": (
            lambda f: calibrated(f, kappa, scale_stddev)
        ),
        f"default odometer: shipped (kappa {shipped.covariance_scale:g}, "
        f"s {shipped.covariance_scale_stddev:g})": (
            lambda f: calibrated(f, shipped.covariance_scale, shipped.covariance_scale_stddev)
        ),
    }
    results: dict = {"kappa": kappa, "scale_stddev": scale_stddev, "drives": {}}
    rows = []
    for drive in [*args.test, "all"]:
        chosen = list(tests.values()) if drive == "all" else [tests[drive]]
        chosen_network = list(networks.values()) if drive == "all" else [networks[drive]]
        results["drives"][drive] = {}
        for name, covariance_of in covariances.items():
            if covariance_of is None:
                result = score(chosen_network, lambda f: f.fixed)
            else:
                result = score(chosen, covariance_of)
            results["drives"][drive][name] = result
            rows.append(row(drive, name, result))
    header = [
        "drive", "covariance", "frames", "first / lost", "NEES", "NEES t", "NEES r",
        "in 95 %", "in 95 % t", "in 95 % r",
    ]  # fmt: skip
    machine = f"{cpu_name()}, one torch thread, torch {torch.__version__}"
    table = format_table(header, rows)
    text = (
        f"Calibrated on {', '.join(args.calibrate)} ({args.calibration_frames} frames each); "
        f"scored on {', '.join(args.test)} ({args.frames} frames each); {machine}.\n\n{table}\n"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=2) + "\n")
    plot(args.out.with_suffix(".png"), [f for p in tests.values() for f in p.frames],
         shipped.covariance_scale, shipped.covariance_scale_stddev)  # fmt: skip
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
