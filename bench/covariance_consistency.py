"""Does the odometer's covariance match its error? NEES on held-out drives, and its calibration.

A filter such as robot_localization's EKF trusts the covariance of every odometry message.
This runs the odometer over drives of ``config/shipped_drives.yaml`` (rendered into
``--data`` when missing) and compares each frame's motion error with its reported
covariance (:mod:`sganvo_ros.evaluate.consistency`):

1. **Calibration**, for each stereo matcher and pair (wide or narrow,
   :func:`~sganvo_ros.vo.stereo_depth.stereo_pair`) on drives the alignment runs it on:
   block matching on a wide pair on training drives of KITTI's rig (``--calibrate``) and,
   as a set of their own, on two drives of KITTI's rig that wait and then creep off
   (``--calibrate-creep``); block matching on a narrow pair, the default's alignment there,
   on a drive through each of three robot rigs through pixels that integrate the light
   (``--calibrate-narrow``, 3x3 rays a pixel, a set each); semi-global matching on drives
   through the same rigs (``--calibrate-rigs``, one ray, aligned under semi-global matches by
   ``alignment_matcher: semi-global``), all rendered here with seeds of their own. The
   alignment's covariance is ``kappa sigma^2 H^-1`` plus the
   depth's terms of a disparity noise of ``sigma_d`` px at each pixel and of one disparity
   offset of ``sigma_c`` px shared by all (:mod:`sganvo_ros.vo.covariance`). ``kappa`` (one
   for all) and each matcher's ``sigma_d`` and ``sigma_c`` are fitted so that the median
   NEES of the translation and of the rotation part each equal the chi-square median of 3
   degrees of freedom, in each set (at speed the depth's terms dominate and leave ``kappa``
   free; creeping, without parallax, the photometric term is all there is, and fixes it);
   then each matcher's decorrelation (the share of each axis's own variance added
   independently) so that the median NEES of all six axes together equals chi-square's
   median of 6. The two parts alone cannot see how far the alignment over-trusts some
   combinations of axes (the pitch with the vertical motion, the yaw with the sideways
   one): there the parts were right and the whole too sure. The median, not the
   likelihood: the errors have heavy tails (a sharp corner where the alignment settles in
   the wrong minimum), and a Gaussian fit lets those few frames inflate every other frame's
   covariance (maximum likelihood gave kappa 178 and a held-out NEES of 0.2 on the drives
   without such corners).
2. **Consistency**, on the held-out test drives (``--test``) and on held-out drives through
   robot stereo rigs (``--rig-test``, rendered here with seeds of their own: a ZED-, a
   RealSense- and an OAK-D-like camera, and a ZED and KITTI's rig on a robot that waits,
   then creeps, the latter also through pixels that integrate the light, 3x3 rays each, and
   the three robot rigs at speed again through 3x3 rays, a pool of their own), one row per
   covariance: the network alone (the paper's method, no refinement and no fusion)
   with the fixed fallback, which is all it has; the default odometer with the fixed
   fallback, with the photometric term alone (``sigma^2 H^-1``), with the previous version's
   factors (one ``sigma_d`` of 1.7 px for every matcher, no offset), with the factors fitted
   in step 1 without the offset's term, with the shipped factors but no decorrelation, with
   the factors fitted in step 1, and with the factors ``OdometerConfig`` ships: as the
   odometer reports it, with the covariance gain and each frame's own two-way gap
   (:mod:`sganvo_ros.vo.covariance_gain`), and without the one or the other. The fits
   leave the gap out: it is added to a calibrated covariance, and the medians they fit to
   barely see the few frames that take it in.

Every row scores the same frames: a frame without an alignment covariance (the refinement
was not kept) carries the fixed fallback in every row of the odometer, as the odometer does.
The first frame and lost frames are counted, not scored.

    .venv/bin/python bench/covariance_consistency.py [--frames 300] [--calibration-frames 150] \
        [--rig-frames 200]

Writes ``bench/results/covariance_consistency.{json,md,png}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from machine import cpu_name, default_network_arithmetic
from tqdm import tqdm

from sganvo_ros.checkpoint import shipped_checkpoint
from sganvo_ros.data.camera_rig import make_rig
from sganvo_ros.data.drive_list import find_drive, read_drive_list, render_drive
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.data.synth_sensor import SensorModel
from sganvo_ros.evaluate.consistency import CovarianceConsistency, motion_error
from sganvo_ros.evaluate.table import format_table
from sganvo_ros.vo.covariance import StereoNoise, calibrated_covariance
from sganvo_ros.vo.odometer import Odometer, OdometerConfig, fixed_step_covariance
from sganvo_ros.vo.stereo_depth import MATCHERS, PAIRS

LOG = logging.getLogger("covariance_consistency")
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
# The coarse grids of the fit; each is searched again, finer, around its best value.
KAPPAS = np.logspace(-2.0, 3.0, 26)
DISPARITY_STDDEVS = np.linspace(0.0, 5.0, 26)  # px
DISPARITY_OFFSETS = np.concatenate([[0.0], np.logspace(-3.0, 0.0, 16)])  # px
DECORRELATIONS = np.linspace(0.0, 0.5, 101)
FINER_ROUNDS = 2
# The covariance of the version before: one disparity noise for every matcher, no offset.
BEFORE_SCALE = 0.63
BEFORE_NOISE = StereoNoise(stddev_px=1.7, offset_px=0.0, decorrelation=0.03)
# (name, sganvo-synth --rig, --profile, seed, --size or None for the rig's own,
# --pixel-samples): KITTI's rig creeping, for the calibration of block matching
CREEP_CALIBRATIONS = (
    ("creep_kitti_5300", "kitti", "slow_start", 5300, None, 1),
    ("creep_kitti_5301", "kitti", "slow_start", 5301, None, 1),
)
# The same for semi-global matching (``alignment_matcher: semi-global``): two drives through
# each robot rig.
RIG_CALIBRATIONS = (
    ("cal_zed", "zed", "random", 5210, None, 1),
    ("cal_d435", "realsense_d435", "random", 5211, None, 1),
    ("cal_oak_d", "oak_d", "random", 5212, None, 1),
    ("cal_zed_b", "zed", "random", 5213, None, 1),
    ("cal_d435_b", "realsense_d435", "random", 5214, None, 1),
    ("cal_oak_d_b", "oak_d", "random", 5215, None, 1),
)
# The same for block matching on a narrow pair, the default's there: one drive through each
# robot rig, through pixels that integrate the light (3x3 rays each), as a real camera's.
NARROW_CALIBRATIONS = (
    ("cal_zed_3x3", "zed", "random", 5210, None, 3),
    ("cal_d435_3x3", "realsense_d435", "random", 5211, None, 3),
    ("cal_oak_d_3x3", "oak_d", "random", 5212, None, 3),
)
# The same fields: held-out rig drives. slow_start_kitti_3x3 and zed_320 are scored on their
# own, outside the pools, which stay comparable with earlier runs; the last three, the
# at-speed robot rigs through 3x3 rays, are a pool of their own. slow_start_kitti_3x3 is
# slow_start_kitti again through pixels that integrate the light (3x3 rays each): the
# one-ray renderer's aliased edges jump as the camera moves by a fraction of a pixel, and
# at a creep that, not the odometer, is most of the error. zed_320 is a ZED at half size,
# narrower than the network's 416 px, whose image is enlarged before matching.
RIG_TESTS = (
    ("zed", "zed", "random", 5200, None, 1),
    ("d435", "realsense_d435", "random", 5201, None, 1),
    ("oak_d", "oak_d", "random", 5202, None, 1),
    ("slow_start_zed", "zed", "slow_start", 5203, None, 1),
    ("slow_start_kitti", "kitti", "slow_start", 5204, None, 1),
    ("slow_start_kitti_3x3", "kitti", "slow_start", 5204, None, 3),
    ("zed_320", "zed", "random", 5221, (320, 240), 1),
    ("zed_3x3", "zed", "random", 5200, None, 3),
    ("d435_3x3", "realsense_d435", "random", 5201, None, 3),
    ("oak_d_3x3", "oak_d", "random", 5202, None, 3),
)
NOISE_KEYS = tuple(itertools.product(MATCHERS, PAIRS))  # every (matcher, pair) calibrated
CHI2_MEDIAN = {3: 2.365973884375338, 6: 5.348120627447122}  # chi-square's, by degrees of freedom


@dataclass
class Frame:
    """One scored frame: its estimated and true motion, and the pieces of its covariance."""

    estimate: np.ndarray
    truth: np.ndarray
    # photometric, depth-noise and depth-offset terms; None: the fixed fallback
    terms: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    fixed: np.ndarray  # the fixed fallback for this frame
    # the alignment's matcher and the rig's pair (stereo_pair), whose noise it takes; None:
    # no stereo
    noise_key: tuple[str, str] | None
    gain: float = 1.0  # the covariance gain the terms carry (sganvo_ros.vo.covariance_gain)
    disagreement: float | None = None  # the frame's two-way disagreement; None: aligned one way
    gap: np.ndarray | None = None  # the frame's own gap, outside the terms; None: none taken in


@dataclass
class DrivePass:
    frames: list[Frame] = field(default_factory=list)
    unscored: CovarianceConsistency = field(default_factory=CovarianceConsistency.empty)


def run_drive(odometer: Odometer, sequence: KittiSequence, frames: int) -> DrivePass:
    """Step the odometer over the first ``frames`` frames, keeping what NEES needs."""
    odometer.reset()
    result = DrivePass()
    previous_gt = None
    noise_key = None
    for position in tqdm(range(min(frames, len(sequence))), desc="frames", leave=False):
        frame = sequence.frame(position)
        estimate = odometer.step(
            frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
        )
        if odometer.config.stereo_depth and odometer.stereo_fusion is not None:
            # the matcher whose matches the alignment aligned under: its noise is the step's
            matcher = (odometer.alignment_fusion or odometer.stereo_fusion).config.matcher
            noise_key = (matcher, odometer.stereo_pair)
        if estimate.covariance_source in ("first", "lost"):
            result.unscored.skip(estimate.covariance_source)
        else:
            result.frames.append(
                Frame(
                    estimate.t_prev_cur,
                    np.linalg.inv(previous_gt) @ frame.gt_pose,
                    estimate.step_covariance_terms,
                    fixed_step_covariance(odometer.config, estimate.stereo_residual),
                    noise_key,
                    estimate.covariance_gain,
                    estimate.two_way_disagreement,
                    estimate.gap_covariance,
                )
            )
        if estimate.covariance_source != "lost":
            previous_gt = frame.gt_pose
    return result


@dataclass(frozen=True)
class Factors:
    """The covariance's calibrated factors: ``covariance_scale`` and each noise, by key.

    A key is a matcher and a pair (:func:`~sganvo_ros.vo.stereo_depth.stereo_pair`).
    """

    scale: float
    noise: dict[tuple[str, str], StereoNoise]

    @classmethod
    def shipped(cls, config: OdometerConfig) -> Factors:
        noise = {key: config.matcher_noise(*key) for key in NOISE_KEYS}
        return cls(config.covariance_scale, noise)

    def label(self) -> str:
        def one(key: tuple[str, str]) -> str:
            noise = self.noise[key]
            return (
                f"{' '.join(key)}: sigma_d {noise.stddev_px:.3g} px, sigma_c "
                f"{noise.offset_px:.3g} px, decorrelation {noise.decorrelation:.3g}"
            )

        return f"kappa {self.scale:.3g}; " + "; ".join(one(m) for m in self.noise)


def calibrated(
    frame: Frame, factors: Factors, gain: bool = True, gap: bool = True
) -> np.ndarray:
    """Return the covariance the odometer reports for this frame with these factors.

    ``gain``: with the frame's covariance gain, as the odometer reports it; False = without.
    ``gap``: with the frame's own two-way gap, when it took one in; False = without.
    """
    if frame.terms is None:
        return frame.fixed
    covariance = calibrated_covariance(*frame.terms, factors.scale, factors.noise[frame.noise_key])
    if not gain:
        covariance = covariance / frame.gain
    if gap and frame.gap is not None:
        covariance = covariance + frame.gap
    return covariance


def gain_reference(passes: list[DrivePass]) -> float:
    """Return the median two-way disagreement of the frames aligned both ways: the reference."""
    values = [f.disagreement for p in passes for f in p.frames if f.disagreement is not None]
    finite = [v for v in values if np.isfinite(v)]
    return float(np.median(finite)) if finite else float("nan")


def _chi2_miss(covariance: np.ndarray, errors: np.ndarray, part: slice) -> float:
    """Squared log ratio of the median NEES over ``part`` to chi-square's median."""
    error = errors[:, part]
    solved = np.linalg.solve(covariance[:, part, part], error[..., None])[..., 0]
    median = float(np.median(np.einsum("ni,ni->n", error, solved)))
    return np.log(median / CHI2_MEDIAN[part.stop - part.start]) ** 2


