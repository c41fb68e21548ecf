"""Align an estimated trajectory to ground truth before scoring it.

Monocular estimates are only defined up to scale, and any estimate up to a rigid motion
of its world frame, so published numbers state which alignment they used: ``none`` (the
KITTI devkit), ``scale`` (least squares, as kitti-odom-eval and SfMLearner), ``6dof``
(Umeyama rotation and translation) or ``7dof`` (Umeyama similarity). All of them fit
positions only; the fitted transform then moves whole poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ALIGNMENTS = ("none", "scale", "6dof", "7dof")


class AlignmentError(ValueError):
    """Too few or degenerate positions to fit the requested alignment."""


@dataclass(frozen=True)
class Similarity:
    """``x -> scale * rotation @ x + translation``, the transform an alignment found."""

    scale: float = 1.0
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def apply_to_points(self, points: np.ndarray) -> np.ndarray:
        """Move ``[N, 3]`` points."""
        return self.scale * points @ self.rotation.T + self.translation

    def apply_to_poses(self, poses: np.ndarray) -> np.ndarray:
        """Move ``[N, 4, 4]`` poses: rotations turn, positions move as points."""
        moved = np.array(poses, dtype=np.float64, copy=True)
        moved[:, :3, :3] = self.rotation @ poses[:, :3, :3]
        moved[:, :3, 3] = self.apply_to_points(poses[:, :3, 3])
        return moved

    def to_dict(self) -> dict:
        return {
            "scale": float(self.scale),
            "rotation": self.rotation.tolist(),
            "translation": self.translation.tolist(),
        }


def umeyama(source: np.ndarray, target: np.ndarray, with_scale: bool) -> Similarity:
    """Return the least-squares transform taking ``source`` onto ``target`` (both ``[N, 3]``).

    Umeyama, "Least-squares estimation of transformation parameters between two point
    patterns", TPAMI 1991; the reflection guard keeps the rotation proper.
    """
    source = np.asarray(source, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if source.shape != target.shape or source.ndim != 2 or source.shape[1] != 3:
        raise AlignmentError(
            f"alignment needs two [N, 3] arrays, got {source.shape}, {target.shape}"
        )
    if len(source) < 3:
        raise AlignmentError(f"6dof/7dof alignment needs at least 3 positions, got {len(source)}")
    mean_source = source.mean(axis=0)
    mean_target = target.mean(axis=0)
    centred_source = source - mean_source
    centred_target = target - mean_target
    covariance = centred_target.T @ centred_source / len(source)
    u, singular, vt = np.linalg.svd(covariance)
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2] = -1.0
    rotation = u @ np.diag(sign) @ vt
    scale = 1.0
    if with_scale:
        variance = (centred_source**2).sum(axis=1).mean()
        if variance == 0:
            raise AlignmentError("7dof alignment: the estimated positions are all the same")
        scale = float((singular * sign).sum() / variance)
    translation = mean_target - scale * rotation @ mean_source
    return Similarity(scale, rotation, translation)


def least_squares_scale(estimate: np.ndarray, target: np.ndarray) -> float:
    """Return ``s`` minimising ``|s * estimate - target|^2`` over ``[N, 3]`` positions."""
    energy = float((estimate**2).sum())
    if energy == 0:
        raise AlignmentError("scale alignment: the estimated positions are all zero")
    return float((estimate * target).sum() / energy)


def fit_alignment(estimate: np.ndarray, target: np.ndarray, method: str) -> Similarity:
    """Fit ``method`` (one of ``ALIGNMENTS``) taking ``estimate`` positions onto ``target``."""
    if method == "none":
        return Similarity()
    if method == "scale":
        return Similarity(scale=least_squares_scale(estimate, target))
    if method in ("6dof", "7dof"):
        return umeyama(estimate, target, with_scale=method == "7dof")
    raise AlignmentError(f"unknown alignment {method!r}; choose one of {', '.join(ALIGNMENTS)}")
