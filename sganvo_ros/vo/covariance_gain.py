"""The step covariance's gain, learned on line from how far the two alignment directions disagree.

Why: the covariance's factors (:mod:`sganvo_ros.vo.covariance`) are calibrated through a few
cameras. A camera whose stereo matches err more than theirs (aliased pixels, a noisier
sensor) gets a covariance that is too sure, and a filter that trusts it. Through a narrow
pair the odometer aligns each step both ways (:mod:`sganvo_ros.vo.two_way`), under two
frames' depths whose noises are independent, so how far the two motions disagree measures
that noise on the camera at hand, in the covariance's own units: the normalised disagreement
``q = d^T (Sigma_f + Sigma_b)^-1 d / 6``, ``d`` the difference of the two motions and
``Sigma_f``, ``Sigma_b`` their covariances. The running median of ``q`` over the last frames,
over its median on the calibration drives (``OdometerConfig.covariance_gain_reference``,
fitted by ``bench/covariance_consistency.py``), is how many times too sure the covariance
is; the gain multiplies it by that ratio, and never by less than 1.

One frame's ``q`` says little about that frame's own error while both directions are
right: for two independent Gaussian errors, their difference and their mean are
uncorrelated. So the gain uses only its level over many frames. A frame whose ``q`` passes
what the covariances allow (``GAP_THRESHOLD``, chi-square's 99 % point) is another matter:
one direction at least erred far beyond its covariance, and the midpoint the odometer
reports carries half of the gap between them. Such a frame's covariance gains that half in
the gap's own direction, ``d d^T / 4`` (:func:`gap_covariance`): the errors' heavy tail,
which a median over many frames cannot see. An error both directions share, such as a
bias of the alignment itself, shows in neither.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sganvo_ros.geometry import rotation_log

MIN_DISAGREEMENTS = 10  # frames both ways before the gain moves from 1
# q above which a frame's covariance takes in its gap: chi-square's 99 % point of 6 degrees
# of freedom, over 6
GAP_THRESHOLD = 2.802


def two_way_gap(forward: np.ndarray, backward: np.ndarray) -> np.ndarray:
    """Return the 6-vector ``d`` from ``backward`` to ``forward``, two ``[4, 4]`` of one motion.

    It follows the covariance convention: translation minus translation, and the rotation
    ``log(R_f R_b^T)``.
    """
    forward = np.asarray(forward, dtype=np.float64)
    backward = np.asarray(backward, dtype=np.float64)
    rotation = rotation_log(forward[:3, :3] @ backward[:3, :3].T)
    return np.concatenate([forward[:3, 3] - backward[:3, 3], rotation])


def disagreement(
    forward: np.ndarray,
    forward_covariance: np.ndarray,
    backward: np.ndarray,
    backward_covariance: np.ndarray,
) -> float:
    """Return ``q``: the two estimates' ``[4, 4]`` difference, normalised by their covariances.

    ``backward`` is the alignment backwards already inverted into the same motion; both
    covariances ``[6, 6]`` are in its parent's axes; the difference is :func:`two_way_gap`.
    Inf where the summed covariance is singular.
    """
    difference = two_way_gap(forward, backward)
    try:
        solved = np.linalg.solve(forward_covariance + backward_covariance, difference)
    except np.linalg.LinAlgError:
        return math.inf
    return float(difference @ solved) / 6.0


def gap_covariance(
    forward: np.ndarray, backward: np.ndarray, q: float, threshold: float
) -> np.ndarray | None:
    """Return ``d d^T / 4`` for a frame whose disagreement ``q`` passes ``threshold``, else None.

    ``forward``, ``backward``: the two ``[4, 4]`` of :func:`disagreement`, whose gap ``d``
    (:func:`two_way_gap`) is in the covariance's axes; ``threshold`` 0 turns it off. An
    infinite ``q`` (singular covariances) takes the gap in too.
    """
    if threshold <= 0 or not q > threshold:
        return None
    gap = two_way_gap(forward, backward)
    return np.outer(gap, gap) / 4.0


@dataclass
class DisagreementHistory:
    """The last frames' disagreements ``q``, and the gain they give."""

    values: list[float] = field(default_factory=list)

    def record(self, q: float, window: int) -> None:
        """Keep ``q`` (a non-finite one is left out) among the last ``window``."""
        if math.isfinite(q):
            self.values.append(q)
        del self.values[: max(0, len(self.values) - window)]

    def gain(self, reference: float) -> float:
        """``max(1, median q / reference)``; 1 while fewer than ``MIN_DISAGREEMENTS`` or off.

        ``reference``: the median ``q`` on the calibration drives; 0 turns the gain off.
        """
        if reference <= 0 or len(self.values) < MIN_DISAGREEMENTS:
            return 1.0
        return max(1.0, float(np.median(self.values)) / reference)
