"""What stereo matching and the motion alignment see: the network's input, or wider.

The same crop of the camera image as the network's, at a larger width.

Why: the network takes 416x128, but a camera delivers more. Stereo disparities measured at
416 pixels across are coarse on a narrow pair (a RealSense D435's 5 cm baseline has a pixel
or two of disparity beyond 10 m), and the alignment's precision grows with the pixels it
aligns. With ``align_width`` above the network's width the odometer matches and aligns on
the network's crop resized to that width instead (at most the crop's own width, so at the
camera's resolution), and brings the measured disparities down to the network's size for
the depth it returns. The pyramid gains the levels that keep its coarsest level the size it
had, so large motions still converge. It costs time: a row of ``bench/compare.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from sganvo_ros.vo.network_input import InputFit


@dataclass(frozen=True)
class AlignmentView:
    """One frame as the alignment sees it; ``scale`` is its width over the network's."""

    left: np.ndarray  # [h, w, 3] uint8
    right: np.ndarray | None
    image: torch.Tensor  # [1, 3, h, w] float in [0, 1]: ``left``
    intrinsics: torch.Tensor  # [3, 3] at this size
    scale: float

    def enlargement(self, fit: InputFit) -> float:
        """Return its width over the camera crop's it was made from: over 1, interpolated."""
        return self.left.shape[1] / fit.crop[2]

    @property
    def extra_levels(self) -> int:
        """Pyramid levels to add so that the coarsest level keeps the network-size one's."""
        return max(0, round(math.log2(self.scale)))


def alignment_fit(fit: InputFit, align_width: int) -> InputFit | None:
    """Return the network's crop at ``min(align_width, crop width)``, the network's aspect.

    None when that is no wider than the network's input: the alignment runs on that.
    """
    width = min(align_width, fit.crop[2])
    if width <= fit.size[0]:
        return None
    return InputFit(fit.crop, (width, round(width * fit.size[1] / fit.size[0])))


def shrink_disparity(disparity_px: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bring a disparity map (px, NaN = unmeasured) to ``size`` (width, height), in its px.

    Each output pixel averages the measured pixels it covers, and stays unmeasured when
    fewer than half of them are; the values scale by the width ratio.
    """
    measured = np.isfinite(disparity_px)
    total = cv2.resize(np.where(measured, disparity_px, 0.0), size, interpolation=cv2.INTER_AREA)
    share = cv2.resize(measured.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    ratio = size[0] / disparity_px.shape[1]
    mean = np.divide(total, share, out=np.full_like(total, np.nan), where=share >= 0.5)
    return (mean * ratio).astype(np.float32)