def _stacked(frames: list[Frame]) -> tuple[np.ndarray, ...]:
    """Return the three covariance terms and the motion errors of the aligned frames."""
    aligned = [f for f in frames if f.terms is not None]
    if not aligned:
        raise SystemExit("error: a calibration set has no frame with an alignment covariance")
    terms = [np.stack([f.terms[k] for f in aligned]) for k in range(3)]
    return (*terms, np.stack([motion_error(f.estimate, f.truth) for f in aligned]))


def _finer(grid: np.ndarray, best: float, points: int = 9) -> np.ndarray:
    """Return a grid of ``points`` values between ``best``'s neighbours in ``grid``."""
    index = int(np.argmin(np.abs(grid - best)))
    low, high = grid[max(index - 1, 0)], grid[min(index + 1, len(grid) - 1)]
    return np.linspace(low, high, points)


def _grid_search(miss: Callable[..., float], grids: list[np.ndarray]) -> tuple[float, ...]:
    """Return the grid point of least ``miss``, searched again on finer grids around it."""
    best = min(itertools.product(*grids), key=lambda point: miss(*point))
    for _ in range(FINER_ROUNDS):
        grids = [_finer(grid, value) for grid, value in zip(grids, best, strict=True)]
        best = min(itertools.product(*grids), key=lambda point: miss(*point))
    return tuple(float(value) for value in best)


