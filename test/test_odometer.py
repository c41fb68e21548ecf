import math
from dataclasses import replace

import cv2
import numpy as np
import pytest
import torch
from vo_testkit import (
    BASELINE,
    INTRINSICS,
    PERIOD_NS,
    START_NS,
    TINY_CONFIG,
    make_checkpoint,
    poison_model,
    synthetic_drive,
    texture_frames,
    tiny_model,
)

from sganvo_ros.data import open_stereo_source
from sganvo_ros.data.camera_rig import make_rig
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.vo.covariance import CALIBRATED_STEREO_NOISE, compose_covariance
from sganvo_ros.vo.network_input import cropped
from sganvo_ros.vo.odometer import (
    LOST_VARIANCE,
    FrameFailure,
    Odometer,
    OdometerConfig,
    OdometerInputError,
    stereo_residual,
)

FRAMES = texture_frames(10)


def _run(odometer, frames=FRAMES, start=0):
    return [
        odometer.step(left, right, INTRINSICS, START_NS + (start + i) * PERIOD_NS, BASELINE)
        for i, (left, right) in enumerate(frames)
    ]


def _network_input(odometer, image):
    """Return the network-size tensor the odometer feeds, through its own (only) fit."""
    return odometer._to_tensor(odometer._fit(image).image(image))


def test_first_frame_is_the_origin_and_poses_chain():
    estimates = _run(Odometer(tiny_model()))
    assert np.array_equal(estimates[0].t_odom_cam, np.eye(4))
    assert estimates[0].dt_s is None and estimates[1].dt_s == pytest.approx(0.1)
    for previous, current in zip(estimates, estimates[1:], strict=False):
        np.testing.assert_allclose(
            current.t_odom_cam, previous.t_odom_cam @ current.t_prev_cur, atol=1e-12
        )
    assert [e.index for e in estimates] == list(range(len(FRAMES)))
    depth = estimates[-1].depth
    assert depth.shape == (TINY_CONFIG.height, TINY_CONFIG.width) and depth.dtype == np.float32
    assert np.all(np.isfinite(depth)) and np.all(depth > 0)


def test_intrinsics_follow_the_fit_to_the_network_size():
    height, width = FRAMES[0][0].shape[:2]
    stretched = _run(Odometer(tiny_model(), OdometerConfig(input_fit="stretch")), FRAMES[:1])[0]
    sx, sy = TINY_CONFIG.width / width, TINY_CONFIG.height / height
    expected = INTRINSICS * np.array([[sx, sx, sx], [1, sy, sy], [1, 1, 1]])
    expected[:2, 2] += (np.array([sx, sy]) - 1) / 2  # the principal point moves as a pixel centre
    np.testing.assert_allclose(stretched.intrinsics, expected, rtol=1e-6)
    assert stretched.input_crop == (0, 0, width, height)
    # the default crops the band of the network's aspect (96x32 = 3:1 of 160x48) first
    estimate = _run(Odometer(tiny_model()), FRAMES[:1])[0]
    x0, y0, crop_width, crop_height = estimate.input_crop
    assert (crop_width, crop_height) == (144, 48) and (x0, y0) == (8, 0)
    scale = TINY_CONFIG.width / crop_width
    shifted = INTRINSICS - np.array([[0, 0, x0], [0, 0, y0], [0, 0, 0]])
    expected = shifted * [[scale] * 3, [1, scale, scale], [1, 1, 1]]
    expected[:2, 2] += (scale - 1) / 2
    np.testing.assert_allclose(estimate.intrinsics, expected, rtol=1e-6)
    tensor = _network_input(Odometer(tiny_model()), FRAMES[0][0])
    assert tuple(tensor.shape) == (1, 3, TINY_CONFIG.height, TINY_CONFIG.width)
    assert 0.0 <= float(tensor.min()) and float(tensor.max()) <= 1.0


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """Ten frames of the synthetic drive (sganvo-synth), read back as the node would."""
    root = synthetic_drive(tmp_path_factory.mktemp("drive"), 10)
    return list(open_stereo_source(root, "00"))


