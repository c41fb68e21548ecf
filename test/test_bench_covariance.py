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


def _frame(truth_factors: Factors) -> Frame:
    """Return a frame with terms of varying size, and an error drawn from them.

    The depth's noise moves the translation more than the rotation, as a real one does; that
    is what tells its factor from the photometric one's.
    """
    photometric = _ridged(10.0 ** RNG.uniform(-7, -5), np.ones(6))
    depth = _ridged(10.0 ** RNG.uniform(-7, -5), np.array([1.0, 1.0, 1.0, 0.3, 0.3, 0.3]))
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