def fit_factors(
    frame_sets: dict[tuple[str, str], list[list[Frame]]], offset: bool = True
) -> Factors:
    """Fit the factors on sets of calibration frames, by their noise key (matcher and pair).

    ``kappa`` (shared) and each key's ``sigma_d`` and ``sigma_c`` (0 without
    ``offset``) whose median translation and rotation NEES match chi-square's, then each
    key's decorrelation whose median NEES of all six axes does; each set's misses
    count on their own, so a small set is not outvoted. A set of a camera that creeps is
    what fixes ``kappa``: at speed the depth's terms dominate and any ``kappa`` from 0.01 to
    0.5 fits as well, while without parallax the photometric term is all there is.
    """
    sets = {
        key: [_stacked(frames) for frames in group] for key, group in frame_sets.items()
    }
    parts = [slice(0, 3), slice(3, 6)]
    offsets = DISPARITY_OFFSETS if offset else np.zeros(1)

    def miss(key: tuple[str, str], kappa: float, noise: StereoNoise, over: list[slice]) -> float:
        return sum(
            _chi2_miss(calibrated_covariance(*terms, kappa, noise), errors, part)
            for *terms, errors in sets[key]
            for part in over
        )

    def noise_at(key: tuple[str, str], kappa: float, grids: list[np.ndarray]) -> StereoNoise:
        def noise_miss(stddev: float, offset_px: float) -> float:
            return miss(key, kappa, StereoNoise(stddev, offset_px, 0.0), parts)

        return StereoNoise(*_grid_search(noise_miss, grids), 0.0)

    def kappa_miss(kappa: float) -> float:
        return sum(
            miss(k, kappa, noise_at(k, kappa, [DISPARITY_STDDEVS, offsets]), parts) for k in sets
        )

    (kappa,) = _grid_search(kappa_miss, [KAPPAS])
    noise = {}
    for key in sets:
        fitted = noise_at(key, kappa, [DISPARITY_STDDEVS, offsets])
        share = min(
            DECORRELATIONS,
            key=lambda d: miss(
                key, kappa, dataclasses.replace(fitted, decorrelation=d), [slice(0, 6)]
            ),
        )
        noise[key] = dataclasses.replace(fitted, decorrelation=float(share))
    return Factors(kappa, noise)