def test_window_reset_keeps_the_motion_across_the_boundary(drive):
    """Resets every N = 3 frames zero the memory, yet the step across keeps both frames."""
    model = tiny_model()
    # the raw network motion (no photometric refinement), to compare with the model's own step
    odometer = Odometer(
        model, OdometerConfig(reset_every=-1, refine_iterations=0, network_precision="float32")
    )
    estimates = [
        odometer.step(f.left, f.right, f.intrinsics, f.stamp_ns, f.baseline) for f in drive
    ]
    assert [e.hidden_reset for e in estimates] == [i > 0 and i % 3 == 0 for i in range(10)]
    k_net = torch.as_tensor(estimates[0].intrinsics, dtype=torch.float32)[None]
    baseline = torch.tensor([drive[0].baseline], dtype=torch.float32)
    for k in (3, 6, 9):
        # the reference: zero memory, but I_{k-1} as the previous frame
        state = model.initial_state(1)
        state.previous_image = _network_input(odometer, drive[k - 1].left)
        current = _network_input(odometer, drive[k].left)
        with torch.inference_mode():
            out, _ = model.step(current, state, k_net, baseline)
        np.testing.assert_allclose(
            estimates[k].t_prev_cur, out.t_prev_cur[0].double().numpy(), atol=1e-6
        )
        # a full reset would make this step the identity: the motion was not dropped
        assert np.linalg.norm(estimates[k].t_prev_cur[:3, 3]) > 1e-6
        # and the trajectory continues from where it was, it does not restart
        np.testing.assert_allclose(
            estimates[k].t_odom_cam,
            estimates[k - 1].t_odom_cam @ estimates[k].t_prev_cur,
            atol=1e-12,
        )
        assert not np.allclose(estimates[k].t_odom_cam, np.eye(4))


def test_never_policy_keeps_the_memory():
    windowed = _run(Odometer(tiny_model(), OdometerConfig(reset_every=-1)))
    never = _run(Odometer(tiny_model(), OdometerConfig(reset_every=0)))
    assert not any(e.hidden_reset for e in never)
    for k in (0, 1, 2):
        np.testing.assert_array_equal(windowed[k].t_prev_cur, never[k].t_prev_cur)
    # the memory is the network's: its own motion tells (the refinement may agree again)
    assert not np.array_equal(windowed[3].network_t_prev_cur, never[3].network_t_prev_cur)
    every_two = _run(Odometer(tiny_model(), OdometerConfig(reset_every=2)))
    assert [e.hidden_reset for e in every_two][:5] == [False, False, True, False, True]


def test_reset_starts_a_new_trajectory():
    odometer = Odometer(tiny_model())
    first = _run(odometer, FRAMES[:4])
    odometer.reset()
    again = _run(odometer, FRAMES[:4])  # the same stamps again are fine after reset()
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.t_odom_cam, b.t_odom_cam)
        np.testing.assert_array_equal(a.pose_covariance, b.pose_covariance)
    assert again[0].index == 0


def test_stereo_residual_inflates_the_fixed_covariance():
    """Without the refinement a step has the fixed fallback, inflated by the stereo residual."""
    config = OdometerConfig(
        stereo_residual_reference=0.01, stereo_depth=False, refine_iterations=0
    )
    odometer = Odometer(tiny_model(), config)
    left, right = FRAMES[0]
    odometer.step(left, right, INTRINSICS, START_NS, BASELINE)
    estimate = odometer.step(*FRAMES[1], INTRINSICS, START_NS + PERIOD_NS, BASELINE)
    factor = max(1.0, estimate.stereo_residual / config.stereo_residual_reference)
    assert 0.0 < estimate.stereo_residual < 1.0 and factor > 1.0
    expected = np.diag([(0.05 * factor) ** 2] * 3 + [(0.005 * factor) ** 2] * 3)
    np.testing.assert_allclose(estimate.step_covariance, expected)
    assert estimate.covariance_source == "fixed"

    mono = Odometer(tiny_model(), config)
    mono.step(left, None, INTRINSICS, START_NS, BASELINE)
    without_right = mono.step(FRAMES[1][0], None, INTRINSICS, START_NS + PERIOD_NS, BASELINE)
    assert without_right.stereo_residual is None
    np.testing.assert_allclose(np.diag(without_right.step_covariance)[:3], 0.05**2)
    # without stereo depth fusion the right image does not change the motion
    np.testing.assert_array_equal(without_right.t_prev_cur, estimate.t_prev_cur)


def test_stereo_depth_fusion_uses_the_right_image_only_when_on():
    fused = _run(Odometer(tiny_model()), FRAMES[:3])
    network = _run(Odometer(tiny_model(), OdometerConfig(stereo_depth=False)), FRAMES[:3])
    mono = _run(Odometer(tiny_model()), [(left, None) for left, _ in FRAMES[:3]])
    assert all(0.0 < e.stereo_measured <= 1.0 for e in fused)
    assert all(e.stereo_measured is None for e in network + mono)
    assert not np.allclose(fused[-1].depth, network[-1].depth)
    np.testing.assert_array_equal(mono[-1].depth, network[-1].depth)
    assert np.all(np.isfinite(fused[-1].depth)) and np.all(fused[-1].depth > 0)


