import numpy as np
import pytest

from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.vo.stereo_depth import StereoDepthConfig, StereoDepthFusion
from sganvo_ros.vo.subpixel_disparity import MAX_STEP_PX, refine_disparity

HEIGHT, WIDTH = 48, 160


def _texture(columns: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Return a smooth grey texture, exact at any sub-pixel position (a sum of sinusoids)."""
    value = 128 + 40 * np.sin(0.5 * columns + 0.3 * rows) + 30 * np.sin(0.37 * columns - 1.1)
    value += 20 * np.sin(0.21 * columns + 0.8 * rows + 2.0)
    return np.clip(value, 0, 255)


def _pair(disparity: float) -> tuple[np.ndarray, np.ndarray]:
    """Return grey ``left`` and ``right`` with ``right(u) = left(u + disparity)``, exactly."""
    columns, rows = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    left = _texture(columns, rows).astype(np.float32)
    right = _texture(columns + disparity, rows).astype(np.float32)
    return left, right


@pytest.mark.parametrize("disparity", [6.1, 6.3, 6.5, 6.75])
def test_a_start_up_to_a_pixel_off_converges_to_the_true_fraction(disparity):
    left, right = _pair(disparity)
    start = np.full((HEIGHT, WIDTH), round(disparity), np.float32)
    refined = refine_disparity(left, right, start, iterations=3, window=7)
    inner = refined[5:-5, 12:-5]  # away from the image borders
    assert abs(float(np.median(inner)) - disparity) < 0.01
    assert float(np.abs(inner - disparity).max()) < 0.05


def test_a_step_stays_within_the_matchers_pixel():
    left, right = _pair(8.0)
    start = np.full((HEIGHT, WIDTH), 6.0, np.float32)  # two pixels off: another match
    refined = refine_disparity(left, right, start, iterations=1, window=7)
    assert float(np.abs(refined - start).max()) <= MAX_STEP_PX + 1e-6


def test_unmeasured_pixels_stay_unmeasured_and_zero_iterations_change_nothing():
    left, right = _pair(5.5)
    start = np.full((HEIGHT, WIDTH), 5.0, np.float32)
    start[:, :20] = np.nan
    refined = refine_disparity(left, right, start, iterations=2, window=7)
    assert np.isnan(refined[:, :20]).all() and np.isfinite(refined[:, 20:]).all()
    assert refine_disparity(left, right, start, iterations=0, window=7) is start


@pytest.fixture(scope="module")
def rendered_frames(tmp_path_factory):
    """Four frames of a ``sganvo-synth`` drive through KITTI's rig at 416x128."""
    root = tmp_path_factory.mktemp("drive")
    synthesize(root, "00", 4, (416, 128), seed=5)
    sequence = KittiSequence(root, "00")
    return [(sequence.frame(i), sequence.depth(i)) for i in range(4)]


def _median_relative_error(iterations: int, frames) -> tuple[float, float]:
    """Median signed and absolute relative disparity error of block matching, 2 to 8 px."""
    fusion = StereoDepthFusion(125, StereoDepthConfig("block", subpixel_iterations=iterations))
    signed, absolute = [], []
    for frame, truth in frames:
        measured = fusion.measure(frame.left, frame.right)
        true = frame.intrinsics[0, 0] * frame.baseline / np.where(truth > 0, truth, np.inf)
        mask = np.isfinite(measured) & (true > 2) & (true < 8)
        relative = (measured[mask] - true[mask]) / true[mask]
        signed.append(relative)
        absolute.append(np.abs(relative))
    return float(np.median(np.concatenate(signed))), float(np.median(np.concatenate(absolute)))


def test_the_refinement_removes_the_matchers_bias_on_a_rendered_drive(rendered_frames):
    """Far points (16 to 65 m through KITTI's rig) whose depth sets each step's length."""
    matcher_bias, matcher_error = _median_relative_error(0, rendered_frames)
    refined_bias, refined_error = _median_relative_error(1, rendered_frames)
    assert matcher_bias > 0.004  # the parabola's bias: a depth 0.4 % or more too near
    assert abs(refined_bias) < 0.5 * matcher_bias
    assert refined_error < matcher_error


def _floor_pair() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return a pair whose disparity grows down the image, 0.25 px a row, as a floor's does.

    The texture's contrast fades down the image, so each window's far rows (the top ones)
    carry most of its gradient energy.
    """
    columns, rows = np.meshgrid(np.arange(WIDTH, dtype=float), np.arange(HEIGHT, dtype=float))
    true = 4.0 + 0.25 * rows
    contrast = np.exp(-rows / 12.0)
    left = 128 + contrast * (_texture(columns, 0.0 * rows) - 128)
    right = 128 + contrast * (_texture(columns + true, 0.0 * rows) - 128)
    return left.astype(np.float32), right.astype(np.float32), true.astype(np.float32)


def test_a_slope_in_the_window_follows_a_floor_that_a_flat_fit_blurs():
    """``vertical_slope``: each pixel takes its own row's disparity of the window's fit.

    A flat fit over 9 rows of a floor, whose disparity spans 2 px there, mixes the rows.
    """
    left, right, true = _floor_pair()
    start = np.round(true).astype(np.float32)
    flat = refine_disparity(left, right, start, iterations=1, window=9)
    sloped = refine_disparity(left, right, start, iterations=1, window=9, vertical_slope=True)
    inner = (slice(6, 30), slice(20, -10))  # away from the borders, where contrast is left
    flat_error = np.abs(flat[inner] - true[inner])
    sloped_error = np.abs(sloped[inner] - true[inner])
    assert float(flat_error.mean()) > 0.1
    assert float(sloped_error.mean()) < 0.05 * float(flat_error.mean())
    # without a slope to find, it is the flat fit
    level, level_right = _pair(6.3)
    start = np.full((HEIGHT, WIDTH), 6.0, np.float32)
    inner = refine_disparity(level, level_right, start, 3, 7, vertical_slope=True)[5:-5, 12:-5]
    assert abs(float(np.median(inner)) - 6.3) < 0.01
    assert float(np.abs(inner - 6.3).max()) < 0.05
