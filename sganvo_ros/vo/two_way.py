"""Both directions of one step: align the current frame to the previous one and back.

Why: through a narrow stereo pair most of a step's error comes from the noise of the
depth it is aligned under (``docs/odometer_accuracy.md``, "Aligning both ways"). The usual
alignment back-projects the current frame's pixels under the current frame's stereo depth.
Aligning the other way, the previous frame's pixels under the previous frame's depth into
the current image, measures the same motion under a depth whose noise is independent of it.
The mean of the two has half the depth noise's variance; both see the same images, so the
image noise's share does not fall.

The mean is taken with equal weights. Weighting each direction by its own covariance was
tried: it gave larger step errors than the plain mean on the D435- and OAK-D-like drives.

Covariances follow the convention of :mod:`sganvo_ros.vo.covariance`.
"""

from __future__ import annotations

import numpy as np
import torch

from sganvo_ros.geometry import so3_exp, so3_log
from sganvo_ros.vo.covariance import skew


def inverse_step_covariance(covariance_a_b: np.ndarray, t_a_b: np.ndarray) -> np.ndarray:
    """Return the covariance of ``T_b_a = T_a_b^-1`` from that of ``T_a_b``.

    With the true ``R`` equal to ``exp(dphi) R`` and the true ``t`` to ``t + dt`` in ``a``'s
    axes, the inverse's errors are ``-R^T dphi`` and ``-R^T (dt + [t]_x dphi)`` in ``b``'s.
    """
    rotation = np.asarray(t_a_b, dtype=np.float64)[:3, :3]
    translation = np.asarray(t_a_b, dtype=np.float64)[:3, 3]
    jacobian = np.zeros((6, 6))
    jacobian[:3, :3] = -rotation.T
    jacobian[:3, 3:] = -rotation.T @ skew(translation)
    jacobian[3:, 3:] = -rotation.T
    out = jacobian @ covariance_a_b @ jacobian.T
    return 0.5 * (out + out.T)


def midpoint(t_first: np.ndarray, t_second: np.ndarray) -> np.ndarray:
    """Return the transform halfway between two ``[4, 4]`` estimates of one motion.

    Halfway along the error convention's coordinates: the mean of the translations, and the
    rotation turned from the first halfway to the second. Symmetric in its arguments.
    """
    first = np.asarray(t_first, dtype=np.float64)
    second = np.asarray(t_second, dtype=np.float64)
    turn = so3_log(torch.from_numpy(second[:3, :3] @ first[:3, :3].T)[None])[0]
    out = np.eye(4)
    out[:3, :3] = so3_exp(0.5 * turn[None])[0].numpy() @ first[:3, :3]
    out[:3, 3] = 0.5 * (first[:3, 3] + second[:3, 3])
    return out


def midpoint_terms(
    forward: tuple[np.ndarray, np.ndarray, np.ndarray],
    backward: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the covariance terms of :func:`midpoint` from each direction's, in one frame.

    Each is ``(photometric, depth noise, depth offset)`` of one direction's step, in the
    previous camera's axes. The image noise is shared by both directions, so its term is
    their mean; the depths are two frames' measurements, independent, so each depth term
    is a quarter of their sum.
    """
    photometric = 0.5 * (forward[0] + backward[0])
    return (photometric, *(0.25 * (f + b) for f, b in zip(forward[1:], backward[1:], strict=True)))
