import numpy as np
import pytest
import torch
from vo_testkit import INTRINSICS, PERIOD_NS, START_NS, texture_frames, tiny_model

from sganvo_ros.geometry import pose_vec_to_mat, so3_exp, so3_log
from sganvo_ros.vo.odometer import (
    AUTO_OCCLUSION_PX,
    BACKWARD_ITERATIONS,
    Odometer,
    OdometerConfig,
    alignment_terms,
)
from sganvo_ros.vo.two_way import inverse_step_covariance, midpoint, midpoint_terms

FRAMES = texture_frames(6)
NARROW, WIDE = 0.1, 1.0  # baselines (m): fx * b 7 and 72 px m, below and above 60


def _transform(x, y, z, rx, ry, rz) -> np.ndarray:
    vector = torch.tensor([[x, y, z, rx, ry, rz]], dtype=torch.float64)
    return pose_vec_to_mat(vector)[0].numpy()


def _error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``[dt, dphi]`` with the true ``t = t + dt`` and the true ``R = exp(dphi) R``."""
    turn = so3_log(torch.from_numpy(truth[:3, :3] @ estimate[:3, :3].T)[None])[0].numpy()
    return np.concatenate([truth[:3, 3] - estimate[:3, 3], turn])


def _perturbed(estimate: np.ndarray, error: np.ndarray) -> np.ndarray:
    out = estimate.copy()
    out[:3, :3] = so3_exp(torch.from_numpy(error[3:])[None])[0].numpy() @ estimate[:3, :3]
    out[:3, 3] = estimate[:3, 3] + error[:3]
    return out


def test_the_inverse_steps_covariance_follows_sampled_errors():
    rng = np.random.default_rng(3)
    step = _transform(0.3, -0.1, 1.2, 0.05, 0.2, -0.03)
    spread = rng.normal(size=(6, 6)) * np.array([0.02, 0.02, 0.05, 0.004, 0.004, 0.002])
    covariance = spread.T @ spread
    errors = rng.multivariate_normal(np.zeros(6), covariance, size=20000)
    inverse = np.linalg.inv(step)
    truths = (np.linalg.inv(_perturbed(step, e)) for e in errors)
    inverse_errors = np.array([_error(inverse, truth) for truth in truths])
    predicted = inverse_step_covariance(covariance, step)
    np.testing.assert_allclose(np.cov(inverse_errors.T), predicted, atol=0.03 * predicted.max())
    # inverting twice is the identity
    twice = inverse_step_covariance(predicted, inverse)
    np.testing.assert_allclose(twice, covariance, atol=1e-12 * covariance.max())


def test_the_midpoint_lies_halfway_and_does_not_care_which_comes_first():
    first = _transform(0.1, 0.0, 1.0, 0.0, 0.10, 0.0)
    second = _transform(0.3, 0.2, 1.2, 0.02, 0.14, 0.0)
    middle = midpoint(first, second)
    np.testing.assert_allclose(middle, midpoint(second, first), atol=1e-12)
    np.testing.assert_allclose(middle[:3, 3], [0.2, 0.1, 1.1], atol=1e-12)
    to_first, to_second = _error(middle, first), _error(middle, second)
    np.testing.assert_allclose(to_first[3:], -to_second[3:], atol=1e-12)  # halfway in rotation
    np.testing.assert_allclose(midpoint(first, first), first, atol=1e-12)
    np.testing.assert_allclose(middle[:3, :3] @ middle[:3, :3].T, np.eye(3), atol=1e-12)


def test_the_midpoints_terms_share_the_image_noise_and_halve_the_depths():
    forward = tuple(np.eye(6) * k for k in (1.0, 4.0, 8.0))
    backward = tuple(np.eye(6) * k for k in (3.0, 8.0, 0.0))
    photometric, depth, offset = midpoint_terms(forward, backward)
    np.testing.assert_allclose(np.diag(photometric), 2.0)
    np.testing.assert_allclose(np.diag(depth), 3.0)
    np.testing.assert_allclose(np.diag(offset), 2.0)


def _recording(monkeypatch):
    """Record each alignment's inputs and result, and align as before."""
    from sganvo_ros.vo import odometer as odometer_module

    refine = odometer_module.refine_motion
    calls = []

    def recording(previous, current, depth, start, k, config, guesses=(), still=None, **kw):
        result = refine(previous, current, depth, start, k, config, guesses, still, **kw)
        calls.append({"previous": previous, "current": current, "depth": depth, "start": start,
                      "config": config, "result": result,
                      "source_depth": kw.get("source_depth")})  # fmt: skip
        return result

    monkeypatch.setattr(odometer_module, "refine_motion", recording)
    return calls


def _run(config: OdometerConfig, baseline: float):
    odometer = Odometer(tiny_model(), config)
    return [
        odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, baseline)
        for i, (left, right) in enumerate(FRAMES)
    ]