@pytest.mark.parametrize(
    ("matcher", "baseline", "used"),
    [
        ("semi-global", BASELINE, "semi-global"),
        ("block", BASELINE, "block"),
        ("auto", 0.12, "semi-global"),  # a narrow pair: small disparities
        ("auto", 20.0, "block"),  # a wide one
    ],
)
def test_the_stereo_matcher_is_the_configured_one(matcher, baseline, used):
    odometer = Odometer(tiny_model(), OdometerConfig(stereo_matcher=matcher))
    left, right = FRAMES[0]
    odometer.step(left, right, INTRINSICS, START_NS, baseline)
    assert odometer.stereo_fusion.config.matcher == used  # the tiny rig: fx 80 px at 96x32


def test_the_stereo_matcher_is_checked():
    with pytest.raises(ValueError, match="matcher must be one of"):
        OdometerConfig(stereo_matcher="census")


def test_stereo_depth_fusion_brings_the_depth_to_the_rendered_truth(tmp_path):
    """An untrained network's depth is far off; fused with stereo it is close to depth_2."""
    root = synthetic_drive(tmp_path, 2)
    sequence = KittiSequence(root, "00")
    frame, truth = sequence.frame(0), sequence.depth(0)

    def abs_rel(config):
        odometer = Odometer(tiny_model(), config)
        estimate = odometer.step(frame.left, frame.right, frame.intrinsics, 1, frame.baseline)
        seen = cropped(truth, estimate.input_crop)
        size = (seen.shape[1], seen.shape[0])
        depth = cv2.resize(estimate.depth, size, interpolation=cv2.INTER_LINEAR)
        mask = (seen > 1e-3) & (seen < 80)
        depth = np.clip(depth[mask], 1e-3, 80)
        return float(np.mean(np.abs(depth - seen[mask]) / seen[mask]))

    # the dense matcher: block matching measures a third of the pixels, and an untrained
    # network's shape fills the rest (the motion aligns under the measured ones alone); the
    # matches are kept as measured, since the default averages them with a trained network
    # whose scaled depth errs by about 15 %, and this one errs far more
    dense = OdometerConfig(stereo_depth=True, stereo_matcher="semi-global", stereo_prior_noise=0.0)
    assert abs_rel(dense) < 0.5 * abs_rel(OdometerConfig(stereo_depth=False))


@pytest.fixture(scope="module")
def road_frames(tmp_path_factory) -> list:
    """Four frames of a D435-like rig 0.3 m over a rendered road."""
    root = tmp_path_factory.mktemp("road")
    synthesize(root, "00", 4, seed=71, profile="random", rig=make_rig("realsense_d435"))
    return list(KittiSequence(root, "00").frames())


def _step_frames(config: OdometerConfig, frames: list) -> list:
    odometer = Odometer(tiny_model(), config)
    return [odometer.step(f.left, f.right, f.intrinsics, f.stamp_ns, f.baseline) for f in frames]


