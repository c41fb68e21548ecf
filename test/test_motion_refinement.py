"""Photometric motion refinement on a synthetic drive with its ground-truth depth."""

import math

import numpy as np
import pytest
import torch

from sganvo_ros.data import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.evaluate.consistency import motion_error
from sganvo_ros.geometry import invert_pose, mat_to_pose_vec, pose_vec_to_mat
from sganvo_ros.vo import motion_refinement
from sganvo_ros.vo.covariance import alignment_covariance
from sganvo_ros.vo.motion_refinement import RefinementConfig, photometric_error, refine_motion


def _rendered_pairs(root, frames: int, seed: int, positions) -> list[tuple]:
    """Frame pairs of a rendered drive: previous, current, both true depths, K, true motion."""
    synthesize(root, "00", frames, (416, 128), seed=seed)
    seq = KittiSequence(root, "00")

    def image(frame):
        return torch.from_numpy(frame.left).permute(2, 0, 1)[None].float() / 255

    def depth(i):
        out = torch.from_numpy(seq.depth(i))[None, None].float()
        out[out <= 0] = 1e3  # sky: beyond the refinement's depth limit
        return out

    out = []
    for i in positions:
        a, b = seq.frame(i - 1), seq.frame(i)
        motion = torch.from_numpy(np.linalg.inv(a.gt_pose) @ b.gt_pose).float()
        out.append(
            (image(a), image(b), depth(i), depth(i - 1), torch.from_numpy(a.intrinsics).float(),
             motion)
        )  # fmt: skip
    return out


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    """Consecutive frames as tensors, the current frame's true depth, K and true motion."""
    rendered = _rendered_pairs(tmp_path_factory.mktemp("drive"), 12, 5, (3, 7, 10))
    return [(a, b, depth, k, truth) for a, b, depth, _, k, truth in rendered]


def _error(estimate, truth):
    vec = mat_to_pose_vec(invert_pose(truth.double()) @ estimate.double())
    return float(vec[:3].norm()), float(vec[3:].norm())


def test_recovers_the_true_motion_from_a_perturbed_start(pairs):
    generator = torch.Generator().manual_seed(0)
    for previous, current, depth, k, truth in pairs:
        noise = torch.cat([torch.randn(3, generator=generator) * 0.15,
                           torch.randn(3, generator=generator) * 0.02])  # fmt: skip
        start = pose_vec_to_mat(noise) @ truth
        result = refine_motion(previous, current, depth, start, k, RefinementConfig())
        refined = result.motion
        assert result.kept and result.end_cost < result.start_cost
        start_t, start_r = _error(start, truth)
        end_t, end_r = _error(refined, truth)
        assert end_t < 0.05 and end_t < start_t / 3
        assert end_r < 2e-3 and end_r < start_r / 5


def _step_widths(monkeypatch) -> list[int]:
    """Return a list that gathers the image width of every Gauss-Newton step from now on."""
    widths = []
    original = motion_refinement._gauss_newton_step

    def counting(source, *args):
        widths.append(source.shape[-1])
        return original(source, *args)

    monkeypatch.setattr(motion_refinement, "_gauss_newton_step", counting)
    return widths


