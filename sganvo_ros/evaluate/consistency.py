"""Does the reported covariance match the real error? The normalised estimation error squared.

A filter fusing the odometry trusts its covariance; one that is ten times too small makes the
filter follow every error, one ten times too large throws the measurement away. For each
frame's motion ``T_prev_cur`` the error ``e = [t_est - t_gt, log(R_est R_gt^T)]`` (the
convention of :mod:`sganvo_ros.vo.covariance`) is normalised by its reported covariance:
``NEES = e^T Sigma^-1 e / 6``, and the same over the translation and the rotation parts alone
(``/ 3``). A consistent covariance has a mean NEES of 1, and 95 % of the frames inside the
chi-square bound of their degrees of freedom.

Frames that have no motion to score (the first, and a lost one with its held pose) are
counted, never scored. The motion after a lost or failed frame starts from the last tracked
frame, as the odometer's does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# chi-square 95 % quantiles over the degrees of freedom (what NEES * dof is compared with)
CHI2_95 = {3: 7.814727903251178, 6: 12.591587243743977}
PARTS = {"full": slice(0, 6), "translation": slice(0, 3), "rotation": slice(3, 6)}


def _rotation_log(rotation: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (angles below pi)."""
    cos = np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    axis = np.array(
        [rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0],
         rotation[1, 0] - rotation[0, 1]]
    )  # fmt: skip
    if angle < 1e-7:
        return 0.5 * axis
    return angle / (2.0 * np.sin(angle)) * axis


def motion_error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Return the 6-vector error of an estimated motion ``[4, 4]`` against the true one."""
    translation = estimate[:3, 3] - truth[:3, 3]
    return np.concatenate([translation, _rotation_log(estimate[:3, :3] @ truth[:3, :3].T)])


def nees(error: np.ndarray, covariance: np.ndarray, part: str = "full") -> float:
    """``e^T Sigma^-1 e / dof`` over one part (``PARTS``); inf for a singular covariance."""
    index = PARTS[part]
    block = covariance[index, index]
    try:
        solved = np.linalg.solve(block, error[index])
    except np.linalg.LinAlgError:
        return float("inf")
    return float(error[index] @ solved) / (index.stop - index.start)


@dataclass
class CovarianceConsistency:
    """The per-frame errors and covariances of one or more drives, and what was not scored."""

    errors: list[np.ndarray]
    covariances: list[np.ndarray]
    unscored: dict[str, int]

    @classmethod
    def empty(cls) -> CovarianceConsistency:
        return cls([], [], {"first": 0, "lost": 0})

    def add(self, estimate: np.ndarray, truth: np.ndarray, covariance: np.ndarray) -> None:
        self.errors.append(motion_error(estimate, truth))
        self.covariances.append(np.asarray(covariance, dtype=np.float64))

    def skip(self, reason: str) -> None:
        self.unscored[reason] += 1

    def merge(self, other: CovarianceConsistency) -> None:
        self.errors += other.errors
        self.covariances += other.covariances
        for reason, count in other.unscored.items():
            self.unscored[reason] += count

    def values(self, part: str = "full") -> np.ndarray:
        pairs = zip(self.errors, self.covariances, strict=True)
        return np.array([nees(error, covariance, part) for error, covariance in pairs])

    def to_dict(self) -> dict:
        """Mean and median NEES and the share inside the 95 % bound, per part."""
        out: dict = {"frames": len(self.errors), "unscored": dict(self.unscored)}
        for part, index in PARTS.items():
            values = self.values(part)
            dof = index.stop - index.start
            finite = values[np.isfinite(values)]
            out[part] = {
                "mean_nees": float(np.mean(values)) if len(values) else None,
                "median_nees": float(np.median(values)) if len(values) else None,
                "inside_95": float(np.mean(values * dof <= CHI2_95[dof])) if len(values) else None,
                "singular": int(len(values) - len(finite)),
            }
        return out