def test_the_ground_floor_brings_the_depth_image_nearer_and_leaves_the_motion(road_frames):
    """The floor moves untrusted pixels nearer.

    Only the depth image changes: the alignment runs under the (semi-global) matches as
    measured.
    """
    same = OdometerConfig(alignment_matcher="same")
    floored = _step_frames(replace(same, ground_floor_alignment=False), road_frames)
    unfloored = _step_frames(replace(same, ground_floor=False), road_frames)
    for on, off in zip(floored, unfloored, strict=True):
        np.testing.assert_array_equal(on.t_odom_cam, off.t_odom_cam)
        assert np.all(on.depth <= off.depth * (1 + 1e-6))  # held before the ground, never beyond
        nearer = on.depth < 0.99 * off.depth
        assert 0.05 < nearer.mean() < 0.9
        assert not nearer[: on.depth.shape[0] // 2].any()  # nothing above the horizon row


def test_the_ground_floor_under_the_alignment_changes_the_motion_not_the_depth(road_frames):
    """Semi-global matches under the alignment are held at the floor (the default) or not."""
    same = OdometerConfig(alignment_matcher="same")
    under = _step_frames(same, road_frames)
    beside = _step_frames(replace(same, ground_floor_alignment=False), road_frames)
    for on, off in zip(under, beside, strict=True):
        np.testing.assert_array_equal(on.depth, off.depth)
    assert not np.allclose(under[-1].t_odom_cam, beside[-1].t_odom_cam, atol=1e-6)
    with pytest.raises(ValueError, match="ground_floor_alignment must be true or false"):
        OdometerConfig(ground_floor_alignment="yes")


def test_a_wider_alignment_view_aligns_under_its_matches_as_measured(road_frames):
    """The ground is fitted on the network's view: ``align_width`` leaves the matches be."""
    configs = [OdometerConfig(align_width=832, ground_floor_alignment=on) for on in (True, False)]
    floored, measured = (_step_frames(config, road_frames) for config in configs)
    for on, off in zip(floored, measured, strict=True):
        np.testing.assert_array_equal(on.t_odom_cam, off.t_odom_cam)


def test_block_matches_are_aligned_under_as_measured(tmp_path):
    """The floor under the alignment holds semi-global matches: a wide pair's block ones stay."""
    synthesize(tmp_path, "00", 4, seed=72)
    frames = list(KittiSequence(tmp_path, "00").frames())
    held, measured = (
        _step_frames(OdometerConfig(stereo_matcher="block", ground_floor_alignment=on), frames)
        for on in (True, False)
    )
    for on, off in zip(held, measured, strict=True):
        np.testing.assert_array_equal(on.t_odom_cam, off.t_odom_cam)


def test_a_matcher_of_its_own_for_the_alignment_changes_the_motion_not_the_depth(road_frames):
    """``alignment_matcher``: on a narrow pair, block matches to align under by default.

    Semi-global matching's stay the depth image's.
    """
    odometer = Odometer(tiny_model(), OdometerConfig())
    own = [
        odometer.step(f.left, f.right, f.intrinsics, f.stamp_ns, f.baseline) for f in road_frames
    ]
    assert odometer.stereo_pair == "narrow"
    assert odometer.stereo_fusion.config.matcher == "semi-global"
    assert odometer.alignment_fusion.config.matcher == "block"
    shared = _step_frames(OdometerConfig(alignment_matcher="same"), road_frames)
    for on, off in zip(own, shared, strict=True):
        np.testing.assert_array_equal(on.depth, off.depth)
    assert not np.allclose(own[-1].t_odom_cam, shared[-1].t_odom_cam, atol=1e-6)
    same = Odometer(tiny_model(), OdometerConfig(alignment_matcher="semi-global"))
    for f in road_frames[:2]:
        same.step(f.left, f.right, f.intrinsics, f.stamp_ns, f.baseline)
    assert same.alignment_fusion is None  # the depth image's matcher already: no second one
    with pytest.raises(ValueError, match="alignment_matcher"):
        OdometerConfig(alignment_matcher="sgbm")


def test_the_ground_floor_texture_is_checked():
    with pytest.raises(ValueError, match="ground_floor_texture must be"):
        OdometerConfig(ground_floor_texture=-1.0)


def test_pose_covariance_composes_the_step_covariances_along_the_chain():
    """Frame to frame; with keyframes it composes from the keyframe's (test_keyframe.py)."""
    frame_to_frame = OdometerConfig(keyframe_max_flow_px=0.0)
    estimates = _run(Odometer(tiny_model(), frame_to_frame), [(left, None) for left, _ in FRAMES])
    assert not estimates[0].pose_covariance.any() and estimates[0].covariance_source == "first"
    expected, pose = np.zeros((6, 6)), np.eye(4)
    for estimate in estimates[1:]:
        expected = compose_covariance(
            expected, pose, estimate.step_covariance, estimate.t_prev_cur
        )
        pose = pose @ estimate.t_prev_cur
        np.testing.assert_allclose(estimate.pose_covariance, expected, rtol=1e-12)
    traces = [np.trace(e.pose_covariance) for e in estimates]
    assert np.all(np.diff(traces) > 0)  # drift only grows


def test_a_refined_step_carries_the_alignments_covariance_scaled_as_configured():
    """Kappa times the photometric term plus sigma_d^2 and sigma_c^2 times the depth's.

    The decorrelation's share of each axis's variance is added on the diagonal. Aligned
    forward only and frame to frame: both ways, or between two frames of one keyframe, the
    terms are two alignments' (``test_two_way.py``, ``test_keyframe.py``).
    """
    config = OdometerConfig(
        alignment_directions="forward",
        keyframe_max_flow_px=0.0,
        covariance_scale=30.0,
        covariance_disparity_stddev_px=0.7,
        covariance_disparity_offset_px=0.3,
        covariance_decorrelation=0.2,
    )
    scaled = _run(Odometer(tiny_model(), config), FRAMES[:5])
    aligned = [i for i, e in enumerate(scaled) if e.covariance_source == "alignment"]
    assert len(aligned) >= 3, [e.covariance_source for e in scaled]
    for i in aligned:
        photometric, depth, offset = scaled[i].step_covariance_terms
        combined = 30.0 * photometric + 0.7**2 * depth + 0.3**2 * offset
        expected = combined + 0.2 * np.diag(np.diag(combined))
        np.testing.assert_allclose(scaled[i].step_covariance, expected, rtol=1e-9)
        assert np.all(np.linalg.eigvalsh(scaled[i].step_covariance) > 0)
        assert np.trace(depth) > 0  # a moving camera: its depth's noise moves the motion
        # one offset shared by every pixel moves the motion along one direction only
        tolerance = 1e-9 * np.trace(offset)
        assert tolerance > 0 and np.linalg.matrix_rank(offset, tol=tolerance) == 1
    first, second = (scaled[i].step_covariance for i in aligned[:2])
    assert not np.allclose(first, second, rtol=1e-3)  # it depends on the images
    assert all(
        e.step_covariance_terms is None for e in scaled if e.covariance_source != "alignment"
    )


def test_the_covariance_takes_the_noise_of_the_alignments_matcher_on_the_rigs_pair():
    """Block matches err otherwise on a narrow pair than on KITTI's wide one: a calibration each.

    ``alignment_matcher: same`` on a narrow pair aligns under semi-global matches: theirs.
    """
    assert CALIBRATED_STEREO_NOISE["block", "narrow"] != CALIBRATED_STEREO_NOISE["block", "wide"]
    default = OdometerConfig()
    assert default.stereo_noise(130.0, 1.0) == CALIBRATED_STEREO_NOISE["block", "wide"]
    assert default.stereo_noise(30.0, 1.0) == CALIBRATED_STEREO_NOISE["block", "narrow"]
    # a camera narrower than the network: its enlarged image is aligned under the depth's
    assert default.stereo_noise(30.0, 1.3) == CALIBRATED_STEREO_NOISE["semi-global", "narrow"]
    block = OdometerConfig(alignment_matcher="block")
    assert block.stereo_noise(30.0, 1.3) == CALIBRATED_STEREO_NOISE["block", "narrow"]
    same = OdometerConfig(alignment_matcher="same")
    assert same.stereo_noise(30.0, 1.0) == CALIBRATED_STEREO_NOISE["semi-global", "narrow"]
    assert same.stereo_noise(130.0, 1.0) == CALIBRATED_STEREO_NOISE["block", "wide"]
    chosen = OdometerConfig(covariance_disparity_offset_px=0.01).stereo_noise(30.0, 1.0)
    assert chosen.offset_px == 0.01
    assert chosen.stddev_px == CALIBRATED_STEREO_NOISE["block", "narrow"].stddev_px


def test_the_disparity_slope_is_fitted_on_a_narrow_pair_by_default():
    """``auto`` fits the slope where the floor fills the band (a robot camera), not on KITTI's."""
    default = OdometerConfig()
    assert default.stereo(30.0).subpixel_slope and not default.stereo(130.0).subpixel_slope
    assert default.alignment_stereo(30.0, 1.0).subpixel_slope  # the block matches too
    assert OdometerConfig(stereo_subpixel_slope="always").stereo(130.0).subpixel_slope
    assert not OdometerConfig(stereo_subpixel_slope="never").stereo(30.0).subpixel_slope
    with pytest.raises(ValueError, match="stereo_subpixel_slope must be one of"):
        OdometerConfig(stereo_subpixel_slope=True)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"left": np.zeros((48, 160, 3), np.float32)}, "uint8"),
        ({"left": np.zeros((48, 160), np.uint8)}, r"\[H, W, 3\]"),
        ({"right": np.zeros((40, 160, 3), np.uint8)}, "differ in size"),
        ({"intrinsics": np.zeros((3, 3))}, "fx, fy > 0"),
        ({"intrinsics": np.full((3, 3), np.nan)}, "finite"),
        ({"baseline": -0.5}, "baseline"),
        ({"stamp_ns": START_NS}, "does not follow"),
    ],
)
def test_bad_inputs_raise_a_clear_error(change, words):
    odometer = Odometer(tiny_model())
    odometer.step(*FRAMES[0], INTRINSICS, START_NS, BASELINE)
    args = {
        "left": FRAMES[1][0],
        "right": FRAMES[1][1],
        "intrinsics": INTRINSICS,
        "stamp_ns": START_NS + PERIOD_NS,
        "baseline": BASELINE,
        **change,
    }
    with pytest.raises(OdometerInputError, match=words):
        odometer.step(**args)


