import math

import numpy as np
import pytest
import torch
from vo_testkit import BASELINE, INTRINSICS, PERIOD_NS, START_NS, texture_frames, tiny_model

from sganvo_ros.geometry import pose_vec_to_mat
from sganvo_ros.vo.keyframe import mean_flow_px, step_from_keyframe
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

K = torch.tensor([[100.0, 0.0, 40.0], [0.0, 100.0, 16.0], [0.0, 0.0, 1.0]])
FRAMES = texture_frames(8)
FORWARD = {"alignment_directions": "forward"}  # one alignment a frame: the calls line up


def _motion(x=0.0, y=0.0, z=0.0, rx=0.0, ry=0.0, rz=0.0) -> torch.Tensor:
    return pose_vec_to_mat(torch.tensor([[x, y, z, rx, ry, rz]], dtype=torch.float64))[0]


def test_no_motion_has_no_flow_and_a_sideways_step_moves_every_pixel_alike():
    depth = torch.full((1, 1, 32, 80), 5.0)
    assert mean_flow_px(depth, torch.eye(4), K, 60.0) == pytest.approx(0.0, abs=1e-9)
    # a point 5 m away shifts by fx * 0.1 / 5 = 2 px when the camera moves 0.1 m sideways
    assert mean_flow_px(depth, _motion(x=0.1), K, 60.0) == pytest.approx(2.0, rel=1e-6)


def test_far_and_left_out_pixels_do_not_count():
    depth = torch.full((1, 1, 32, 80), 5.0)
    depth[..., :16, :] = math.inf  # unmeasured
    depth[..., 16:20, :] = 80.0  # beyond max_depth_m
    assert mean_flow_px(depth, _motion(x=0.1), K, 60.0) == pytest.approx(2.0, rel=1e-6)


def test_no_usable_pixel_or_a_point_behind_the_keyframe_asks_for_a_new_keyframe():
    assert mean_flow_px(torch.full((1, 1, 32, 80), math.inf), torch.eye(4), K, 60.0) == math.inf
    behind = _motion(z=-6.0)  # the keyframe is 6 m ahead of points 5 m away
    assert mean_flow_px(torch.full((1, 1, 32, 80), 5.0), behind, K, 60.0) == math.inf


def _perturbed(transform: np.ndarray, sample: np.ndarray) -> np.ndarray:
    """``transform`` with the error ``sample`` ``[dt, dphi]`` of the covariance convention."""
    noisy = transform.copy()
    noisy[:3, 3] += sample[:3]
    rotation = pose_vec_to_mat(torch.tensor([[0, 0, 0, *sample[3:]]], dtype=torch.float64))
    noisy[:3, :3] = rotation[0, :3, :3].numpy() @ transform[:3, :3]
    return noisy


def _error(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    error_rotation = estimate[:3, :3] @ truth[:3, :3].T
    antisymmetric = 0.5 * (error_rotation - error_rotation.T)  # [phi]_x for small phi
    phi = np.array([antisymmetric[2, 1], antisymmetric[0, 2], antisymmetric[1, 0]])
    return np.r_[estimate[:3, 3] - truth[:3, 3], phi]


def _random_covariance(rng: np.random.Generator) -> np.ndarray:
    spread = rng.normal(size=(6, 6)) * np.r_[0.02, 0.01, 0.05, 0.002, 0.003, 0.001]
    return spread.T @ spread


@pytest.mark.parametrize("previous_known", [True, False])
def test_the_step_covariance_carries_both_alignments_against_the_keyframe(previous_known):
    """Monte Carlo: perturb T_key_cur and T_key_prev as their covariances say."""
    rng = np.random.default_rng(0)
    current, previous = _random_covariance(rng), _random_covariance(rng)
    t_key_prev = _motion(0.3, -0.1, 1.5, 0.02, 0.3, -0.05).numpy()
    t_key_cur = _motion(0.4, -0.1, 2.4, 0.03, 0.45, -0.04).numpy()
    t_prev_cur = np.linalg.inv(t_key_prev) @ t_key_cur
    previous_or_none = None if previous_known else previous
    step = step_from_keyframe(current, t_key_cur, previous_or_none, t_key_prev)
    samples = rng.standard_normal((20000, 12))
    errors = []
    for sample in samples:
        noisy_cur = _perturbed(t_key_cur, np.linalg.cholesky(current) @ sample[:6])
        noisy_prev = t_key_prev
        if not previous_known:
            noisy_prev = _perturbed(t_key_prev, np.linalg.cholesky(previous) @ sample[6:])
        errors.append(_error(np.linalg.inv(noisy_prev) @ noisy_cur, t_prev_cur))
    empirical = np.cov(np.array(errors).T)
    np.testing.assert_allclose(empirical, step, atol=0.05 * np.abs(step).max())


def test_the_previous_frames_error_adds_to_the_step():
    rng = np.random.default_rng(1)
    current, previous = _random_covariance(rng), _random_covariance(rng)
    t_key_prev = _motion(0.0, 0.0, 0.1, 0.0, 0.01, 0.0).numpy()
    t_key_cur = _motion(0.0, 0.0, 0.2, 0.0, 0.02, 0.0).numpy()
    known = step_from_keyframe(current, t_key_cur, None, t_key_prev)
    both = step_from_keyframe(current, t_key_cur, previous, t_key_prev)
    assert np.all(np.linalg.eigvalsh(both - known) > -1e-12)
    assert np.trace(both) == pytest.approx(np.trace(current) + np.trace(previous), rel=1e-3)


def _step_all(odometer, frames):
    return [
        odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, BASELINE)
        for i, (left, right) in enumerate(frames)
    ]