def test_both_ways_align_back_under_the_previous_depth_and_take_the_midpoint(monkeypatch):
    calls = _recording(monkeypatch)
    # semi-global matches, dense on these small frames, so that every alignment is kept
    config = OdometerConfig(
        alignment_directions="both", alignment_matcher="same", keyframe_max_flow_px=0.0
    )
    estimates = _run(config, NARROW)
    assert len(calls) == 2 * (len(FRAMES) - 1)
    forward, backward = calls[0::2], calls[1::2]
    for i, (ahead, back) in enumerate(zip(forward, backward, strict=True)):
        assert back["previous"] is ahead["current"] and back["current"] is ahead["previous"]
        if i > 0:  # under the depth the frame before was aligned under
            assert back["depth"] is forward[i - 1]["depth"]
        start = back["start"].double() @ ahead["result"].motion.double()
        np.testing.assert_allclose(start.numpy(), np.eye(4), atol=1e-9)  # from the inverse
        # from there a few steps a level reach it; the full-size steps are the forward's
        assert back["config"].iterations == BACKWARD_ITERATIONS < ahead["config"].iterations
        assert back["config"].full_size_iterations == ahead["config"].full_size_iterations
    first_back = backward[0]["depth"]  # the first frame's depth, kept though not aligned
    assert first_back.shape == forward[0]["depth"].shape
    for estimate, ahead, back in zip(estimates[1:], forward, backward, strict=True):
        assert ahead["result"].kept and back["result"].kept
        expected = midpoint(
            ahead["result"].motion.double().numpy(),
            np.linalg.inv(back["result"].motion.double().numpy()),
        )
        np.testing.assert_allclose(estimate.t_prev_cur, expected, atol=1e-6)
        assert not np.allclose(estimate.t_prev_cur, ahead["result"].motion.double().numpy())
        # its covariance: both alignments' terms, the inverse's in the previous camera's axes
        fx_baseline = estimate.intrinsics[0, 0] * NARROW  # at the network size
        aligned = estimate.t_prev_cur
        inverse = np.linalg.inv(aligned)
        expected_terms = midpoint_terms(
            alignment_terms(ahead["result"], aligned, fx_baseline),
            tuple(
                inverse_step_covariance(c, inverse)
                for c in alignment_terms(back["result"], inverse, fx_baseline)
            ),
        )
        for term, want in zip(estimate.step_covariance_terms, expected_terms, strict=True):
            np.testing.assert_allclose(term, want, rtol=1e-9)
        offset = estimate.step_covariance_terms[2]
        assert np.linalg.matrix_rank(offset, tol=1e-9 * np.trace(offset)) == 2  # two frames'


@pytest.mark.parametrize(
    ("directions", "baseline", "alignments_a_frame"),
    [("auto", NARROW, 2), ("auto", WIDE, 1), ("forward", NARROW, 1), ("both", WIDE, 2)],
)
def test_auto_aligns_both_ways_on_a_narrow_pair_only(
    monkeypatch, directions, baseline, alignments_a_frame
):
    calls = _recording(monkeypatch)
    config = OdometerConfig(alignment_directions=directions, keyframe_max_flow_px=0.0)
    _run(config, baseline)
    assert len(calls) == alignments_a_frame * (len(FRAMES) - 1)


def test_a_frame_the_keyframe_carries_is_aligned_forward_only(monkeypatch):
    calls = _recording(monkeypatch)
    still = [FRAMES[0]] * 5
    odometer = Odometer(tiny_model(), OdometerConfig(alignment_directions="both"))
    for i, (left, right) in enumerate(still):
        odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, NARROW)
    assert odometer._keyframe.frames == 4
    # the second frame is aligned to the first both ways; the rest to that keyframe forward
    assert len(calls) == 2 + 3


def test_the_directions_are_checked():
    with pytest.raises(ValueError, match="alignment_directions"):
        OdometerConfig(alignment_directions="sideways")
    assert OdometerConfig().aligns_both_ways(30.0) and not OdometerConfig().aligns_both_ways(130.0)


def test_the_occlusion_test_is_on_by_default_through_a_narrow_pair_alone(monkeypatch):
    calls = _recording(monkeypatch)
    _run(OdometerConfig(keyframe_max_flow_px=0.0), NARROW)
    assert calls and all(c["config"].occlusion_disparity_px == AUTO_OCCLUSION_PX for c in calls)
    calls.clear()
    _run(OdometerConfig(keyframe_max_flow_px=0.0), WIDE)
    assert calls and all(c["config"].occlusion_disparity_px == 0.0 for c in calls)
    assert OdometerConfig().occlusion_px(30.0) == AUTO_OCCLUSION_PX == 1.0
    assert OdometerConfig().occlusion_px(130.0) == 0.0
    assert OdometerConfig(refine_occlusion_px=0.5).occlusion_px(130.0) == 0.5
    assert OdometerConfig(refine_occlusion_px=0.0).occlusion_px(30.0) == 0.0
    for bad in (-0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="refine_occlusion_px"):
            OdometerConfig(refine_occlusion_px=bad)


def test_the_occlusion_test_gets_the_depth_of_the_image_each_alignment_warps_into(monkeypatch):
    """Forwards the previous frame's alignment depth, backwards this frame's."""
    calls = _recording(monkeypatch)
    config = OdometerConfig(
        alignment_directions="both", alignment_matcher="same", keyframe_max_flow_px=0.0,
        refine_occlusion_px=0.5,
    )  # fmt: skip
    _run(config, NARROW)
    forward, backward = calls[0::2], calls[1::2]
    assert all(c["config"].occlusion_disparity_px == 0.5 for c in calls)
    for i, (ahead, back) in enumerate(zip(forward, backward, strict=True)):
        assert back["source_depth"] is ahead["depth"]  # the current frame's, into which it warps
        if i > 0:
            assert ahead["source_depth"] is forward[i - 1]["depth"]  # the previous frame's
    assert forward[0]["source_depth"] is not None  # the first frame's depth, kept