def test_checkpoint_loading_gives_the_same_estimates(tmp_path):
    path = make_checkpoint(tmp_path / "tiny.pt")
    loaded = _run(Odometer.from_checkpoint(path), FRAMES[:4])
    direct = _run(Odometer(tiny_model()), FRAMES[:4])
    for a, b in zip(loaded, direct, strict=True):
        np.testing.assert_array_equal(a.t_odom_cam, b.t_odom_cam)


def test_config_round_trips_and_rejects_unknown_keys():
    config = OdometerConfig(reset_every=5, default_baseline=0.3)
    assert OdometerConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="unknown OdometerConfig keys: window"):
        OdometerConfig.from_dict({"window": 3})
    with pytest.raises(ValueError, match="reset_every"):
        OdometerConfig(reset_every=-2)


def test_stereo_residual_vanishes_for_the_true_disparity():
    smooth = torch.nn.functional.avg_pool2d(torch.rand(1, 3, 32, 104), 3, 1, 1)
    left, shift = smooth[..., :96], 5
    right = smooth[..., shift : 96 + shift]  # a point at left u is at u - 5 in the right view
    disparity = torch.full((1, 1, 32, 96), shift / 96)
    assert stereo_residual(left, right, disparity) < 1e-5
    assert stereo_residual(left, right, torch.zeros_like(disparity)) > 0.01
    assert stereo_residual(left, right, 2 * disparity) > 0.01