def score(passes: list[DrivePass], covariance_of) -> dict:
    """NEES of the passes with each frame's covariance from ``covariance_of(frame)``."""
    consistency = CovarianceConsistency.empty()
    for drive in passes:
        consistency.merge(drive.unscored)
        for frame in drive.frames:
            consistency.add(frame.estimate, frame.truth, covariance_of(frame))
    return consistency.to_dict()


def plot(path: Path, frames: list[Frame], factors: Factors) -> None:
    """Predicted standard deviation against the actual error, forward and yaw, log-log."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 4), dpi=110)
    for column, (axis, label, unit) in enumerate(((2, "forward z", "m"), (4, "yaw", "rad"))):
        ax = figure.add_subplot(1, 2, column + 1)
        sigma = np.array([np.sqrt(calibrated(f, factors)[axis, axis]) for f in frames])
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
    parser.add_argument(
        "--calibrate-creep", nargs="*", default=[name for name, *_ in CREEP_CALIBRATIONS],
        help="drives of KITTI's rig creeping, rendered here, a calibration set of their own",
    )  # fmt: skip
    parser.add_argument(
        "--calibrate-rigs", nargs="*", default=[name for name, *_ in RIG_CALIBRATIONS],
        help="drives through robot rigs, rendered here: semi-global matching's calibration set",
    )  # fmt: skip
    parser.add_argument(
        "--calibrate-narrow", nargs="*", default=[name for name, *_ in NARROW_CALIBRATIONS],
        help="drives through robot rigs, 3x3 rays a pixel, rendered here: block matching's "
        "calibration set on a narrow pair",
    )  # fmt: skip
    parser.add_argument("--calibration-frames", type=int, default=150)
    parser.add_argument("--frames", type=int, default=300, help="frames of each test drive")
    parser.add_argument(
        "--rig-test", nargs="*", default=[name for name, *_ in RIG_TESTS],
        choices=[name for name, *_ in RIG_TESTS], help="robot-rig drives to score",
    )  # fmt: skip
    parser.add_argument("--rig-frames", type=int, default=200, help="frames of each rig drive")
    parser.add_argument("--rig-data", type=Path, default=ROOT / "runs/covariance_rigs")
    parser.add_argument("--out", type=Path, default=RESULTS / "covariance_consistency")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    checkpoint = args.checkpoint or shipped_checkpoint()
    groups = read_drive_list(args.drives)
    shipped = OdometerConfig()
    network_config = dataclasses.replace(shipped, refine_iterations=0, stereo_depth=False)
    odometer = Odometer.from_checkpoint(checkpoint, config=shipped)

    def drive_pass(name: str, frames: int) -> DrivePass:
        render_drive(find_drive(groups, name), args.data, args.poses)
        LOG.info("drive %s", name)
        return run_drive(odometer, KittiSequence(args.data, name), frames)

    def rig_pass(name: str, frames: int) -> DrivePass:
        _, rig, profile, seed, size, samples = next(
            r
            for r in (*RIG_TESTS, *CREEP_CALIBRATIONS, *RIG_CALIBRATIONS, *NARROW_CALIBRATIONS)
            if r[0] == name
        )
        root = args.rig_data / f"{name}_{frames}"
        if not (root / "poses" / "00.txt").is_file():
            LOG.info("rendering %s into %s", name, root)
            sensor = SensorModel(pixel_samples=samples)
            synthesize(
                root,
                "00",
                frames,
                None,
                seed,
                sensor=sensor,
                profile=profile,
                rig=make_rig(rig, size),
            )
        LOG.info("drive %s", name)
        return run_drive(odometer, KittiSequence(root, "00"), frames)

    def test_passes() -> dict[str, DrivePass]:
        passes = {name: drive_pass(name, args.frames) for name in args.test}
        return passes | {name: rig_pass(name, args.rig_frames) for name in args.rig_test}

    calibration = [drive_pass(name, args.calibration_frames) for name in args.calibrate]
    creeps = [rig_pass(name, args.calibration_frames) for name in args.calibrate_creep]
    narrow = [rig_pass(name, args.calibration_frames) for name in args.calibrate_narrow]
    # semi-global matching is the alignment's only where it is asked for
    odometer.reconfigure(dataclasses.replace(shipped, alignment_matcher="semi-global"))
    rigs = [rig_pass(name, args.calibration_frames) for name in args.calibrate_rigs]
    odometer.reconfigure(shipped)
    sets: dict[tuple[str, str], list[list[Frame]]] = {}
    # a set for each narrow rig: the narrowest pair's errors are the largest, and a set of its
    # own keeps it from being outvoted
    for group in (calibration, creeps, rigs, *([drive] for drive in narrow)):
        frames = [f for p in group for f in p.frames]
        for key in sorted({f.noise_key for f in frames}):
            sets.setdefault(key, []).append([f for f in frames if f.noise_key == key])
    fitted = fit_factors(sets)
    fitted_without_offset = fit_factors(sets, offset=False)
    names = [
        *args.calibrate, *args.calibrate_creep, *args.calibrate_rigs, *args.calibrate_narrow
    ]  # fmt: skip
    LOG.info("fitted on %s: %s", ", ".join(names), fitted.label())
    reference = gain_reference(narrow)
    LOG.info(
        "covariance gain reference on %s: %.4g (shipped %.4g)",
        ", ".join(args.calibrate_narrow), reference, shipped.covariance_gain_reference,
    )  # fmt: skip
    tests = test_passes()
    odometer.reconfigure(network_config)
    networks = test_passes()

    shipped_factors = Factors.shipped(shipped)
    correlated = Factors(
        shipped_factors.scale,
        {m: dataclasses.replace(n, decorrelation=0.0) for m, n in shipped_factors.noise.items()},
    )
    photometric = Factors(1.0, dict.fromkeys(NOISE_KEYS, StereoNoise(0.0, 0.0, 0.0)))
    before = Factors(BEFORE_SCALE, dict.fromkeys(NOISE_KEYS, BEFORE_NOISE))
    covariances = {
        "the network alone: fixed fallback": None,
        "default odometer: fixed fallback": lambda f: f.fixed,
        "default odometer: photometric sigma^2 H^-1 alone": lambda f: calibrated(f, photometric),
        f"default odometer: the version before ({before.label()})": (
            lambda f: calibrated(f, before)
        ),
        f"default odometer: fitted without the offset ({fitted_without_offset.label()})": (
            lambda f: calibrated(f, fitted_without_offset)
        ),
        f"default odometer: shipped without decorrelation ({correlated.label()})": (
            lambda f: calibrated(f, correlated)
        ),
        f"default odometer: fitted ({fitted.label()})": lambda f: calibrated(f, fitted),
        f"default odometer: shipped without the gain ({shipped_factors.label()})": (
            lambda f: calibrated(f, shipped_factors, gain=False)
        ),
        f"default odometer: shipped without the gap ({shipped_factors.label()})": (
            lambda f: calibrated(f, shipped_factors, gap=False)
        ),
        f"default odometer: shipped ({shipped_factors.label()})": (
            lambda f: calibrated(f, shipped_factors)
        ),
    }
    results: dict = {
        "fitted": {
            "gain_reference": reference,
            "scale": fitted.scale,
            "noise": {" ".join(k): dataclasses.asdict(n) for k, n in fitted.noise.items()},
        },
        "drives": {},
    }
    rows = []
    slow = {name for name, _, profile, *_ in RIG_TESTS if profile == "slow_start"}
    apart = {name for name, *_, size, samples in RIG_TESTS if samples > 1 or size is not None}
    area = {name for name, rig, *_, samples in RIG_TESTS if samples > 1 and rig != "kitti"}
    pools = {
        "all KITTI-rig tests": args.test,
        "robot rigs at speed": [name for name in args.rig_test if name not in slow | apart],
        "robot rigs at speed, 3x3 rays": [name for name in args.rig_test if name in area],
        "slow starts": [name for name in args.rig_test if name in slow - apart],
    }
    for drive in [*args.test, *args.rig_test, *(name for name, d in pools.items() if d)]:
        names = pools.get(drive, [drive])
        chosen = [tests[name] for name in names]
        chosen_network = [networks[name] for name in names]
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
    machine = (
        f"{cpu_name()}, one torch thread, torch {torch.__version__}, "
        f"{default_network_arithmetic()}"
    )
    table = format_table(header, rows)
    text = (
        f"Calibrated on {', '.join(args.calibrate)} and, creeping, "
        f"{', '.join(args.calibrate_creep) or 'none'} (KITTI's rig), and through robot rigs "
        f"on {', '.join(args.calibrate_rigs) or 'none'} (aligned under semi-global "
        f"matches) and {', '.join(args.calibrate_narrow) or 'none'} (3x3 rays a pixel) "
        f"({args.calibration_frames} frames each); scored on {', '.join(args.test)} "
        f"({args.frames} frames each) and through other rigs on "
        f"{', '.join(args.rig_test) or 'none'} ({args.rig_frames} frames each); "
        f"{machine}. The covariance gain's reference, the median two-way disagreement on "
        f"{', '.join(args.calibrate_narrow) or 'none'}: {reference:.4g} (shipped: "
        f"{shipped.covariance_gain_reference:.4g}).\n\n{table}\n"
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=2) + "\n")
    plot(
        args.out.with_suffix(".png"),
        [f for p in tests.values() for f in p.frames],
        shipped_factors,
    )
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