def test_a_couple_of_full_size_steps_after_the_coarse_levels_recover_the_motion(
    pairs, monkeypatch
):
    """``full_size_iterations`` caps the full-size level only, and two steps there suffice."""
    widths = _step_widths(monkeypatch)
    generator = torch.Generator().manual_seed(1)
    config = RefinementConfig(full_size_iterations=2)
    for previous, current, depth, k, truth in pairs:
        noise = torch.cat([torch.randn(3, generator=generator) * 0.15,
                           torch.randn(3, generator=generator) * 0.02])  # fmt: skip
        start = pose_vec_to_mat(noise) @ truth
        widths.clear()
        result = refine_motion(previous, current, depth, start, k, config)
        full = previous.shape[-1]
        assert widths.count(full) == 2 and widths.count(full // 2) > 2
        end_t, end_r = _error(result.motion, truth)
        assert result.kept and end_t < 0.05 and end_r < 2e-3
    with pytest.raises(ValueError, match="full_size_iterations"):
        RefinementConfig(full_size_iterations=-2)


def test_a_looser_test_above_full_size_saves_coarse_steps_and_keeps_the_motion(
    pairs, monkeypatch
):
    """``coarse_tolerance`` stops the coarse levels sooner; full size takes the motion on."""
    widths = _step_widths(monkeypatch)
    generator = torch.Generator().manual_seed(2)
    coarse_steps = {1.0: 0, 4.0: 0}
    for previous, current, depth, k, truth in pairs:
        noise = torch.cat([torch.randn(3, generator=generator) * 0.15,
                           torch.randn(3, generator=generator) * 0.02])  # fmt: skip
        start = pose_vec_to_mat(noise) @ truth
        motions = {}
        for tolerance in coarse_steps:
            widths.clear()
            config = RefinementConfig(full_size_iterations=2, coarse_tolerance=tolerance)
            result = refine_motion(previous, current, depth, start, k, config)
            assert result.kept
            coarse_steps[tolerance] += sum(width < previous.shape[-1] for width in widths)
            motions[tolerance] = result.motion
        end_t, end_r = _error(motions[4.0], truth)
        assert end_t < 0.05 and end_r < 2e-3
        moved_t, moved_r = _error(motions[4.0], motions[1.0])
        assert moved_t < 1e-3 and moved_r < 1e-5  # measured: up to 2e-5 m and 4e-7 rad
    assert coarse_steps[4.0] < coarse_steps[1.0]
    with pytest.raises(ValueError, match="coarse_tolerance"):
        RefinementConfig(coarse_tolerance=0.5)


def test_the_covariance_is_read_at_half_size_while_full_size_steps_refine_the_motion(pairs):
    """The factors were calibrated at half size: a full-size finish must not change ``H``."""
    previous, current, depth, k, truth = pairs[1]
    start = pose_vec_to_mat(torch.tensor([0.05, -0.02, 0.1, 0.002, -0.004, 0.001])) @ truth
    full = refine_motion(previous, current, depth, start, k, RefinementConfig(finest_level=0))
    half = refine_motion(previous, current, depth, start, k, RefinementConfig(finest_level=1))
    assert torch.equal(full.normal_matrix, half.normal_matrix)
    assert full.residual_variance == half.residual_variance
    assert torch.equal(full.depth_sensitivity, half.depth_sensitivity)
    assert not torch.equal(full.motion, half.motion)
    single = RefinementConfig(levels=1)  # no coarser level: read where the steps ran
    assert refine_motion(previous, current, depth, start, k, single).normal_matrix is not None


def test_keeps_the_start_unless_the_photometric_error_falls(pairs):
    previous, current, depth, k, truth = pairs[0]
    cfg = RefinementConfig()
    result = refine_motion(previous, current, depth, truth, k, cfg)
    before = photometric_error(previous, current, depth, truth, k, cfg)
    after = photometric_error(previous, current, depth, result.motion, k, cfg)
    assert after <= before and result.start_cost == before
    if not result.kept:
        assert torch.equal(result.motion, truth)


def test_a_diverging_refinement_is_reported_and_the_start_kept(pairs, monkeypatch):
    """Increments that move the frame out of view: the end cost says so, the start stays."""
    previous, current, depth, k, truth = pairs[0]
    away = pose_vec_to_mat(torch.tensor([50.0, 0.0, 0.0, 0.0, 0.0, 0.0])).double()
    step = motion_refinement._Step(
        away, torch.eye(6, dtype=torch.float64), 1e-4,
        torch.zeros(1, 6), torch.zeros(1), torch.eye(3), torch.ones(3, 1),
    )  # fmt: skip
    monkeypatch.setattr(motion_refinement, "_gauss_newton_step", lambda *args: step)
    result = refine_motion(previous, current, depth, truth, k, RefinementConfig(iterations=2))
    assert not result.kept and result.motion is truth
    assert result.end_cost == math.inf > result.start_cost
    assert result.residual == pytest.approx(
        motion_refinement._photometric(previous, current, depth, truth, k, RefinementConfig())[1]
    )


def test_the_residual_is_the_mean_absolute_difference_and_grows_with_a_wrong_motion(pairs):
    previous, current, depth, k, truth = pairs[0]
    cfg = RefinementConfig(iterations=0)
    right = refine_motion(previous, current, depth, truth, k, cfg).residual
    shifted = pose_vec_to_mat(torch.tensor([0.5, 0.0, 0.0, 0.0, 0.05, 0.0])) @ truth
    wrong = refine_motion(previous, current, depth, shifted, k, cfg).residual
    assert 0 < right < 0.05 and wrong > 2 * right
    brighter = (current + 0.3).clamp(max=1.0)
    assert refine_motion(previous, brighter, depth, truth, k, cfg).residual > 0.2


def test_no_overlap_is_an_infinite_cost_never_a_perfect_fit(pairs):
    previous, current, depth, k, truth = pairs[0]
    away = pose_vec_to_mat(torch.tensor([500.0, 0.0, 0.0, 0.0, 0.0, 0.0])) @ truth
    assert photometric_error(previous, current, depth, away, k, RefinementConfig()) == math.inf


def test_zero_iterations_is_the_raw_motion(pairs):
    previous, current, depth, k, truth = pairs[0]
    result = refine_motion(previous, current, depth, truth, k, RefinementConfig(iterations=0))
    assert result.motion is truth and not result.kept
    assert (
        result.end_cost
        == result.start_cost
        == photometric_error(previous, current, depth, truth, k, RefinementConfig())
    )


def test_config_round_trip_and_unknown_keys():
    cfg = RefinementConfig(iterations=3)
    assert RefinementConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown RefinementConfig keys: bogus"):
        RefinementConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError):
        RefinementConfig(levels=0)