def test_a_non_finite_frame_fails_and_leaves_the_odometer_as_it_was():
    clean, poisoned = Odometer(tiny_model()), Odometer(tiny_model())
    poison_model(poisoned.model, on_call=3)
    expected = _run(clean, FRAMES[:3])
    assert all(
        np.array_equal(a.t_odom_cam, b.t_odom_cam)
        for a, b in zip(expected, _run(poisoned, FRAMES[:3]), strict=True)
    )
    with pytest.raises(FrameFailure, match="non-finite"):
        poisoned.step(*FRAMES[3], INTRINSICS, START_NS + 3 * PERIOD_NS, BASELINE)
    assert poisoned.failed_frames == 1 and poisoned.last_stamp_ns == START_NS + 2 * PERIOD_NS
    # The frame after the failure continues from the held pose, exactly as a clean odometer
    # that never saw the failed frame.
    clean_next = clean.step(*FRAMES[4], INTRINSICS, START_NS + 4 * PERIOD_NS, BASELINE)
    poisoned_next = poisoned.step(*FRAMES[4], INTRINSICS, START_NS + 4 * PERIOD_NS, BASELINE)
    np.testing.assert_array_equal(poisoned_next.t_odom_cam, clean_next.t_odom_cam)
    assert poisoned_next.index == clean_next.index == 3
    assert np.isfinite(poisoned_next.pose_covariance).all()


def test_nan_weights_never_give_a_pose():
    model = tiny_model()
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.fill_(float("nan"))
    odometer = Odometer(model)
    for i, (left, right) in enumerate(FRAMES[:3]):
        with pytest.raises(FrameFailure):
            odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, BASELINE)
    assert odometer.failed_frames == 3 and odometer.last_stamp_ns is None


def _brighter(image: np.ndarray, by: int = 120) -> np.ndarray:
    return np.clip(image.astype(np.int16) + by, 0, 255).astype(np.uint8)


def test_tracked_frames_are_never_lost(drive):
    texture = _run(Odometer(tiny_model()))
    mono = _run(Odometer(tiny_model(), OdometerConfig(refine_iterations=0)), FRAMES)
    odometer = Odometer(tiny_model())
    synthetic = [
        odometer.step(f.left, f.right, f.intrinsics, f.stamp_ns, f.baseline) for f in drive
    ]
    for estimate in texture + mono + synthetic:
        assert not estimate.tracking_lost, estimate.lost_reason
    assert texture[0].photometric_residual is None
    tracked = texture[1:] + mono[1:] + synthetic[1:]
    assert all(0 < e.photometric_residual < 0.15 for e in tracked)  # the limit is 0.2


def test_a_lost_frame_holds_the_pose_and_is_skipped():
    """Garbage at frame 3: flagged, pose held, and frame 4 goes on as if frame 3 never came."""
    noise = np.random.default_rng(1).integers(0, 256, FRAMES[0][0].shape, np.uint8)
    config = OdometerConfig(lost_stereo_residual=0.12)  # tracked: 0.08, a noise right: 0.16
    clean, lost = Odometer(tiny_model(), config), Odometer(tiny_model(), config)
    expected = _run(clean, FRAMES[:3])
    _run(lost, FRAMES[:3])
    estimate = lost.step(FRAMES[3][0], noise, INTRINSICS, START_NS + 3 * PERIOD_NS, BASELINE)
    assert estimate.tracking_lost
    assert estimate.lost_reason.startswith("stereo residual 0.1")
    assert "> lost_stereo_residual 0.12" in estimate.lost_reason
    np.testing.assert_array_equal(estimate.t_prev_cur, np.eye(4))
    np.testing.assert_array_equal(estimate.network_t_prev_cur, np.eye(4))
    np.testing.assert_array_equal(estimate.t_odom_cam, expected[-1].t_odom_cam)
    np.testing.assert_array_equal(estimate.pose_covariance, expected[-1].pose_covariance)
    assert estimate.covariance_source == "lost"
    np.testing.assert_array_equal(estimate.step_covariance, LOST_VARIANCE * np.eye(6))
    assert lost.last_stamp_ns == START_NS + 2 * PERIOD_NS
    clean_next = clean.step(*FRAMES[4], INTRINSICS, START_NS + 4 * PERIOD_NS, BASELINE)
    lost_next = lost.step(*FRAMES[4], INTRINSICS, START_NS + 4 * PERIOD_NS, BASELINE)
    assert not lost_next.tracking_lost
    np.testing.assert_array_equal(lost_next.t_odom_cam, clean_next.t_odom_cam)
    np.testing.assert_array_equal(lost_next.network_t_odom_cam, clean_next.network_t_odom_cam)


