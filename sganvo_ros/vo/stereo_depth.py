"""Stereo depth fusion: the network's depth, corrected wherever the stereo pair measures it.

The paper uses the right camera for training only. A robot running ``vo_node`` has it at run
time too, and a rectified pair measures disparity directly where there is texture, while
the network guesses from one image. So, beyond the paper, each frame's disparity is:

* the semi-global block matching disparity (OpenCV's SGBM, 3-way) where the matcher finds
  a unique, left-right consistent match; the images are padded on the left by the search
  range first, so the left border band, where the right camera sees less, is matched too;
* elsewhere (texture-free walls, occlusions), the network's disparity times the geometric
  mean of ``d_stereo / d_network`` over the measured pixels of a ``fill_window`` box around
  it: the network gives the shape, the nearby measurements its scale.

Everything runs at the network size on the images the network saw. No torch here: inputs
and outputs are numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

_SGBM_SCALE = 16.0  # OpenCV returns fixed-point disparities with 4 fractional bits


@dataclass(frozen=True)
class StereoDepthConfig:
    """The matcher's settings; the defaults gave the model card's numbers.

    ``block_size``: odd SGBM block side (px); ``uniqueness_ratio``: percent margin the best
    match must win by; ``fill_window``: odd side (px) of the box whose measured pixels set
    the network's scale where nothing was measured; ``min_disparity_px``: matches below it
    (260 m at KITTI's 416-pixel network width) count as unmeasured.
    """

    block_size: int = 5
    uniqueness_ratio: int = 10
    fill_window: int = 31
    min_disparity_px: float = 0.5

    def __post_init__(self) -> None:
        for name in ("block_size", "fill_window"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1 or value % 2 == 0:
                raise ValueError(f"stereo {name} must be an odd positive integer, got {value!r}")
        if not isinstance(self.uniqueness_ratio, int) or not 0 <= self.uniqueness_ratio <= 100:
            raise ValueError(
                f"stereo uniqueness_ratio must be an integer 0..100, got {self.uniqueness_ratio!r}"
            )
        if not (math.isfinite(self.min_disparity_px) and self.min_disparity_px > 0):
            raise ValueError(
                f"stereo min_disparity_px must be a positive number, got {self.min_disparity_px}"
            )


class StereoDepthFusion:
    """One SGBM matcher for a fixed search range; :meth:`fuse` runs per frame."""

    def __init__(self, max_disparity_px: float, config: StereoDepthConfig | None = None) -> None:
        self.config = config or StereoDepthConfig()
        # SGBM searches a multiple of 16 pixels: the smallest that covers the network's range.
        self.search_px = max(16, int(math.ceil(max_disparity_px / 16.0)) * 16)
        block = self.config.block_size
        self._matcher = cv2.StereoSGBM_create(
            minDisparity=0,
            numDisparities=self.search_px,
            blockSize=block,
            P1=8 * 3 * block**2,
            P2=32 * 3 * block**2,
            disp12MaxDiff=1,
            uniquenessRatio=self.config.uniqueness_ratio,
            speckleWindowSize=100,
            speckleRange=2,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
        )

    def measure(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Return SGBM disparity in pixels, ``[H, W]`` float32, NaN where nothing matched.

        ``left``/``right``: rectified ``[H, W, 3]`` uint8 RGB of the same size.
        """
        pad = self.search_px
        grey = [
            cv2.copyMakeBorder(
                cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), 0, 0, pad, 0, cv2.BORDER_REPLICATE
            )
            for image in (left, right)
        ]
        disparity = self._matcher.compute(grey[0], grey[1])[:, pad:].astype(np.float32)
        disparity /= _SGBM_SCALE
        disparity[disparity < self.config.min_disparity_px] = np.nan
        return disparity

    def fuse(
        self, left: np.ndarray, right: np.ndarray, network_disparity_px: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """Return the fused disparity (px, float32 ``[H, W]``) and the measured fraction.

        ``network_disparity_px`` must be positive and have the images' size.
        """
        if network_disparity_px.shape != left.shape[:2]:
            raise ValueError(
                f"network disparity {network_disparity_px.shape} and image {left.shape[:2]} "
                "differ in size"
            )
        measured = self.measure(left, right)
        fused = fill_unmeasured(measured, network_disparity_px, self.config.fill_window)
        return fused, float(np.isfinite(measured).mean())


def fill_unmeasured(measured: np.ndarray, network: np.ndarray, fill_window: int) -> np.ndarray:
    """Keep the measured disparities; elsewhere scale the network's by its nearby error.

    The scale is the geometric mean of ``measured / network`` over the measured pixels of the
    ``fill_window`` box around each pixel, 1 where the box holds none. Float32 ``[H, W]``.
    """
    valid = np.isfinite(measured)
    network = network.astype(np.float32)
    log_ratio = np.where(valid, np.log(np.where(valid, measured, 1.0) / network), 0.0)
    window = (fill_window, fill_window)
    weight = cv2.blur(valid.astype(np.float32), window, borderType=cv2.BORDER_REFLECT)
    total = cv2.blur(log_ratio.astype(np.float32), window, borderType=cv2.BORDER_REFLECT)
    scale = np.exp(np.divide(total, weight, out=np.zeros_like(total), where=weight > 1e-3))
    return np.where(valid, measured, network * scale).astype(np.float32)
