from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.vo.stereo_depth import (
    MATCHERS,
    StereoDepthConfig,
    StereoDepthFusion,
    fuse_with_network,
)

HEIGHT, WIDTH, DISPARITY = 64, 192, 6


def _pair(disparity: int = DISPARITY, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Return a rectified pair of a fronto-parallel texture: ``right(u) = left(u + d)``."""
    rng = np.random.default_rng(seed)
    world = rng.integers(0, 256, (HEIGHT, WIDTH + disparity, 3), np.uint8)
    world = cv2.GaussianBlur(world, (3, 3), 0)  # matchable at sub-pixel, like a real image
    left = np.ascontiguousarray(world[:, :WIDTH])
    right = np.ascontiguousarray(world[:, disparity : WIDTH + disparity])
    return left, right


@pytest.mark.parametrize("matcher", MATCHERS)
def test_measure_recovers_the_disparity_up_to_the_left_border(matcher):
    left, right = _pair()
    config = StereoDepthConfig(matcher=matcher)
    measured = StereoDepthFusion(max_disparity_px=40, config=config).measure(left, right)
    valid = np.isfinite(measured)
    assert valid.mean() > 0.8
    np.testing.assert_allclose(np.median(measured[valid]), DISPARITY, atol=0.25)
    # without the left padding a matcher leaves its whole search range (48 px here) unmatched
    assert valid[:, 12:48].mean() > 0.8


@pytest.mark.parametrize("matcher", MATCHERS)
def test_two_threads_matching_on_one_fusion_get_what_each_gets_alone(matcher):
    """The odometer matches in the thread that begins a frame and in the one that redoes it."""
    fusion = StereoDepthFusion(max_disparity_px=40, config=StereoDepthConfig(matcher=matcher))
    pairs = [_pair(disparity, seed) for seed, disparity in enumerate((3, 9, 5, 12))]
    alone = [fusion.measure(*pair) for pair in pairs]
    with ThreadPoolExecutor(2) as pool:
        at_once = list(pool.map(lambda i: fusion.measure(*pairs[i % 4]), range(200)))
    for i, measured in enumerate(at_once):
        np.testing.assert_array_equal(measured, alone[i % 4])


def test_unmeasured_pixels_take_the_network_shape_at_the_nearby_scale():
    measured = np.full((HEIGHT, WIDTH), np.nan, np.float32)
    measured[:, :96] = DISPARITY
    network = np.full((HEIGHT, WIDTH), DISPARITY / 2.0, np.float32)  # half the true scale
    network[:, 150:] *= 1.5  # a step far from any measurement
    fused = fuse_with_network(measured, network, 31, match_noise_px=0.5, prior_noise=0.15)
    np.testing.assert_allclose(fused[:, :96], DISPARITY, rtol=1e-5)
    np.testing.assert_allclose(fused[:, 96:111], DISPARITY, rtol=1e-5)  # within 15 px
    np.testing.assert_array_equal(fused[:, 112:], network[:, 112:])  # none in the box


def test_a_match_and_the_scaled_network_are_averaged_by_their_inverse_variances():
    """A far match (small disparity) leans on the scaled network, a near one keeps itself."""
    measured = np.full((HEIGHT, WIDTH), np.nan, np.float32)
    measured[:, :96] = 1.0  # a far plane: 1 px
    measured[:, 96:] = 10.0  # a near one
    measured[32, 40], measured[32, 150] = 3.0, 13.0  # one stray match on each
    network = np.where(np.arange(WIDTH) < 96, 2.0, 20.0).astype(np.float32)[None].repeat(HEIGHT, 0)
    fused = fuse_with_network(measured, network, 5, match_noise_px=0.5, prior_noise=0.15)
    for column, stray, plane in ((40, 3.0, 1.0), (150, 13.0, 10.0)):
        net = network[32, column]  # the 5x5 box: 24 matches on the plane and the stray
        prior = net * np.exp((24 * np.log(plane / net) + np.log(stray / net)) / 25)
        share = (0.15 * prior) ** 2 / ((0.15 * prior) ** 2 + 0.25)
        np.testing.assert_allclose(fused[32, column], prior + share * (stray - prior), rtol=1e-5)
    assert abs(fused[32, 40] - 1.0) < 0.2 * abs(3.0 - 1.0)  # the far stray falls to its plane
    assert abs(fused[32, 150] - 13.0) < 0.3 * abs(13.0 - 10.0)  # the near one stays near itself
    kept = fuse_with_network(measured, network, 5, match_noise_px=0.5, prior_noise=0.0)
    np.testing.assert_array_equal(kept, measured)


def test_nothing_measured_leaves_the_network_unchanged():
    flat = np.full((HEIGHT, WIDTH, 3), 90, np.uint8)
    network = np.linspace(1.0, 9.0, HEIGHT * WIDTH, dtype=np.float32).reshape(HEIGHT, WIDTH)
    fused, measured = StereoDepthFusion(40).fuse(flat, flat, network)
    assert measured.shape == (HEIGHT, WIDTH) and not measured.any()
    np.testing.assert_array_equal(fused, network)


@pytest.fixture(scope="module")
def rendered_frame(tmp_path_factory):
    """Render a ``sganvo-synth`` frame: the frame, its true depth and ``fx * baseline``."""
    root = tmp_path_factory.mktemp("drive")
    synthesize(root, "00", 1, (416, 128), seed=3)
    sequence = KittiSequence(root, "00")
    frame, truth = sequence.frame(0), sequence.depth(0)
    return frame, truth, frame.intrinsics[0, 0] * frame.baseline


def _abs_rel(disparity, truth, fx_b, where=None):
    mask = (truth > 1e-3) & (truth < 80) & (True if where is None else where)
    depth = np.clip(fx_b / disparity[mask], 1e-3, 80)
    return float(np.mean(np.abs(depth - truth[mask]) / truth[mask]))


def test_semi_global_fusion_brings_a_rendered_drive_close_to_the_true_depth(rendered_frame):
    """A flat prior fused with the dense matcher lands near depth_2 over the whole image."""
    frame, truth, fx_b = rendered_frame
    prior = np.full(truth.shape, fx_b / 15.0, np.float32)  # "everything is 15 m away"
    config = StereoDepthConfig(matcher="semi-global")
    fused, _ = StereoDepthFusion(125, config).fuse(frame.left, frame.right, prior)
    assert _abs_rel(prior, truth, fx_b) > 0.4
    assert _abs_rel(fused, truth, fx_b) < 0.2


def test_block_matching_measures_fewer_pixels_but_surer_ones(rendered_frame):
    """What the motion refinement aligns under on KITTI's rig: the measured pixels alone."""
    frame, truth, fx_b = rendered_frame
    prior = np.full(truth.shape, fx_b / 15.0, np.float32)
    config = StereoDepthConfig(matcher="block")
    block, block_measured = StereoDepthFusion(125, config).fuse(frame.left, frame.right, prior)
    config = StereoDepthConfig(matcher="semi-global")
    dense, dense_measured = StereoDepthFusion(125, config).fuse(frame.left, frame.right, prior)
    assert 0.2 < block_measured.mean() < dense_measured.mean()
    block_error = _abs_rel(block, truth, fx_b, block_measured)
    assert block_error < 0.1
    assert block_error < _abs_rel(dense, truth, fx_b, dense_measured)


@pytest.mark.parametrize(
    ("settings", "words"),
    [
        ({"block_size": 4}, "block_size must be an odd"),
        ({"matcher": "block", "block_size": 3}, "block_size must be >= 5"),
        ({"matcher": "census"}, "matcher must be one of"),
        ({"fill_window": 0}, "fill_window must be an odd"),
        ({"uniqueness_ratio": 101}, "uniqueness_ratio"),
        ({"min_disparity_px": 0.0}, "min_disparity_px"),
        ({"match_noise_px": 0.0}, "match_noise_px"),
        ({"prior_noise": -0.1}, "prior_noise"),
    ],
)
def test_bad_settings_name_themselves(settings, words):
    with pytest.raises(ValueError, match=words):
        StereoDepthConfig(**settings)


def test_a_network_map_of_another_size_is_refused():
    left, right = _pair()
    with pytest.raises(ValueError, match="differ in size"):
        StereoDepthFusion(40).fuse(left, right, np.ones((HEIGHT, WIDTH - 1), np.float32))
