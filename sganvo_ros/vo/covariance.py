"""The covariance of each frame's motion, from the photometric alignment, and its frame changes.

Why: a filter such as robot_localization's EKF weighs the odometry by the covariance it is
given, so that covariance has to follow the real error, frame by frame. The refinement's
Gauss-Newton normal matrix ``H = J^T W J`` says how sharply the photometric cost curves
around the motion it found: ``sigma^2 H^-1``, with ``sigma^2`` the weighted residual variance,
is the motion's covariance if every pixel's error were independent. They are not
(neighbouring pixels share the depth error and the interpolation), and a stereo depth that
is a few per cent off scales the whole step, which no image residual shows. So the
covariance adds a relative scale uncertainty along the step, and one factor inflates the
whole; both are calibrated on training drives (``OdometerConfig.covariance_scale`` and
``covariance_scale_stddev``; ``bench/covariance_consistency.py`` measures them on held-out
ones).

Convention everywhere here: the 6x6 covariance of a transform ``T = (R, t)`` is that of its
error ``[dt, dphi]``, with the true ``t`` equal to ``t + dt`` and the true ``R`` equal to
``exp(dphi) R``, both in the axes of the transform's parent frame (for a step ``T_prev_cur``,
the previous camera's optical axes), rotation as an axis-angle vector: the order
``[x, y, z, rx, ry, rz]`` of ROS messages.
"""

from __future__ import annotations

import numpy as np


def skew(vector: np.ndarray) -> np.ndarray:
    """``[v]_x``, the matrix of ``v x .``."""
    x, y, z = np.asarray(vector, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _blocks(top_left: np.ndarray, top_right: np.ndarray, bottom_right: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    out[:3, :3], out[:3, 3:], out[3:, 3:] = top_left, top_right, bottom_right
    return out


def alignment_covariance(
    normal_matrix: np.ndarray,
    residual_variance: float,
    t_prev_cur: np.ndarray,
    scale: float = 1.0,
    scale_stddev: float = 0.0,
) -> np.ndarray:
    """Return the covariance of a refined step ``t_prev_cur`` ``[4, 4]``.

    ``normal_matrix`` is the alignment's ``J^T W J`` of the left perturbation
    ``exp([rho, phi]) T`` (a point moves by ``rho + phi x p``), which shifts the step's
    translation by ``rho - [t]_x phi``: the map below turns its covariance into the
    convention of this module. ``scale`` multiplies ``sigma^2 H^-1``; ``scale_stddev`` is the
    relative standard deviation of the step's length along its direction.
    """
    translation = np.asarray(t_prev_cur, dtype=np.float64)[:3, 3]
    perturbation = residual_variance * np.linalg.inv(np.asarray(normal_matrix, np.float64))
    to_error = _blocks(np.eye(3), -skew(translation), np.eye(3))
    raw = to_error @ perturbation @ to_error.T
    return calibrated_covariance(0.5 * (raw + raw.T), translation, scale, scale_stddev)


def calibrated_covariance(
    raw: np.ndarray, translation: np.ndarray, scale: float, scale_stddev: float
) -> np.ndarray:
    """``scale`` times a step's raw ``sigma^2 H^-1`` plus its length uncertainty along it.

    The two factors a calibration fits (``bench/covariance_consistency.py``), applied to the
    covariance of :func:`alignment_covariance` with ``scale`` 1 and ``scale_stddev`` 0.
    """
    covariance = scale * np.asarray(raw, dtype=np.float64)
    covariance[:3, :3] += scale_stddev**2 * np.outer(translation, translation)
    return covariance


def compose_covariance(
    covariance_ab: np.ndarray, t_a_b: np.ndarray, covariance_bc: np.ndarray, t_b_c: np.ndarray
) -> np.ndarray:
    """Return the covariance of ``T_a_c = T_a_b T_b_c`` from those of two independent transforms.

    The pose covariance of a chain of steps, step by step: the error of ``T_a_b``'s rotation
    swings ``T_b_c``'s translation, which is why drift grows faster than a sum of steps.
    """
    rotation_ab = np.asarray(t_a_b, dtype=np.float64)[:3, :3]
    lever = rotation_ab @ np.asarray(t_b_c, dtype=np.float64)[:3, 3]
    carry = _blocks(np.eye(3), -skew(lever), np.eye(3))
    rotate = _blocks(rotation_ab, np.zeros((3, 3)), rotation_ab)
    covariance = carry @ covariance_ab @ carry.T + rotate @ covariance_bc @ rotate.T
    return 0.5 * (covariance + covariance.T)


def conjugate_covariance(
    covariance: np.ndarray, transform: np.ndarray, t_x_c: np.ndarray
) -> np.ndarray:
    """Return the covariance of ``X T X^-1`` from that of ``T``, for a fixed ``X = t_x_c``.

    What a pose or a step of the camera becomes for a body the camera is fixed on (``X`` =
    ``T_base_camera``): the axes rotate, and a rotation error of the camera swings the
    body's origin about the camera, a lever arm of ``X``'s translation.
    """
    rotation_x = np.asarray(t_x_c, dtype=np.float64)[:3, :3]
    origin_x = np.asarray(t_x_c, dtype=np.float64)[:3, 3]
    rotation = rotation_x @ np.asarray(transform, dtype=np.float64)[:3, :3] @ rotation_x.T
    jacobian = _blocks(rotation_x, skew(rotation @ origin_x) @ rotation_x, rotation_x)
    out = jacobian @ covariance @ jacobian.T
    return 0.5 * (out + out.T)