def test_a_still_camera_stays_still_from_a_step_forward(pairs):
    """The same image twice, started a metre forward (what a pose network may say): no motion."""
    _, current, depth, k, _ = pairs[1]
    forward = pose_vec_to_mat(torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    result = refine_motion(current, current, depth, forward, k, RefinementConfig())
    assert result.kept and result.end_cost < 1e-6
    torch.testing.assert_close(result.motion, torch.eye(4, dtype=result.motion.dtype))
    # without the still candidate the alignment may settle anywhere near the start
    moving = refine_motion(current, current, depth, forward, k, RefinementConfig(try_still=False))
    assert _error(result.motion, torch.eye(4))[0] <= _error(moving.motion, torch.eye(4))[0]


def test_a_moving_camera_is_never_taken_for_a_still_one(pairs):
    for previous, current, depth, k, truth in pairs:
        result = refine_motion(previous, current, depth, truth, k, RefinementConfig())
        assert _error(result.motion, truth)[0] < 0.05


def test_a_better_alternative_start_wins_over_a_network_that_turns_the_wrong_way(pairs):
    """A sharp corner: the network turns 6 degrees the wrong way; the last motion is close."""
    for previous, current, depth, k, truth in pairs:
        wrong_turn = pose_vec_to_mat(torch.tensor([0.0, 0.0, 0.0, 0.0, 0.1, 0.0])) @ truth
        last_motion = pose_vec_to_mat(torch.tensor([0.02, 0.0, 0.05, 0.0, -0.01, 0.0])) @ truth
        cfg = RefinementConfig()
        alone = refine_motion(previous, current, depth, wrong_turn, k, cfg)
        helped = refine_motion(previous, current, depth, wrong_turn, k, cfg, [last_motion])
        helped_t, helped_r = _error(helped.motion, truth)
        assert helped.kept and helped_t < 0.05 and helped_r < 2e-3
        assert _error(alone.motion, truth)[0] > 10 * helped_t  # lost: it falls back to still


def test_a_worse_alternative_start_changes_nothing(pairs):
    previous, current, depth, k, truth = pairs[0]
    far = pose_vec_to_mat(torch.tensor([0.0, 0.0, 2.0, 0.0, 0.2, 0.0])) @ truth
    cfg = RefinementConfig()
    plain = refine_motion(previous, current, depth, truth, k, cfg)
    offered = refine_motion(previous, current, depth, truth, k, cfg, [far])
    assert torch.equal(plain.motion, offered.motion) and plain.end_cost == offered.end_cost


def test_left_out_pixels_stay_out_at_every_level_without_pulling_their_neighbours():
    depth = torch.full((1, 1, 8, 8), 4.0)
    depth[..., :2, :2] = 2.0
    depth[..., 0, 0] = math.inf
    levels = motion_refinement._depth_pyramid(depth, 3)
    assert levels[1][0, 0, 0, 0] == 2.0  # the mean of the three finite depths below it
    assert levels[2][0, 0, 0, 0] == pytest.approx((3 * 2.0 + 12 * 4.0) / 15)
    everything_out = motion_refinement._depth_pyramid(torch.full((1, 1, 4, 4), math.inf), 2)
    assert torch.isinf(everything_out[1]).all()


def test_recovers_the_motion_under_a_sparse_depth(pairs):
    """Only a third of the pixels carry a depth, as block matching measures."""
    generator = torch.Generator().manual_seed(1)
    for previous, current, depth, k, truth in pairs:
        sparse = torch.where(torch.rand(depth.shape, generator=generator) < 0.33, depth, math.inf)
        start = pose_vec_to_mat(torch.tensor([0.05, 0.0, 0.1, 0.0, 0.01, 0.0])) @ truth
        result = refine_motion(previous, current, sparse, start, k, RefinementConfig())
        assert math.isfinite(result.start_cost) and result.kept
        end_t, end_r = _error(result.motion, truth)
        assert end_t < 0.05 and end_r < 2e-3


def test_the_depth_sensitivity_predicts_the_spread_a_noisy_disparity_causes(pairs):
    """Monte Carlo: independent disparity noise of sigma_d px, the whole refinement each time.

    ``S`` is first order in the warp only: it leaves out how the noise changes the Jacobian
    itself and that Huber bounds an outlier's pull, which the calibrated factor
    (``covariance_disparity_stddev_px``) absorbs. So it has to be of the right size on
    every axis, within a factor of 5 (measured 0.3 to 1.3 here), not exact; a wrong power
    of the depth or a missing ``R`` puts it off by far more.
    """
    previous, current, depth, k, truth = pairs[1]
    # One full-size level: the covariance is read at the level the noise is drawn at (with
    # coarser levels it is read at half size, where averaging shrinks the noise).
    config = RefinementConfig(levels=1)
    fx_baseline, sigma_d = float(k[0, 0]) * 0.54, 0.3
    clean = refine_motion(previous, current, depth, truth, k, config)
    generator = torch.Generator().manual_seed(2)
    errors = []
    for _ in range(40):
        noise = sigma_d * torch.randn(depth.shape, generator=generator)
        noisy = fx_baseline / (fx_baseline / depth + noise).clamp_min(0.5)
        noisy_depth = torch.where(depth < 1e3, noisy, depth)
        result = refine_motion(previous, current, noisy_depth, clean.motion, k, config)
        errors.append(motion_error(result.motion.numpy(), clean.motion.numpy()))
    sampled = np.cov(np.array(errors).T, bias=True)
    predicted = alignment_covariance(
        clean.normal_matrix.numpy(),
        0.0,
        clean.motion.numpy(),
        depth_sensitivity=clean.depth_sensitivity.numpy(),
        disparity_variance=(sigma_d / fx_baseline) ** 2,
    )
    ratios = np.diag(sampled) / np.diag(predicted)
    assert np.all((ratios > 0.2) & (ratios < 5.0)), ratios


def test_the_offset_sensitivity_predicts_what_one_shared_disparity_offset_does(pairs):
    """Every disparity moved by the same delta px moves the motion by delta/(f_x b) H^-1 s.

    First order, as ``S`` is: the predicted error has to point the way the refinement's does
    and be of its size, within a factor of 2; a wrong sign of a column, power of the depth or
    a missing ``R`` turns or scales it far more. It is mostly the step's length.
    """
    previous, current, depth, k, truth = pairs[1]
    config = RefinementConfig(levels=1)
    fx_baseline, delta = float(k[0, 0]) * 0.54, 0.1
    clean = refine_motion(previous, current, depth, truth, k, config)
    shifted = fx_baseline / (fx_baseline / depth + delta)
    moved = refine_motion(
        previous, current, torch.where(depth < 1e3, shifted, depth), clean.motion, k, config
    )
    error = motion_error(moved.motion.numpy(), clean.motion.numpy())
    offset = clean.depth_offset_sensitivity.numpy()
    predicted_variance = alignment_covariance(
        clean.normal_matrix.numpy(),
        0.0,
        clean.motion.numpy(),
        depth_sensitivity=np.outer(offset, offset),
        disparity_variance=(delta / fx_baseline) ** 2,
    )
    # a rank-one covariance p p^T: p is its leading eigenvector times the root of its value
    values, vectors = np.linalg.eigh(predicted_variance)
    predicted = vectors[:, -1] * np.sqrt(values[-1])
    cosine = abs(error @ predicted) / (np.linalg.norm(error) * np.linalg.norm(predicted))
    assert cosine > 0.9, (error, predicted)
    assert 0.5 < np.linalg.norm(error) / np.linalg.norm(predicted) < 2.0
    assert np.abs(error[:3]).argmax() == 2  # the forward length, not a turn


def test_a_still_camera_has_no_depth_sensitivity(pairs):
    """Without parallax a point's depth moves nothing: no depth term for a waiting robot."""
    previous, current, depth, k, truth = pairs[0]
    still = refine_motion(previous, previous, depth, torch.eye(4), k, RefinementConfig())
    moving = refine_motion(previous, current, depth, truth, k, RefinementConfig())
    ratio = still.depth_sensitivity.abs().max() / moving.depth_sensitivity.abs().max()
    assert float(ratio) < 1e-6


def test_depth_noise_weights_leave_the_motion_recovered_and_pull_far_points_less(pairs):
    """The weights of depth_noise_px: the true motion still comes back, and off changes nothing."""
    previous, current, depth, k, truth = pairs[2]
    fx_baseline = float(k[0, 0]) * 0.54
    start = pose_vec_to_mat(torch.tensor([0.05, 0.0, 0.1, 0.0, 0.01, 0.0])) @ truth
    weighted = RefinementConfig(depth_noise_px=0.05)
    result = refine_motion(previous, current, depth, start, k, weighted, fx_baseline=fx_baseline)
    end_t, end_r = _error(result.motion, truth)
    assert result.kept and end_t < 0.05 and end_r < 2e-3
    plain = refine_motion(previous, current, depth, start, k, RefinementConfig())
    unused = refine_motion(previous, current, depth, start, k, weighted)  # no f_x b: no weights
    assert torch.equal(plain.motion, unused.motion)
    # one step: the information the weights take away comes from the far points
    grey = motion_refinement._grey(previous)
    source = torch.cat([grey, *motion_refinement._gradients(grey)], dim=1)
    points, target = motion_refinement._level_points(
        depth, motion_refinement._grey(current), k, weighted
    )
    steps = [
        motion_refinement._gauss_newton_step(source, target, points, truth, k, weighted, fxb)
        for fxb in (None, fx_baseline)
    ]
    kept = steps[1].weight / steps[0].weight
    usable = torch.isfinite(kept)
    far, near = points[2][usable] > 20.0, points[2][usable] < 8.0
    assert float(kept[usable][far].mean()) < float(kept[usable][near].mean()) <= 1.0


def test_a_blur_keeps_a_flat_image_flat_and_its_mean():
    flat = torch.full((1, 1, 20, 30), 0.4)
    torch.testing.assert_close(motion_refinement.gaussian_blur(flat, 1.5), flat)
    noise = torch.rand(1, 1, 40, 60, generator=torch.Generator().manual_seed(1))
    blurred = motion_refinement.gaussian_blur(noise, 1.0)
    assert blurred.shape == noise.shape and blurred.std() < 0.5 * noise.std()
    assert abs(float(blurred.mean() - noise.mean())) < 0.01
    for bad in (-1.0, float("nan"), motion_refinement.MAX_BLUR_PX + 1):
        with pytest.raises(ValueError, match="blur_px"):
            RefinementConfig(blur_px=bad)


def test_a_blur_takes_away_the_short_step_of_a_creeping_camera(tmp_path):
    """Across a fraction of a pixel of flow the bilinear warp pulls the step towards zero.

    A robot that waits, then creeps at 1 to 8 cm a frame, aligned frame to frame under the
    true depth, finishing at half size as the odometer does.
    """
    synthesize(tmp_path, "00", 80, (416, 128), seed=5, profile="slow_start")
    seq = KittiSequence(tmp_path, "00")
    ratios = {0.0: [], 1.0: []}
    for i in range(1, len(seq)):
        a, b = seq.frame(i - 1), seq.frame(i)
        truth = np.linalg.inv(a.gt_pose) @ b.gt_pose
        if not 0.01 < np.linalg.norm(truth[:3, 3]) < 0.08:
            continue
        previous = torch.from_numpy(a.left).permute(2, 0, 1)[None].float() / 255
        current = torch.from_numpy(b.left).permute(2, 0, 1)[None].float() / 255
        depth = torch.from_numpy(seq.depth(i))[None, None].float()
        depth[depth <= 0] = 1e3
        k = torch.from_numpy(a.intrinsics).float()
        for blur, found in ratios.items():
            config = RefinementConfig(blur_px=blur, finest_level=1)
            result = refine_motion(previous, current, depth, torch.eye(4), k, config)
            found.append(float(result.motion[2, 3]) / truth[2, 3])
    assert len(ratios[0.0]) >= 15
    plain, blurred = (abs(float(np.median(ratios[blur])) - 1.0) for blur in (0.0, 1.0))
    assert blurred < 0.05 and plain > 2 * blurred, (plain, blurred)


def test_a_blurred_alignment_counts_its_residual_noise_once_per_blurred_area(pairs, monkeypatch):
    """A blur makes neighbouring residuals share their noise; ``H`` counts each pixel alone."""
    assert motion_refinement.blurred_noise_area(0.0) == 1.0
    assert motion_refinement.blurred_noise_area(0.1) == 1.0  # too small a blur to matter
    assert motion_refinement.blurred_noise_area(2.0) == pytest.approx(16.0 * math.pi)
    previous, current, depth, k, truth = pairs[0]
    config = RefinementConfig(blur_px=1.0)
    counted = refine_motion(previous, current, depth, truth, k, config)
    monkeypatch.setattr(motion_refinement, "blurred_noise_area", lambda sigma_px: 1.0)
    independent = refine_motion(previous, current, depth, truth, k, config)
    torch.testing.assert_close(counted.normal_matrix, independent.normal_matrix)
    ratio = counted.residual_variance / independent.residual_variance
    assert ratio == pytest.approx(4.0 * math.pi)


def test_a_point_behind_a_nearer_surface_of_the_other_image_is_left_out():
    """The warp would put it on the nearer surface: with the test, it is not valid there."""
    height, width, focal, fx_baseline = 16, 32, 20.0, 20.0 * 0.1  # a 10 cm baseline
    k = torch.tensor([[focal, 0.0, 15.5], [0.0, focal, 7.5], [0.0, 0.0, 1.0]])
    source = torch.rand(1, 3, height, width)
    source_depth = torch.full((1, 1, height, width), math.inf)  # unknown: hides nothing
    source_depth[..., :, :8] = 20.0  # the background, known
    source_depth[..., :, 8:16] = 2.0  # a near object
    # points at 20 m that land at columns 4 (the background), 12 (the object), 24 (unknown)
    points = torch.tensor([[(c - 15.5) / focal * 20.0 for c in (4.0, 12.0, 24.0)],
                           [0.0, 0.0, 0.0], [20.0, 20.0, 20.0]])  # fmt: skip
    eye = torch.eye(4)
    occluders = motion_refinement._occluder_pyramid(source_depth, 2, fx_baseline, 0.5)
    valid = motion_refinement._project_points(source, points, eye, k, occluders[0]).valid
    assert valid.tolist() == [True, False, True]
    assert motion_refinement._project_points(source, points, eye, k).valid.all()  # off
    # the object 2 m nearer than the points only (0.012 px of disparity) hides nothing
    source_depth[..., :, 8:16] = 18.0
    occluders = motion_refinement._occluder_pyramid(source_depth, 2, fx_baseline, 0.5)
    assert motion_refinement._project_points(source, points, eye, k, occluders[0]).valid.all()
    # a coarser level keeps the nearer depth of the pixels below it
    assert float(occluders[1].nearest[0, 0, 0, 5]) == 18.0
    assert occluders[1].fx_baseline == fx_baseline / 2
    assert motion_refinement._occluder_pyramid(source_depth, 3, None, 0.5) == [None] * 3
    assert motion_refinement._occluder_pyramid(None, 3, fx_baseline, 0.5) == [None] * 3
    assert motion_refinement._occluder_pyramid(source_depth, 3, fx_baseline, 0.0) == [None] * 3


@pytest.fixture(scope="module")
def pairs_with_both_depths(tmp_path_factory):
    """Consecutive frames, both frames' true depths, K and true motion (KITTI's rig)."""
    return _rendered_pairs(tmp_path_factory.mktemp("occlusion_drive"), 8, 6, (3, 6))


def test_the_occlusion_test_recovers_the_motion_and_needs_the_other_depth(pairs_with_both_depths):
    config = RefinementConfig(occlusion_disparity_px=0.5)
    fx_baseline = 0.54 * 241.0  # KITTI's rig at 416 px
    generator = torch.Generator().manual_seed(1)
    for previous, current, depth, previous_depth, k, truth in pairs_with_both_depths:
        noise = torch.cat([torch.randn(3, generator=generator) * 0.15,
                           torch.randn(3, generator=generator) * 0.02])  # fmt: skip
        start = pose_vec_to_mat(noise) @ truth
        tested = refine_motion(
            previous, current, depth, start, k, config, fx_baseline=fx_baseline,
            source_depth=previous_depth,
        )  # fmt: skip
        assert tested.kept
        end_t, end_r = _error(tested.motion, truth)
        assert end_t < 0.05 and end_r < 2e-3
        untested = refine_motion(
            previous, current, depth, start, k, RefinementConfig(), fx_baseline=fx_baseline
        )
        assert not torch.equal(tested.motion, untested.motion)  # some points were left out
        # without the other image's depth no point is taken for hidden
        blind = refine_motion(previous, current, depth, start, k, config, fx_baseline=fx_baseline)
        assert torch.equal(blind.motion, untested.motion)
    with pytest.raises(ValueError, match="occlusion_disparity_px"):
        RefinementConfig(occlusion_disparity_px=-1.0)
