"""``bench/covariance_consistency.py`` recovers the covariance factors the errors came from."""

import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from covariance_consistency import (  # noqa: E402
    DrivePass,
    Factors,
    Frame,
    calibrated,
    fit_factors,
    gain_reference,
)

from sganvo_ros.evaluate.consistency import motion_error, nees  # noqa: E402
from sganvo_ros.vo.covariance import StereoNoise  # noqa: E402

RNG = np.random.default_rng(5)
THIN = np.array([0.0, 1.0, 0.0, 3.0, 0.0, 0.0]) / np.sqrt(10.0)  # vertical motion with pitch


def _ridged(scale: float, axes: np.ndarray) -> np.ndarray:
    """Return a random covariance of ``axes``' sizes, 400 times thinner along ``THIN``."""
    root = RNG.normal(size=(6, 6)) * axes[:, None]
    covariance = root @ root.T + 0.5 * np.diag(axes**2)
    squash = np.eye(6) - (1.0 - 0.05) * np.outer(THIN, THIN)
    return scale * squash @ covariance @ squash


def _frame(
    truth: Factors,
    matcher: str = "block",
    photometric_sizes=(-7, -5),
    depth_sizes=(-7, -5),
    offset_sizes=(-6, -4),
) -> Frame:
    """Return a frame with terms of varying size, and an error drawn from them.

    The depth's noise moves the translation more than the rotation, as a real one does; that
    is what tells its factor from the photometric one's. The offset's term is of rank one and
    mostly along the step (a shared disparity offset scales the step's length).
    ``depth_sizes`` None: no parallax, and so no depth terms at all.
    """
    photometric = _ridged(10.0 ** RNG.uniform(*photometric_sizes), np.ones(6))
    if depth_sizes is None:
        depth = offset = np.zeros((6, 6))
    else:
        depth = _ridged(
            10.0 ** RNG.uniform(*depth_sizes), np.array([1.0, 1.0, 1.0, 0.3, 0.3, 0.3])
        )
        along = np.array([0.1, 0.05, 1.0, 0.0, 0.02, 0.0]) + 0.02 * RNG.normal(size=6)
        offset = 10.0 ** RNG.uniform(*offset_sizes) * np.outer(along, along)
    terms = (photometric, depth, offset)
    frame = Frame(np.eye(4), np.eye(4), terms, np.eye(6), matcher)
    error = RNG.multivariate_normal(np.zeros(6), calibrated(frame, truth))
    estimate = np.eye(4)
    estimate[:3, :3] = cv2.Rodrigues(error[3:])[0]
    estimate[:3, 3] = error[:3]
    return Frame(estimate, np.eye(4), terms, np.eye(6), matcher)


def _mean_nees(frames: list[Frame], factors: Factors, part: str = "full") -> float:
    def one(frame: Frame) -> float:
        error = motion_error(frame.estimate, frame.truth)
        return nees(error, calibrated(frame, factors), part)

    return float(np.mean([one(f) for f in frames]))


def _without(factors: Factors, **changes: float) -> Factors:
    noise = {m: dataclasses.replace(n, **changes) for m, n in factors.noise.items()}
    return Factors(factors.scale, noise)


def test_the_fit_makes_the_covariance_consistent_and_needs_the_decorrelation_for_it():
    """Fit errors drawn from ridged covariances of known factors.

    The factors are fitted a step at a time, so they need not come out exactly as drawn:
    kappa and sigma_d take up some of the ridge that the decorrelation then covers. What the
    fit must give is a covariance the errors match, which without decorrelation they do not.
    """
    truth = Factors(3.0, {"block": StereoNoise(1.5, 0.3, 0.1)})
    frames = [_frame(truth) for _ in range(300)]
    fitted = fit_factors({"block": [frames]})
    noise = fitted.noise["block"]
    assert abs(np.log(fitted.scale / truth.scale)) < np.log(1.6), fitted
    assert abs(noise.stddev_px - 1.5) < 0.4 and abs(np.log(noise.offset_px / 0.3)) < 0.5, fitted
    assert 0.01 <= noise.decorrelation <= 0.2, fitted
    assert 0.7 < _mean_nees(frames, fitted) < 1.4
    assert _mean_nees(frames, _without(fitted, decorrelation=0.0)) > 2.0