def test_a_brightness_jump_is_lost_by_its_photometric_residual():
    odometer = Odometer(tiny_model())  # the default limits
    _run(odometer, FRAMES[:2])
    jump = [_brighter(image) for image in FRAMES[2]]
    estimate = odometer.step(*jump, INTRINSICS, START_NS + 2 * PERIOD_NS, BASELINE)
    assert estimate.photometric_residual > 0.2
    assert estimate.lost_reason.startswith("photometric residual")
    assert "> lost_photometric_residual 0.2" in estimate.lost_reason
    # infinite limits turn the tests off (the refinement ran out of view here, too)
    limits = {"lost_photometric_residual": math.inf, "lost_cost_growth": math.inf}
    off = Odometer(tiny_model(), OdometerConfig(**limits))
    _run(off, FRAMES[:2])
    assert not off.step(*jump, INTRINSICS, START_NS + 2 * PERIOD_NS, BASELINE).tracking_lost


def test_a_diverged_refinement_is_lost(monkeypatch):
    """The refined cost grew past lost_cost_growth times the start's: no motion explains it."""
    from sganvo_ros.vo import odometer as odometer_module
    from sganvo_ros.vo.motion_refinement import RefinementResult

    refine = odometer_module.refine_motion
    growth = {"factor": 1.5}

    def diverging(*args, **kwargs):
        result = refine(*args, **kwargs)
        return RefinementResult(
            result.motion, False, result.start_cost, growth["factor"] * result.start_cost, 0.05
        )

    monkeypatch.setattr(odometer_module, "refine_motion", diverging)
    odometer = Odometer(tiny_model())
    estimates = _run(odometer, FRAMES[:2])
    assert not estimates[1].tracking_lost  # 1.5 x is within the default 2 x
    growth["factor"] = 3.0
    estimate = odometer.step(*FRAMES[2], INTRINSICS, START_NS + 2 * PERIOD_NS, BASELINE)
    assert estimate.lost_reason.startswith("refinement diverged: photometric cost")
    np.testing.assert_array_equal(estimate.t_odom_cam, estimates[1].t_odom_cam)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("lost_stereo_residual", 0.0),
        ("lost_photometric_residual", float("nan")),
        ("lost_cost_growth", 0.5),
        ("covariance_disparity_stddev_px", -0.5),
        ("covariance_disparity_offset_px", -2.0),
        ("covariance_disparity_offset_px", float("nan")),
        ("covariance_decorrelation", -0.1),
        ("covariance_decorrelation", float("inf")),
    ],
)
def test_lost_limits_and_covariance_factors_are_checked(name, value):
    with pytest.raises(ValueError, match=name):
        OdometerConfig(**{name: value})


def _recording_refinement(monkeypatch):
    """Record the depth and the guesses each refinement is given, and refine as before."""
    from sganvo_ros.vo import odometer as odometer_module

    refine = odometer_module.refine_motion
    calls = []

    def recording(previous, current, depth, start, k, config, guesses=(), still=None, **kwargs):
        calls.append(
            {"depth": depth.clone(), "start": start, "guesses": list(guesses), "still": still,
             "config": config}
        )  # fmt: skip
        return refine(previous, current, depth, start, k, config, guesses, still, **kwargs)

    monkeypatch.setattr(odometer_module, "refine_motion", recording)
    return calls


def test_the_refinement_also_starts_from_the_last_motion(monkeypatch):
    """Against the previous frame (against a keyframe, test_keyframe.py)."""
    calls = _recording_refinement(monkeypatch)
    frame_to_frame = OdometerConfig(keyframe_max_flow_px=0.0, alignment_directions="forward")
    estimates = _run(Odometer(tiny_model(), frame_to_frame), FRAMES[:4])
    _assert_starts_without_a_last_motion(calls[0])  # the second frame: no motion before it
    for call, before in zip(calls[1:], estimates[1:], strict=False):
        (guess,) = call["guesses"]
        np.testing.assert_allclose(guess.double().numpy(), before.t_prev_cur, atol=1e-6)
    calls.clear()
    _run(Odometer(tiny_model(), replace(frame_to_frame, try_last_motion=False)), FRAMES[:4])
    for call in calls:
        _assert_starts_without_a_last_motion(call)


