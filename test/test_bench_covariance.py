"""``bench/covariance_consistency.py`` recovers the covariance factors the errors came from."""

import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from covariance_consistency import Factors, Frame, calibrated, fit_factors  # noqa: E402

from sganvo_ros.evaluate.consistency import motion_error, nees  # noqa: E402

RNG = np.random.default_rng(5)
THIN = np.array([0.0, 1.0, 0.0, 3.0, 0.0, 0.0]) / np.sqrt(10.0)  # vertical motion with pitch


def _ridged(scale: float, axes: np.ndarray) -> np.ndarray:
    """Return a random covariance of ``axes``' sizes, 400 times thinner along ``THIN``."""
    root = RNG.normal(size=(6, 6)) * axes[:, None]
    covariance = root @ root.T + 0.5 * np.diag(axes**2)
    squash = np.eye(6) - (1.0 - 0.05) * np.outer(THIN, THIN)
    return scale * squash @ covariance @ squash


def _frame(
    truth_factors: Factors, photometric_sizes=(-7, -5), depth_sizes=(-7, -5)
) -> Frame:
    """Return a frame with terms of varying size, and an error drawn from them.

    The depth's noise moves the translation more than the rotation, as a real one does; that
    is what tells its factor from the photometric one's. ``depth_sizes`` None: no parallax.
    """
    photometric = _ridged(10.0 ** RNG.uniform(*photometric_sizes), np.ones(6))
    depth = (
        np.zeros((6, 6))
        if depth_sizes is None
        else _ridged(10.0 ** RNG.uniform(*depth_sizes), np.array([1.0, 1.0, 1.0, 0.3, 0.3, 0.3]))
    )
    frame = Frame(np.eye(4), np.eye(4), (photometric, depth), np.eye(6))
    error = RNG.multivariate_normal(np.zeros(6), calibrated(frame, truth_factors))
    estimate = np.eye(4)
    estimate[:3, :3] = cv2.Rodrigues(error[3:])[0]
    estimate[:3, 3] = error[:3]
    return Frame(estimate, np.eye(4), (photometric, depth), np.eye(6))


def _mean_nees(frames: list[Frame], factors: Factors) -> float:
    return float(
        np.mean([nees(motion_error(f.estimate, f.truth), calibrated(f, factors)) for f in frames])
    )


def test_the_fit_makes_the_covariance_consistent_and_needs_the_decorrelation_for_it():
    """Fit errors drawn from ridged covariances of known factors.

    The factors are fitted a step at a time, so they need not come out exactly as drawn:
    kappa and sigma_d take up some of the ridge that the decorrelation then covers. What the
    fit must give is a covariance the errors match, which without decorrelation they do not.
    """
    truth = Factors(scale=3.0, disparity_stddev_px=1.5, decorrelation=0.1)
    frames = [_frame(truth) for _ in range(400)]
    fitted = fit_factors(frames)
    assert abs(np.log(fitted.scale / truth.scale)) < np.log(1.6), fitted
    assert abs(fitted.disparity_stddev_px - truth.disparity_stddev_px) < 0.4, fitted
    assert 0.01 <= fitted.decorrelation <= 0.2, fitted
    assert 0.7 < _mean_nees(frames, fitted) < 1.4
    assert _mean_nees(frames, Factors(fitted.scale, fitted.disparity_stddev_px, 0.0)) > 2.0


def test_a_creeping_set_fixes_the_photometric_factor_that_the_drives_at_speed_leave_free():
    """At speed the depth's term dwarfs the photometric one; creeping, there is no depth term.

    Alone, the frames at speed cannot tell kappa; with the creeping frames as a set of their
    own, the fit finds it, and both sets come out consistent.
    """
    truth = Factors(scale=3.0, disparity_stddev_px=1.5, decorrelation=0.05)
    speed = [_frame(truth, photometric_sizes=(-10, -9)) for _ in range(300)]
    creep = [_frame(truth, depth_sizes=None) for _ in range(150)]
    fitted = fit_factors(speed, creep)
    assert abs(np.log(fitted.scale / truth.scale)) < np.log(1.6), fitted
    assert abs(fitted.disparity_stddev_px - truth.disparity_stddev_px) < 0.4, fitted
    assert 0.7 < _mean_nees(speed, fitted) < 1.4
    assert 0.7 < _mean_nees(creep, fitted) < 1.4
    speed_only = fit_factors(speed)
    assert _mean_nees(creep, speed_only) > 1.4 or _mean_nees(creep, speed_only) < 0.7
