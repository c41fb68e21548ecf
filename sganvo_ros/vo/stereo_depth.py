"""Stereo depth fusion: the network's depth, corrected wherever the stereo pair measures it.

The paper uses the right camera for training only. A robot running ``vo_node`` has it at run
time too, and a rectified pair measures disparity directly where there is texture, while
the network guesses from one image. So, beyond the paper, each frame's disparity is:

* the stereo matcher's disparity where it finds a unique, left-right consistent match: plain
  block matching (OpenCV's StereoBM, ``matcher: block``), which measures only textured
  pixels, or semi-global matching (StereoSGBM, 3-way, ``matcher: semi-global``), which also
  propagates matches into weak texture; the images are padded on the left by the search
  range first, so the left border band, where the right camera sees less, is matched too;
* each match's fraction of a pixel refined on the pair itself: one Gauss-Newton step of the
  intensities over a 9x9 window, the block matcher's block
  (:mod:`sganvo_ros.vo.subpixel_disparity`); the matchers' own parabola through the block
  costs put far points about 1 % too near;
* the network's disparity times the geometric mean of ``d_stereo / d_network`` over the
  measured pixels of a ``fill_window`` box around each pixel: the network gives the shape,
  the nearby measurements its scale. Where nothing was measured (texture-free walls,
  occlusions) that is the disparity; where a match was, the two are averaged by their
  inverse variances, the match's ``match_noise_px`` against the scaled network's
  ``prior_noise`` times itself. A match errs by 0.15 to 0.7 px whatever its range, with
  heavy tails, so far points of a narrow pair (a disparity of a pixel or two) lean on the
  scaled network and near ones keep their match. Through the D435- and
  OAK-D-like rigs that took the depth's Abs Rel down by about a sixth; the alignment, which
  aligns under the matches alone, does not see it (``docs/odometer_accuracy.md``);

On a wide pair such as KITTI's, block matching is the faster choice and the better one for
the motion, but not for the depth image (``docs/odometer_accuracy.md``): at 416x128 it takes
about 5 ms a frame on one thread against SGBM's 12, and the fewer but surer matches it keeps
give the motion refinement a better depth to align under (SGBM's disparities run about 1 %
short at the median, and every step came out that much too long), while the network fills
more of the image, so the depth returned scores worse. On a narrow pair (a few centimetres,
small disparities) semi-global matching wins on both, so the odometer's ``auto`` choice
(:func:`auto_matcher`) goes by the rig. Everything runs at the network size on the images
the network saw.
No torch here: inputs and outputs are numpy arrays.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from sganvo_ros.vo.subpixel_disparity import refine_disparity

_SGBM_SCALE = 16.0  # OpenCV returns fixed-point disparities with 4 fractional bits
MATCHERS = ("block", "semi-global")
AUTO_MATCHER = "auto"
MATCHER_CHOICES = (AUTO_MATCHER, *MATCHERS)  # what the odometer and vo_node accept
# A pair is wide when a point 1 m away has at least this disparity (px at the network size,
# fx * baseline), and ``auto`` then takes block matching: KITTI's 0.54 m pair has 130, where
# block matching gave the better motion; a ZED-like 0.12 m pair has 30, a narrow one, where
# semi-global matching gave a depth image twice as good (docs/odometer_accuracy.md).
AUTO_BLOCK_MIN_FX_BASELINE_PX = 60.0
PAIRS = ("wide", "narrow")


def stereo_pair(fx_baseline_px: float) -> str:
    """Return ``wide`` (KITTI's rig) or ``narrow`` (a robot camera's) for a rig's ``fx * b``.

    The defaults that go by the rig go by this, and so does the covariance's calibration:
    a matcher's errors differ where disparities are a few pixels.
    """
    return "wide" if fx_baseline_px >= AUTO_BLOCK_MIN_FX_BASELINE_PX else "narrow"


def auto_matcher(fx_baseline_px: float) -> str:
    """Return the matcher ``auto`` takes for a rig: block for wide pairs, else semi-global."""
    return "block" if stereo_pair(fx_baseline_px) == "wide" else "semi-global"


# Each matcher's block side when the config names none: 5 px keeps SGBM's smoothing local,
# while plain block matching, with no smoothing at all, needs 9 px to match reliably.
_DEFAULT_BLOCK_SIZE = {"block": 9, "semi-global": 5}


@dataclass(frozen=True)
class StereoDepthConfig:
    """The matcher's settings; the defaults gave the model card's numbers.

    ``matcher``: one of :data:`MATCHERS` (see the module doc); ``block_size``: odd block
    side (px), None for the matcher's own; ``uniqueness_ratio``: percent margin the best
    match must win by; ``fill_window``: odd side (px) of the box whose measured pixels set
    the network's scale where nothing was measured; ``min_disparity_px``: matches below it
    (520 m at KITTI's 416-pixel network width, 42 m through a D435's 5 cm pair) count as
    unmeasured. Dropping matches biases the rest: of the far points whose noisy disparity
    lands near the limit, only those measured too large survive, so a higher limit puts the
    far scene nearer (0.5 px made a D435's steps 2.4 % short, 0.25 px 1.7 %).
    ``subpixel_iterations``: Gauss-Newton steps of
    :func:`~sganvo_ros.vo.subpixel_disparity.refine_disparity` on each match (0 = the
    matcher's own parabola), over ``subpixel_window`` (odd, px), with a disparity that
    changes down the window when ``subpixel_slope`` (as on a floor). ``match_noise_px`` and
    ``prior_noise``: the standard deviations of a match (px) and of the locally scaled
    network (a fraction of its disparity) that :func:`fuse_with_network` weighs them by;
    ``prior_noise`` 0 keeps the matches as measured. The scaled network's error at the
    matched pixels of the robot-rig calibration drives is 14 % (robust spread).
    """

    matcher: str = "semi-global"
    block_size: int | None = None
    uniqueness_ratio: int = 10
    fill_window: int = 31
    min_disparity_px: float = 0.25
    subpixel_iterations: int = 1
    subpixel_window: int = 9
    subpixel_slope: bool = False
    match_noise_px: float = 0.5
    prior_noise: float = 0.15

    def __post_init__(self) -> None:
        if self.matcher not in MATCHERS:
            raise ValueError(f"stereo matcher must be one of {MATCHERS}, got {self.matcher!r}")
        for name in ("block_size", "fill_window", "subpixel_window"):
            value = getattr(self, name)
            if name == "block_size" and value is None:
                continue
            if not isinstance(value, int) or value < 1 or value % 2 == 0:
                raise ValueError(f"stereo {name} must be an odd positive integer, got {value!r}")
        if not isinstance(self.uniqueness_ratio, int) or not 0 <= self.uniqueness_ratio <= 100:
            raise ValueError(
                f"stereo uniqueness_ratio must be an integer 0..100, got {self.uniqueness_ratio!r}"
            )
        if not isinstance(self.subpixel_slope, bool):
            raise ValueError(
                f"stereo subpixel_slope must be true or false, got {self.subpixel_slope!r}"
            )
        if not isinstance(self.subpixel_iterations, int) or self.subpixel_iterations < 0:
            raise ValueError(
                "stereo subpixel_iterations must be a non-negative integer, "
                f"got {self.subpixel_iterations!r}"
            )
        if self.matcher == "block" and self.block_size is not None and self.block_size < 5:
            raise ValueError(
                f"stereo block_size must be >= 5 for block matching, got {self.block_size}"
            )
        if not (math.isfinite(self.min_disparity_px) and self.min_disparity_px > 0):
            raise ValueError(
                f"stereo min_disparity_px must be a positive number, got {self.min_disparity_px}"
            )
        if not (math.isfinite(self.match_noise_px) and self.match_noise_px > 0):
            raise ValueError(
                f"stereo match_noise_px must be a positive number, got {self.match_noise_px}"
            )
        if not (math.isfinite(self.prior_noise) and self.prior_noise >= 0):
            raise ValueError(
                f"stereo prior_noise must be a number >= 0, got {self.prior_noise}"
            )


class StereoDepthFusion:
    """One matcher for a fixed search range; :meth:`fuse` runs per frame.

    Safe to call from several threads: an OpenCV matcher keeps its work buffers between
    calls, so two matches at once on one matcher spoil each other, and the odometer matches
    in whichever thread begins a frame, and again in the one that redoes it.
    """

    def __init__(self, max_disparity_px: float, config: StereoDepthConfig | None = None) -> None:
        self.config = config or StereoDepthConfig()
        self.max_disparity_px = max_disparity_px
        # Both matchers search a multiple of 16 pixels: the smallest that covers the range.
        self.search_px = max(16, int(math.ceil(max_disparity_px / 16.0)) * 16)
        self._matcher = _create_matcher(self.config, self.search_px)
        self._matcher_lock = threading.Lock()

    def measure(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Return the matched disparity in pixels, ``[H, W]`` float32, NaN where nothing matched.

        ``left``/``right``: rectified ``[H, W, 3]`` uint8 RGB of the same size.
        """
        pad = self.search_px
        grey = [
            cv2.copyMakeBorder(
                cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), 0, 0, pad, 0, cv2.BORDER_REPLICATE
            )
            for image in (left, right)
        ]
        with self._matcher_lock:
            matched = self._matcher.compute(grey[0], grey[1])
        disparity = matched[:, pad:].astype(np.float32)
        disparity /= _SGBM_SCALE
        disparity[disparity < self.config.min_disparity_px] = np.nan
        config = self.config
        disparity = refine_disparity(
            grey[0][:, pad:],
            grey[1][:, pad:],
            disparity,
            config.subpixel_iterations,
            config.subpixel_window,
            config.subpixel_slope,
        )  # 0 iterations return the matcher's disparities unchanged
        disparity[~(disparity >= config.min_disparity_px)] = np.nan
        return disparity

    def fuse(
        self, left: np.ndarray, right: np.ndarray, network_disparity_px: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the fused disparity (px, float32 ``[H, W]``) and where it was measured (bool).

        ``network_disparity_px`` must be positive and have the images' size.
        """
        if network_disparity_px.shape != left.shape[:2]:
            raise ValueError(
                f"network disparity {network_disparity_px.shape} and image {left.shape[:2]} "
                "differ in size"
            )
        measured = self.measure(left, right)
        return self.fill(measured, network_disparity_px), np.isfinite(measured)

    def fill(self, measured_px: np.ndarray, network_disparity_px: np.ndarray) -> np.ndarray:
        """Return :func:`fuse_with_network` of a measurement (NaN = none) with this config."""
        config = self.config
        return fuse_with_network(
            measured_px,
            network_disparity_px,
            config.fill_window,
            config.match_noise_px,
            config.prior_noise,
        )


def scaled_network(measured: np.ndarray, network: np.ndarray, fill_window: int) -> np.ndarray:
    """Return the network's disparity scaled by its error against the nearby matches.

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
    return network * scale


def fuse_with_network(
    measured: np.ndarray,
    network: np.ndarray,
    fill_window: int,
    match_noise_px: float,
    prior_noise: float,
) -> np.ndarray:
    """Return the disparity of each pixel from its match (NaN = none) and the network's.

    The :func:`scaled_network` disparity where nothing was measured; where a match was, its
    inverse-variance mean with the scaled network, of standard deviations
    ``match_noise_px`` and ``prior_noise`` times the scaled disparity (``prior_noise`` 0:
    the match). Float32 ``[H, W]``.
    """
    valid = np.isfinite(measured)
    prior = scaled_network(measured, network, fill_window)
    if prior_noise == 0:
        return np.where(valid, measured, prior).astype(np.float32)
    prior_variance = (prior_noise * prior) ** 2
    match_share = prior_variance / (prior_variance + match_noise_px**2)
    mean = prior + match_share * (np.where(valid, measured, prior) - prior)
    return mean.astype(np.float32)


def _create_matcher(config: StereoDepthConfig, search_px: int) -> cv2.StereoMatcher:
    """Build the OpenCV matcher ``config`` names: left-right checked to 1 px, no speckles."""
    block = config.block_size or _DEFAULT_BLOCK_SIZE[config.matcher]
    if config.matcher == "block":
        matcher = cv2.StereoBM_create(numDisparities=search_px, blockSize=block)
        matcher.setUniquenessRatio(config.uniqueness_ratio)
        matcher.setDisp12MaxDiff(1)
        matcher.setSpeckleWindowSize(100)
        matcher.setSpeckleRange(2)
        return matcher
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=search_px,
        blockSize=block,
        P1=8 * 3 * block**2,
        P2=32 * 3 * block**2,
        disp12MaxDiff=1,
        uniquenessRatio=config.uniqueness_ratio,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