def _assert_starts_without_a_last_motion(call: dict) -> None:
    """Standing still and the network's guess backwards (``test_shipped_model.py``: why)."""
    still, backwards = call["guesses"]
    np.testing.assert_array_equal(still.numpy(), np.eye(4))
    np.testing.assert_allclose(
        (backwards.double() @ call["start"].double()).numpy(), np.eye(4), atol=1e-6
    )


def test_the_refinement_aligns_under_the_measured_pixels_alone(monkeypatch):
    """Under the matches as measured, whatever the depth image averages them with."""
    calls = _recording_refinement(monkeypatch)
    # one alignment a frame, under the depth image's matcher, which keeps them as measured
    forward = OdometerConfig(
        alignment_directions="forward", alignment_matcher="same", stereo_prior_noise=0.0
    )
    estimates = _run(Odometer(tiny_model(), forward), FRAMES[:3])
    aligned_under = [call["depth"] for call in calls]
    for depth, estimate in zip(aligned_under, estimates[1:], strict=True):
        depth = depth[0, 0].numpy()
        left_out = ~np.isfinite(depth)
        assert left_out.mean() == pytest.approx(1.0 - estimate.stereo_measured, abs=1e-6)
        np.testing.assert_allclose(depth[~left_out], estimate.depth[~left_out], rtol=1e-6)
        assert np.all(np.isfinite(estimate.depth))  # the returned depth is the fused one
    calls.clear()
    averaged = _run(Odometer(tiny_model(), replace(forward, stereo_prior_noise=0.15)), FRAMES[:3])
    for call, depth in zip(calls, aligned_under, strict=True):
        torch.testing.assert_close(call["depth"], depth, rtol=0, atol=0)
    assert any(
        not np.allclose(a.depth, b.depth) for a, b in zip(averaged, estimates, strict=True)
    )
    calls.clear()
    _run(Odometer(tiny_model(), OdometerConfig(refine_on_measured=False)), FRAMES[:3])
    assert all(bool(torch.isfinite(call["depth"]).all()) for call in calls)


def test_too_few_measured_pixels_align_under_the_fused_depth(monkeypatch):
    from sganvo_ros.vo import odometer as odometer_module

    calls = _recording_refinement(monkeypatch)
    monkeypatch.setattr(odometer_module, "MIN_ALIGNMENT_MEASURED", 1.01)
    _run(Odometer(tiny_model()), FRAMES[:3])
    assert all(bool(torch.isfinite(call["depth"]).all()) for call in calls)


def test_a_wider_alignment_matches_and_aligns_at_the_cameras_width(monkeypatch):
    calls = _recording_refinement(monkeypatch)
    wide = _run(Odometer(tiny_model(), OdometerConfig(align_width=144)), FRAMES[:3])
    depth = calls[-1]["depth"]
    assert tuple(depth.shape[-2:]) == (48, 144)  # the 144x48 crop of the 160x48 input
    assert 0 < (~torch.isfinite(depth)).float().mean() < 1  # the unmeasured ones left out
    for estimate in wide:
        assert estimate.depth.shape == (TINY_CONFIG.height, TINY_CONFIG.width)
        assert np.all(np.isfinite(estimate.depth)) and 0 < estimate.stereo_measured <= 1
    assert np.all(np.isfinite(wide[-1].t_odom_cam))
    calls.clear()
    _run(Odometer(tiny_model(), OdometerConfig(align_width=144, stereo_depth=False)), FRAMES[:3])
    assert all(bool(torch.isfinite(call["depth"]).all()) for call in calls)  # the network's
    with pytest.raises(ValueError, match="align_width"):
        OdometerConfig(align_width=-1)


def test_auto_depth_noise_weights_a_narrow_pair_and_leaves_a_wide_one_alone(monkeypatch):
    """-1 (the default) follows the rig as ``stereo_matcher: auto`` does; set values stand."""
    auto = OdometerConfig()
    assert auto.depth_noise_px(130.0) == 0.0  # KITTI's rig at the network size
    assert auto.depth_noise_px(30.0) == 0.05  # a ZED's
    assert OdometerConfig(refine_depth_noise_px=0.2).depth_noise_px(130.0) == 0.2
    with pytest.raises(ValueError, match="refine_depth_noise_px"):
        OdometerConfig(refine_depth_noise_px=-0.5)
    calls = _recording_refinement(monkeypatch)
    for baseline in (4.0, 0.1):  # fx * b far above and far below 60 px m at the network size
        odometer = Odometer(tiny_model(), OdometerConfig(alignment_directions="forward"))
        for i, (left, right) in enumerate(FRAMES[:2]):
            odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, baseline)
    assert [call["config"].depth_noise_px for call in calls] == [0.0, 0.05]
