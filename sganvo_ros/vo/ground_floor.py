"""The ground under the camera as a floor for the depth image: nothing lies beyond it.

Why: a narrow stereo pair barely measures a textureless road or floor. Semi-global matching
then carries disparities in from the markings and edges around it, biased small (far): on
the D435-like rig the road 2 to 3.5 m ahead came out 0.8 px short of its 3.9 px, 20 % too
far. Where nothing matched, the network's depth fills in, and the network learned the ground
through KITTI's camera 1.65 m up, not a robot's 0.3 m. Yet every ray below the horizon of a
camera over flat ground ends at the ground or in front of it. So below that horizon the depth
image's disparity is held at or above the ground's, wherever the match cannot be trusted:
unmatched pixels, and matches in texture too weak to match on. A textured match beyond the
ground (a kerb down, the floor below a step) keeps its own depth.

Rectified stereo makes a plane's disparity an affine function of the pixel, ``d = a u + b v
+ c``, so the ground is fitted to the matches below the principal row in disparity space, by
RANSAC (seeded, so the same frame gives the same plane) and a least-squares polish. A fit is
kept only if it looks like ground under a camera: disparity growing downwards, a camera
height of ``MIN_HEIGHT_M`` to ``MAX_HEIGHT_M``, a roll under ``MAX_ROLL``, and enough of the
matches on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

RANSAC_HYPOTHESES = 64
FIT_POINTS = 4000  # matches, at most, the plane is fitted to
INLIER_PX = 0.3  # plus INLIER_SHARE of the disparity
INLIER_SHARE = 0.03
MIN_SUPPORT = 0.1  # share of the fitted matches on the plane
MIN_POINTS_SHARE = 0.01  # of the image's pixels, matched below the principal row
MIN_HEIGHT_M = 0.05
MAX_HEIGHT_M = 4.0
MAX_ROLL = 0.5  # |a| / b: about 27 degrees
TEXTURE_WINDOW = 7  # px: the box the texture's rms gradient is taken over


@dataclass(frozen=True)
class GroundPlane:
    """The ground's disparity ``a u + b v + c`` (px) at pixel ``(u, v)``."""

    a: float
    b: float
    c: float
    support: float  # share of the fitted matches within the inlier tolerance

    def disparity(self, shape: tuple[int, int]) -> np.ndarray:
        """Return the plane's disparity (px, float32 ``[H, W]``), negative above its horizon."""
        height, width = shape
        u = np.arange(width, dtype=np.float32)[None, :]
        v = np.arange(height, dtype=np.float32)[:, None]
        return (self.a * u + self.b * v + self.c).astype(np.float32)

    def height_m(self, intrinsics: np.ndarray, fx_baseline: float) -> float:
        """Return the camera's height over it: ``d = fx b (v - v_h) / (h fy)`` on ground."""
        return fx_baseline / (float(intrinsics[1][1]) * self.b)


