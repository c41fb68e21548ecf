"""The covariance of each frame's motion, from the photometric alignment, and its frame changes.

Why: a filter such as robot_localization's EKF weighs the odometry by the covariance it is
given, so that covariance has to follow the real error, frame by frame. The refinement's
Gauss-Newton normal matrix ``H = J^T W J`` says how sharply the photometric cost curves
around the motion it found: ``sigma^2 H^-1``, with ``sigma^2`` the weighted residual variance,
is the motion's covariance if every pixel's error were independent. It is not all: the
stereo depth under the alignment is noisy, and its noise moves the motion the more, the
farther the points and the smaller the rig's ``f_x b`` (``dZ = Z^2 dd / (f_x b)``), and only
where there is parallax (a still camera's depth moves nothing). So a second term propagates
a disparity noise of ``sigma_d`` px at each pixel through the same alignment,
``sigma_d^2 / (f_x b)^2 H^-1 S H^-1`` (:attr:`RefinementResult.depth_sensitivity` gives
``S``). A matcher's errors are not all independent, though: one offset ``sigma_c`` shared by
every pixel of a frame (a sub-pixel bias, or a rig's rectification) scales the whole depth,
and with it the step's length, while it barely turns the camera. Independent noise alone
had to be made large enough to explain the length, and then made the rotation ten times
too uncertain through narrow pairs; the offset's term, ``sigma_c^2 / (f_x b)^2 H^-1 s s^T
H^-1`` (:attr:`RefinementResult.depth_offset_sensitivity` gives ``s``), carries the length.
Neither source is independent from pixel to pixel (neighbouring pixels share the
interpolation and the matcher's block), so every term is scaled by factors calibrated on
training drives (``OdometerConfig.covariance_scale`` and, per stereo matcher,
:data:`CALIBRATED_STEREO_NOISE`; ``bench/covariance_consistency.py`` fits them and measures
them on held-out drives). The terms also trust some combinations of axes far more than the
errors bear out, so a last factor, the decorrelation, adds a small independent share to
each axis. Before this, the depth's part was a relative length uncertainty along the step
fitted on KITTI's rig alone, which a ZED-like rig with a quarter of its ``f_x b`` exceeded
eight-fold.

Convention everywhere here: the 6x6 covariance of a transform ``T = (R, t)`` is that of its
error ``[dt, dphi]``, with the true ``t`` equal to ``t + dt`` and the true ``R`` equal to
``exp(dphi) R``, both in the axes of the transform's parent frame (for a step ``T_prev_cur``,
the previous camera's optical axes), rotation as an axis-angle vector: the order
``[x, y, z, rx, ry, rz]`` of ROS messages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StereoNoise:
    """How one stereo matcher's disparity errors enter a step's covariance.

    ``stddev_px``: independent at each pixel (an effective value, since neighbours share the
    matcher's block); ``offset_px``: one offset shared by every pixel of a frame;
    ``decorrelation``: the share of each axis's own variance added independently, which caps
    every correlation at ``1 / (1 + decorrelation)``. Pixels of the aligned view.
    """

    stddev_px: float
    offset_px: float
    decorrelation: float


_SEMI_GLOBAL_NOISE = StereoNoise(stddev_px=0.5, offset_px=0.0906, decorrelation=0.2)
# By (matcher, stereo_depth.stereo_pair), fitted by bench/covariance_consistency.py on
# drives each runs on: block matching on a wide pair on KITTI's rig (three drives at speed
# and two creeping), and on a narrow one through robot rigs whose pixels integrate the light
# (a ZED-, a RealSense-D435- and an OAK-D-like camera, 3x3 rays a pixel); semi-global
# matching on six drives through those rigs (one ray a pixel), which serves a wide pair too.
CALIBRATED_STEREO_NOISE: dict[tuple[str, str], StereoNoise] = {
    ("block", "wide"): StereoNoise(stddev_px=1.35, offset_px=0.308, decorrelation=0.04),
    # with the disparity slope (stereo_subpixel_slope: auto), refitted at kappa 0.512
    ("block", "narrow"): StereoNoise(stddev_px=0.175, offset_px=0.0111, decorrelation=0.0),
    ("semi-global", "narrow"): _SEMI_GLOBAL_NOISE,
    ("semi-global", "wide"): _SEMI_GLOBAL_NOISE,
}


def disparity_noise_gain(enlargement: float) -> float:
    """How many times the matcher's disparity noise exceeds the calibrated one, in view px.

    ``enlargement``: the aligned view's width over the camera crop's (the calibration's
    cameras are all at least as wide as the view, so 1 or less leaves the noise as
    calibrated). A narrower camera's image is enlarged before matching, and its
    interpolated pixels hold no more than the camera's own: each view pixel's gradient is
    ``enlargement`` times weaker, and the matcher's block holds ``enlargement**2`` times
    fewer independent pixels, so the disparity error grows as the enlargement squared.
    """
    return max(1.0, float(enlargement)) ** 2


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
    depth_sensitivity: np.ndarray | None = None,
    disparity_variance: float = 0.0,
) -> np.ndarray:
    """Return the covariance of a refined step ``t_prev_cur`` ``[4, 4]``.

    ``normal_matrix`` is the alignment's ``J^T W J`` of the left perturbation
    ``exp([rho, phi]) T`` (a point moves by ``rho + phi x p``), which shifts the step's
    translation by ``rho - [t]_x phi``: the map below turns its covariance into the
    convention of this module. ``scale`` multiplies ``sigma^2 H^-1``;
    ``disparity_variance`` is ``(sigma_d / (f_x b))^2`` of the depth's term with
    ``depth_sensitivity`` ``S`` (both or neither).
    """
    translation = np.asarray(t_prev_cur, dtype=np.float64)[:3, 3]
    inverse = np.linalg.inv(np.asarray(normal_matrix, np.float64))
    perturbation = scale * residual_variance * inverse
    if depth_sensitivity is not None:
        perturbation += disparity_variance * inverse @ depth_sensitivity @ inverse
    to_error = _blocks(np.eye(3), -skew(translation), np.eye(3))
    raw = to_error @ perturbation @ to_error.T
    return 0.5 * (raw + raw.T)


def calibrated_covariance(
    photometric: np.ndarray,
    depth: np.ndarray,
    depth_offset: np.ndarray,
    scale: float,
    noise: StereoNoise,
) -> np.ndarray:
    """Return the step covariance from its three unit-factor terms under calibrated factors.

    ``photometric`` is :func:`alignment_covariance` with ``scale`` 1, ``depth`` its term of
    independent disparity noise alone at 1 px and ``depth_offset`` that of one shared
    disparity offset of 1 px (``[6, 6]`` each, or stacks of them); the odometer and the
    calibration (``bench/covariance_consistency.py``) both combine them here. The
    decorrelation is there because all terms come from one alignment, which makes some
    combinations of axes (the pitch with the vertical motion, the yaw with the sideways one)
    look far surer than they are.
    """
    combined = scale * photometric + noise.stddev_px**2 * depth + noise.offset_px**2 * depth_offset
    return combined + noise.decorrelation * (combined * np.eye(6))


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