def test_the_offset_term_carries_the_length_that_independent_noise_cannot_without_the_turn():
    """Without the offset's term, the independent noise grows to explain the step's length.

    The translation is then still too sure and the rotation far too uncertain: the split
    between the parts that the robot rigs showed before the offset's term. (The photometric
    term is too small to matter here, as through a narrow pair at speed: two parts' medians
    fix two noises.)
    """
    truth = Factors(3.0, {"semi-global": StereoNoise(0.5, 0.3, 0.05)})
    frames = [
        _frame(truth, "semi-global", photometric_sizes=(-10, -9), offset_sizes=(-4.5, -3.5))
        for _ in range(300)
    ]
    with_offset = fit_factors({"semi-global": [frames]})
    without = fit_factors({"semi-global": [frames]}, offset=False)
    assert without.noise["semi-global"].offset_px == 0.0
    for part in ("translation", "rotation"):
        assert 0.6 < _mean_nees(frames, with_offset, part) < 1.6, part
    translation, rotation = (_mean_nees(frames, without, p) for p in ("translation", "rotation"))
    assert translation > 2.0 and rotation < 0.7  # measured 4.4 and 0.59


def test_each_matcher_gets_its_own_noise_and_a_creeping_set_fixes_the_shared_kappa():
    """At speed the depth's terms dwarf the photometric one; creeping, there are none.

    Block matching's sets (at speed, and creeping) and semi-global matching's come from
    different disparity noises and one kappa: the fit finds each matcher's noise, and
    kappa from the creeping set, and every set comes out consistent.
    """
    truth = Factors(
        3.0, {"block": StereoNoise(1.5, 0.2, 0.05), "semi-global": StereoNoise(0.4, 0.1, 0.05)}
    )
    speed = [_frame(truth, photometric_sizes=(-10, -9)) for _ in range(200)]
    creep = [_frame(truth, depth_sizes=None) for _ in range(150)]
    rigs = [_frame(truth, "semi-global", photometric_sizes=(-10, -9)) for _ in range(200)]
    fitted = fit_factors({"block": [speed, creep], "semi-global": [rigs]})
    assert abs(np.log(fitted.scale / truth.scale)) < np.log(1.6), fitted
    for matcher, frames in (("block", speed), ("semi-global", rigs)):
        drawn, found = truth.noise[matcher], fitted.noise[matcher]
        assert abs(found.stddev_px - drawn.stddev_px) < 0.25 * drawn.stddev_px + 0.1, fitted
        assert 0.7 < _mean_nees(frames, fitted) < 1.4, matcher
    assert 0.7 < _mean_nees(creep, fitted) < 1.4
    one_noise = Factors(fitted.scale, dict.fromkeys(truth.noise, fitted.noise["block"]))
    assert _mean_nees(rigs, one_noise) < 0.5  # block's noise makes the rigs far too cautious


def test_the_gain_is_left_out_on_request_and_its_reference_is_the_median_disagreement():
    truth = Factors(3.0, {"block": StereoNoise(1.5, 0.3, 0.1)})
    frame = dataclasses.replace(_frame(truth), gain=2.5, disagreement=4.0)
    without = calibrated(frame, truth, gain=False)
    np.testing.assert_allclose(2.5 * without, calibrated(frame, truth))
    passes = [DrivePass([frame, dataclasses.replace(frame, disagreement=None)])]
    passes.append(DrivePass([dataclasses.replace(frame, disagreement=q) for q in (1.0, 2.0)]))
    passes.append(DrivePass([dataclasses.replace(frame, disagreement=float("inf"))]))
    assert gain_reference(passes) == 2.0  # of 4, 1 and 2: the one-way and the infinite left out
    assert np.isnan(gain_reference([DrivePass([dataclasses.replace(frame, disagreement=None)])]))


def test_the_gap_is_added_outside_the_gain_and_left_out_on_request():
    truth = Factors(3.0, {"block": StereoNoise(1.5, 0.3, 0.1)})
    gap = np.outer(np.arange(1.0, 7.0), np.arange(1.0, 7.0)) * 1e-4
    frame = dataclasses.replace(_frame(truth), gain=2.5, gap=gap)
    plain = calibrated(dataclasses.replace(frame, gap=None), truth)
    np.testing.assert_allclose(calibrated(frame, truth), plain + gap)
    np.testing.assert_allclose(calibrated(frame, truth, gap=False), plain)
    np.testing.assert_allclose(calibrated(frame, truth, gain=False), plain / 2.5 + gap)