def fit_ground_plane(
    measured_px: np.ndarray, intrinsics: np.ndarray, fx_baseline: float
) -> GroundPlane | None:
    """Fit the ground to the matches (px, NaN = none) below the principal row, or None.

    ``intrinsics``: the ``3x3`` K of the matches' image; ``fx_baseline``: the rig's
    ``f_x b`` there (px m). At most ``FIT_POINTS`` matches, evenly spread, take part. None
    when the fit does not look like ground under a camera.
    """
    height, width = measured_px.shape
    first_row = int(float(intrinsics[1][2]) + height / 32) + 1
    below = measured_px[max(first_row, 0) :]
    v, u = np.nonzero(np.isfinite(below))
    if v.size < max(MIN_POINTS_SHARE * height * width, 3 * RANSAC_HYPOTHESES):
        return None
    every = -(-v.size // FIT_POINTS)  # ceil: an even spread of at most FIT_POINTS
    u = u[::every].astype(np.float64)
    d = below[v[::every], u.astype(int)].astype(np.float64)
    v = v[::every].astype(np.float64) + max(first_row, 0)
    tolerance = INLIER_PX + INLIER_SHARE * d
    triples = np.random.default_rng(0).integers(0, d.size, (RANSAC_HYPOTHESES, 3))
    systems = np.stack([u[triples], v[triples], np.ones(triples.shape)], axis=-1)
    solvable = np.abs(np.linalg.det(systems)) > 1e-6
    if not solvable.any():
        return None
    planes = np.linalg.solve(systems[solvable], d[triples][solvable][..., None])[..., 0]
    # A hypothesis at a time, element-wise: no BLAS call, whose threads would spin against
    # the node's, and no hypotheses-by-matches temporary, slow to allocate.
    votes = [np.count_nonzero(np.abs(u * a + v * b + (c - d)) < tolerance) for a, b, c in planes]
    a, b, c = planes[int(np.argmax(votes))]
    inliers = np.abs(u * a + v * b + c - d) < tolerance
    try:
        a, b, c = _least_squares_plane(u[inliers], v[inliers], d[inliers])
    except np.linalg.LinAlgError:  # the inliers on one line
        return None
    support = float((np.abs(u * a + v * b + c - d) < tolerance).mean())
    plane = GroundPlane(float(a), float(b), float(c), support)
    if plane.b <= 0 or plane.support < MIN_SUPPORT or abs(plane.a) > MAX_ROLL * plane.b:
        return None
    if not MIN_HEIGHT_M <= plane.height_m(intrinsics, fx_baseline) <= MAX_HEIGHT_M:
        return None
    return plane


def _least_squares_plane(u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Solve ``d = a u + b v + c`` by its 3x3 normal equations (sums, not BLAS)."""
    normal = np.array(
        [
            [(u * u).sum(), (u * v).sum(), u.sum()],
            [(u * v).sum(), (v * v).sum(), v.sum()],
            [u.sum(), v.sum(), float(u.size)],
        ]
    )
    return np.linalg.solve(normal, np.array([(u * d).sum(), (v * d).sum(), d.sum()]))


def texture(grey: np.ndarray) -> np.ndarray:
    """Return the rms horizontal gradient (grey levels a px) around each pixel."""
    gradient = cv2.Sobel(grey.astype(np.float32), cv2.CV_32F, 1, 0, ksize=3) / 8.0
    window = (TEXTURE_WINDOW, TEXTURE_WINDOW)
    return np.sqrt(cv2.blur(gradient * gradient, window, borderType=cv2.BORDER_REFLECT))


@dataclass(frozen=True)
class GroundFloor:
    """A frame's ground, and its pixels whose match cannot be trusted against it."""

    plane: GroundPlane
    untrusted: np.ndarray  # bool [H, W]: unmatched, or matched in too weak a texture

    @classmethod
    def of_frame(
        cls,
        measured_px: np.ndarray,
        grey: np.ndarray,
        intrinsics: np.ndarray,
        fx_baseline: float,
        min_texture: float,
    ) -> GroundFloor | None:
        """Fit the ground to the matches (px, NaN = none) of ``grey`` (0-255); None if none.

        A match in a texture under ``min_texture`` is not trusted (0: only unmatched pixels).
        """
        plane = fit_ground_plane(measured_px, intrinsics, fx_baseline)
        if plane is None:
            return None
        untrusted = ~np.isfinite(measured_px)
        if min_texture > 0:
            untrusted |= texture(grey) < min_texture
        return cls(plane, untrusted)

    def hold(self, disparity_px: np.ndarray) -> np.ndarray:
        """Return the disparity (px) with each untrusted pixel held at or above the ground's.

        Only below the plane's horizon, where its disparity is positive.
        """
        ground = self.plane.disparity(disparity_px.shape)
        floored = self.untrusted & (ground > 0) & (disparity_px < ground)
        return np.where(floored, ground, disparity_px).astype(np.float32)

    def hold_matches(self, measured_px: np.ndarray) -> np.ndarray:
        """Return the matches (px, NaN = none) with the untrusted ones held at the ground's.

        What :meth:`hold` does, to the matched pixels alone: the unmatched stay unmatched.
        """
        matched = np.isfinite(measured_px)
        held = self.hold(np.where(matched, measured_px, 0.0))
        return np.where(matched, held, np.nan).astype(np.float32)