def test_a_waiting_camera_keeps_its_keyframe_and_gains_neither_drift_nor_uncertainty():
    still = [FRAMES[0]] * 6
    odometer = Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=5.0))
    estimates = _step_all(odometer, still)
    assert odometer._keyframe.frames == 5  # every frame was measured against the first
    for estimate in estimates[1:]:
        np.testing.assert_allclose(estimate.t_odom_cam, np.eye(4), atol=1e-9)
    traces = [np.trace(e.pose_covariance) for e in estimates[2:]]
    np.testing.assert_allclose(traces, traces[0], rtol=1e-6)  # not composed frame by frame


def _recording(monkeypatch, keep_keyframe_alignments: bool = True):
    from sganvo_ros.vo import odometer as odometer_module

    refine = odometer_module.refine_motion
    calls = []

    def recording(previous, current, depth, start, k, config, guesses=(), still=None, **kwargs):
        result = refine(previous, current, depth, start, k, config, guesses, still, **kwargs)
        older = still is not None and not torch.equal(still, torch.eye(4, dtype=still.dtype))
        calls.append(
            {"previous": previous, "start": start, "guesses": list(guesses), "still": still,
             "older": older, "blur_px": config.blur_px}
        )
        if older and not keep_keyframe_alignments:
            return type(result)(start, False, result.start_cost, result.start_cost, 0.01)
        return result

    monkeypatch.setattr(odometer_module, "refine_motion", recording)
    return calls


def test_against_an_older_keyframe_the_starts_are_composed_with_the_last_frames_pose(
    monkeypatch,
):
    calls = _recording(monkeypatch)
    odometer = Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=1e6, **FORWARD))
    estimates = _step_all(odometer, FRAMES[:5])
    older = [i for i, call in enumerate(calls) if call["older"]]
    assert older, "no frame was aligned against an older keyframe"
    for i in older:
        t_key_prev = calls[i]["still"].numpy()  # "no motion" is where the last frame is
        network = estimates[i + 1].network_t_prev_cur
        np.testing.assert_allclose(calls[i]["start"].numpy(), t_key_prev @ network, atol=1e-5)
        (last,) = calls[i]["guesses"]
        np.testing.assert_allclose(
            last.numpy(), t_key_prev @ estimates[i].t_prev_cur, atol=1e-5
        )


def test_a_step_between_two_frames_of_one_keyframe_carries_the_previous_frames_error(
    monkeypatch,
):
    from sganvo_ros.vo import odometer as odometer_module

    calls = []

    def recording(current, t_key_cur, previous, t_key_prev):
        calls.append({"current": current, "previous": previous, "t_key_prev": t_key_prev})
        return step_from_keyframe(current, t_key_cur, previous, t_key_prev)

    monkeypatch.setattr(odometer_module, "step_from_keyframe", recording)
    odometer = Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=1e6, **FORWARD))
    _step_all(odometer, FRAMES[:5])
    terms = 3  # photometric, depth, offset: each goes through step_from_keyframe
    assert len(calls) >= 2 * terms, "fewer than two frames were carried by the keyframe"
    for term in range(terms):  # the first carried frame's previous frame is the keyframe
        assert calls[term]["previous"] is None
        np.testing.assert_allclose(calls[term]["t_key_prev"], np.eye(4), atol=1e-12)
    for before, after in zip(calls[:-terms], calls[terms:], strict=True):
        np.testing.assert_array_equal(after["previous"], before["current"])


def test_off_aligns_every_frame_against_the_previous_one(monkeypatch):
    calls = _recording(monkeypatch)
    _step_all(Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=0.0, **FORWARD)), FRAMES)
    assert len(calls) == len(FRAMES) - 1
    assert not any(call["older"] for call in calls)


def test_a_failed_keyframe_alignment_falls_back_to_the_previous_frame(monkeypatch):
    calls = _recording(monkeypatch, keep_keyframe_alignments=False)
    odometer = Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=1e6))
    estimates = _step_all(odometer, FRAMES[:5])
    older = [i for i, call in enumerate(calls) if call["older"]]
    assert older, "no frame was aligned against an older keyframe"
    for i in older:  # each is followed by the same frame against the previous image
        retry = calls[i + 1]
        assert retry["still"] is None and retry["previous"] is not calls[i]["previous"]
    assert all(not e.tracking_lost for e in estimates)
    assert all(np.all(np.isfinite(e.t_odom_cam)) for e in estimates)


def test_the_keyframe_limit_is_checked():
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="keyframe_max_flow_px"):
            OdometerConfig(keyframe_max_flow_px=bad)


def test_a_slow_camera_is_aligned_on_blurred_images_and_a_fast_one_is_not(monkeypatch):
    """``slow_blur_px`` follows the keyframe: while it carries the frames, the motion is slow."""
    calls = _recording(monkeypatch)
    still = [FRAMES[0]] * 5
    _step_all(Odometer(tiny_model(), OdometerConfig(slow_blur_px=1.5, **FORWARD)), still)
    assert [c["blur_px"] for c in calls] == [0.0, 1.5, 1.5, 1.5]  # slow once a frame was carried
    calls.clear()
    _step_all(Odometer(tiny_model(), OdometerConfig(keyframe_max_flow_px=0.0)), still)
    assert calls and all(c["blur_px"] == 0.0 for c in calls)  # no keyframe: never called slow
    calls.clear()
    _step_all(Odometer(tiny_model(), OdometerConfig(slow_blur_px=0.0)), still)
    assert calls and all(c["blur_px"] == 0.0 for c in calls)
    with pytest.raises(ValueError, match="slow_blur_px"):
        OdometerConfig(slow_blur_px=-1.0)
