"""Sub-pixel refinement of matched disparities: one-dimensional Lucas-Kanade on the pair.

Why: OpenCV's block and semi-global matchers find the best integer disparity, then
interpolate the fraction with a parabola through the block costs. That fraction is biased:
on the synthetic drives through KITTI's rig the disparities of points 16 to 65 m away (2 to
8 px at 416 pixels across) came out 0.03 to 0.06 px too large, about 1 % of their depth
(``docs/odometer_accuracy.md``, "Sub-pixel disparities"). The alignment's translation scales
with the depth it aligns under, so every step came out about 0.6 % short, and that bias, not
the frame-to-frame noise, was most of the drift.

The refinement keeps the matcher's disparity ``d`` as the start and moves it to the
least-squares fit of ``right(u - d) = left(u)`` over a small window around each pixel,
with the right image's horizontal gradient: a Gauss-Newton step on the intensities
themselves, which has no such interpolation bias. Steps are capped at half a pixel, so
the matcher's integer search keeps deciding which match it is; pixels the matcher left
unmeasured stay unmeasured.

With ``vertical_slope`` each window fits a disparity that changes linearly down the window,
as on the ground or a floor, and each pixel takes the fit's value at its own row. A flat fit
over such a window is pulled towards its rows of most gradient energy, the far rows, where
the texture is finest: on the 3x3-ray drives that put block matches 0.3 to 1.4 % short at
the median (``docs/odometer_accuracy.md``, "A disparity slope in the sub-pixel window").
"""

from __future__ import annotations

import cv2
import numpy as np

MAX_STEP_PX = 0.5  # a refinement moves within the matcher's pixel, never to another match
_MIN_GRADIENT_ENERGY = 1e-3  # sum of g^2 over the window below which a pixel is left as is


def grey_float(image: np.ndarray) -> np.ndarray:
    """``[H, W, 3]`` uint8 RGB or ``[H, W]`` grey -> ``[H, W]`` float32 grey levels."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32)


def refine_disparity(
    left: np.ndarray,
    right: np.ndarray,
    disparity_px: np.ndarray,
    iterations: int,
    window: int,
    vertical_slope: bool = False,
) -> np.ndarray:
    """Return ``disparity_px`` (NaN = unmeasured) refined by ``iterations`` Gauss-Newton steps.

    ``left``/``right``: the rectified pair the disparities were matched on (RGB or grey);
    ``window``: odd side (px) of the box each pixel's fit sums over; ``vertical_slope``: fit
    a disparity that changes down each window too.
    """
    if iterations <= 0:
        return disparity_px
    left_grey, right_grey = grey_float(left), grey_float(right)
    height, width = left_grey.shape
    columns, rows = np.meshgrid(
        np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32)
    )
    gradient = cv2.Sobel(right_grey, cv2.CV_32F, 1, 0, ksize=1) * 0.5  # central difference
    measured = np.isfinite(disparity_px)
    weight = measured.astype(np.float32)  # only measured pixels vote in each window
    disparity = np.where(measured, disparity_px, 0.0).astype(np.float32)
    box = (window, window)
    for _ in range(iterations):
        source = columns - disparity
        warped = cv2.remap(right_grey, source, rows, cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
        slope = cv2.remap(gradient, source, rows, cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
        residual = warped - left_grey
        # d(residual)/dd = -slope, so the Gauss-Newton step is sum(g r) / sum(g^2)
        numerator = cv2.boxFilter(slope * residual * weight, -1, box, normalize=False)
        energy = cv2.boxFilter(slope * slope * weight, -1, box, normalize=False)
        step = np.divide(
            numerator, energy, out=np.zeros_like(numerator), where=energy > _MIN_GRADIENT_ENERGY
        )
        if vertical_slope:
            step = _sloped_step(slope, residual, weight, disparity, rows, box, step)
        disparity += np.clip(step, -MAX_STEP_PX, MAX_STEP_PX)
    return np.where(measured, disparity, np.nan).astype(np.float32)


def _sloped_step(
    gradient: np.ndarray,
    residual: np.ndarray,
    weight: np.ndarray,
    disparity: np.ndarray,
    rows: np.ndarray,
    box: tuple[int, int],
    flat_step: np.ndarray,
) -> np.ndarray:
    """Return the step to ``a`` of the least-squares ``d(q) = a + b (y_q - y_p)`` a window.

    Each pixel ``q`` asks for ``d_q + r_q / g_q``, weighted by ``g_q^2``; the window sums of
    ``y_q`` and ``y_q^2`` give those of ``y_q - y_p`` about each centre row ``y_p``. Where
    the slope is not determined (too few rows with gradient), the flat step stands.
    """

    def window_sum(values: np.ndarray) -> np.ndarray:
        return cv2.boxFilter(values, cv2.CV_64F, box, normalize=False)

    g = gradient.astype(np.float64)
    y = rows.astype(np.float64)
    energy = g * g * weight
    target = g * (residual + g * disparity) * weight  # g^2 times the disparity q asks for
    e0, e1, e2 = window_sum(energy), window_sum(energy * y), window_sum(energy * y * y)
    t0, t1 = window_sum(target), window_sum(target * y)
    a11, a12, a22 = e0, e1 - y * e0, e2 - 2.0 * y * e1 + y * y * e0
    b2 = t1 - y * t0
    determinant = a11 * a22 - a12 * a12
    solved = (a11 > _MIN_GRADIENT_ENERGY) & (determinant > 1e-6 * a11 * a22)
    centre = (a22 * t0 - a12 * b2) / np.where(solved, determinant, 1.0)
    return np.where(solved, centre - disparity, flat_step).astype(np.float32)
