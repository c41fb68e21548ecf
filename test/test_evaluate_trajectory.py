"""Trajectory metrics against expectations worked out independently of the module."""

import math
from pathlib import Path

import numpy as np
import pytest

from sganvo_ros.evaluate.alignment import AlignmentError, Similarity, fit_alignment, umeyama
from sganvo_ros.evaluate.snippets import snippet_ate, snippet_error
from sganvo_ros.evaluate.trajectory import (
    SEGMENT_LENGTHS_M,
    OdometryEvalConfig,
    TrajectoryError,
    evaluate_sequence,
    pair_sequence_files,
    pooled_metrics,
)
from sganvo_ros.pose_file import PoseFileError, read_poses, write_poses

SHARED_POSES = Path(__file__).resolve().parents[2] / "shared/data/kitti_odometry_gt_poses"
needs_kitti = pytest.mark.skipif(
    not (SHARED_POSES / "09.txt").is_file(), reason="KITTI ground-truth poses not available"
)


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _step(yaw: float, forward: float) -> np.ndarray:
    step = np.eye(4)
    step[:3, :3] = _rot_y(yaw)
    step[2, 3] = forward
    return step


def _chain(steps) -> np.ndarray:
    poses = [np.eye(4)]
    for step in steps:
        poses.append(poses[-1] @ step)
    return np.array(poses)


def _winding_drive(frames: int) -> np.ndarray:
    """Return a drive of 1.37 m frames turning left and right, in the camera's x-z plane.

    Not whole metres, so no path length ties with a segment end.
    """
    return _chain(_step(0.02 * math.sin(k / 40.0), 1.37) for k in range(frames - 1))


def _noisy_estimate(gt: np.ndarray, seed: int = 3) -> np.ndarray:
    """Chain the ground-truth relative motions with small random errors (a drifting VO)."""
    rng = np.random.default_rng(seed)
    steps = []
    for a, b in zip(gt[:-1], gt[1:], strict=True):
        noise = np.eye(4)
        noise[:3, :3] = _rot_y(rng.normal(0, 2e-3)) @ _rot_x(rng.normal(0, 1e-3))
        noise[:3, 3] = rng.normal(0, 0.02, 3)
        steps.append(np.linalg.inv(a) @ b @ noise)
    return _chain(steps)


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _devkit_reference(gt: list, result: dict) -> tuple[float, float, int]:
    """Port of the devkit's calcSequenceErrors loops; result is {frame: pose}, may lack frames.

    Returns t_rel (%) and r_rel (deg/100 m) as plain means, and the segment count.
    """
    dist = [0.0]
    for i in range(1, len(gt)):
        dist.append(dist[-1] + float(np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3])))
    t_errs, r_errs = [], []
    for first in range(0, len(gt), 10):
        for length in SEGMENT_LENGTHS_M:
            last = -1
            for i in range(first, len(dist)):
                if dist[i] > dist[first] + length:
                    last = i
                    break
            if last == -1 or first not in result or last not in result:
                continue
            delta_gt = np.linalg.inv(gt[first]) @ gt[last]
            delta_result = np.linalg.inv(result[first]) @ result[last]
            error = np.linalg.inv(delta_result) @ delta_gt
            d = 0.5 * (np.trace(error[:3, :3]) - 1.0)
            r_errs.append(math.acos(max(min(d, 1.0), -1.0)) / length)
            t_errs.append(float(np.linalg.norm(error[:3, 3])) / length)
    return 100 * np.mean(t_errs), 100 * math.degrees(np.mean(r_errs)), len(t_errs)


def _write(path: Path, poses: np.ndarray, frames=None) -> Path:
    write_poses(path, poses, frames)
    return path


def _as_written(poses: np.ndarray, tmp_path: Path) -> np.ndarray:
    """Return ``poses`` as a pose file holds them (9 significant digits)."""
    return read_poses(_write(tmp_path / "rounded.txt", poses))[1]


@pytest.mark.parametrize("alignment", ["none", "scale", "6dof", "7dof"])
def test_ground_truth_against_itself_scores_zero(tmp_path, alignment):
    gt = _write(tmp_path / "gt.txt", _winding_drive(900))
    result = evaluate_sequence(gt, gt, OdometryEvalConfig(alignment=alignment)).to_dict()
    assert result["segments"] > 0
    for key in ("t_rel_percent", "r_rel_deg_per_100m", "ate_m", "rpe_trans_m", "rpe_rot_deg"):
        assert result[key] == pytest.approx(0.0, abs=1e-9), key
    assert result["alignment"]["scale"] == pytest.approx(1.0)


@needs_kitti
def test_kitti_ground_truth_against_itself_scores_zero():
    result = evaluate_sequence(SHARED_POSES / "09.txt", SHARED_POSES / "09.txt").to_dict()
    assert result["segments"] > 900
    assert result["t_rel_percent"] == pytest.approx(0.0, abs=1e-9)
    assert result["r_rel_deg_per_100m"] == pytest.approx(0.0, abs=1e-9)


@needs_kitti
def test_constant_scale_error_on_a_kitti_path(tmp_path):
    frames, gt = read_poses(SHARED_POSES / "09.txt")
    scale = 0.8
    scaled = gt.copy()
    scaled[:, :3, 3] *= scale  # KITTI poses start at the identity, so this is a pure scale
    result_file = _write(tmp_path / "09.txt", scaled)

    # Independently: the segment error is |1 - s| * chord / length, no rotation error
    # (to 1e-6: the file's rotations, printed to 7 digits, are orthonormal only that far).
    dist = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))])
    expected = []
    for first in range(0, len(gt), 10):
        for length in SEGMENT_LENGTHS_M:
            later = [i for i in range(first, len(gt)) if dist[i] > dist[first] + length]
            if later:
                chord = np.linalg.norm(gt[later[0], :3, 3] - gt[first, :3, 3])
                expected.append((1 - scale) * chord / length)
    positions = np.linalg.norm(gt[:, :3, 3], axis=1)

    none = evaluate_sequence(SHARED_POSES / "09.txt", result_file).to_dict()
    assert none["segments"] == len(expected)
    assert none["t_rel_percent"] == pytest.approx(100 * np.mean(expected), rel=1e-6)
    assert none["r_rel_deg_per_100m"] == pytest.approx(0.0, abs=1e-7)
    assert none["ate_m"] == pytest.approx((1 - scale) * np.sqrt(np.mean(positions**2)), rel=1e-9)

    fitted = evaluate_sequence(
        SHARED_POSES / "09.txt", result_file, OdometryEvalConfig(alignment="scale")
    ).to_dict()
    assert fitted["alignment"]["scale"] == pytest.approx(1 / scale, rel=1e-9)
    assert fitted["t_rel_percent"] == pytest.approx(0.0, abs=1e-7)
    assert fitted["ate_m"] == pytest.approx(0.0, abs=1e-7)


def test_constant_yaw_bias_gives_r_rel_in_closed_form(tmp_path):
    frames, bias = 1001, 1e-3  # a straight 1000 m drive, 1 m a frame
    gt = _chain(_step(0.0, 1.0) for _ in range(frames - 1))
    estimate = _chain(_step(0.0, 1.0) @ _step(bias, 0.0) for _ in range(frames - 1))
    gt_file = _write(tmp_path / "gt.txt", gt)
    result = evaluate_sequence(gt_file, _write(tmp_path / "est.txt", estimate)).to_dict()

    # Path length after k frames is k m, so a segment of L m ends L + 1 frames later and
    # has turned (L + 1) * bias: its r_err is (L + 1) * bias / L.
    per_segment = [
        (length + 1) * bias / length
        for first in range(0, frames, 10)
        for length in SEGMENT_LENGTHS_M
        if first + length + 1 <= frames - 1
    ]
    assert result["segments"] == len(per_segment)
    assert result["r_rel_deg_per_100m"] == pytest.approx(
        100 * math.degrees(np.mean(per_segment)), rel=1e-9
    )
    for length in (100, 800):
        count = len([f for f in range(0, frames, 10) if f + length + 1 <= frames - 1])
        assert result["per_length"][str(length)]["segments"] == count
    # Each frame's relative motion differs from the truth by exactly the bias (to the
    # file's 9 significant digits).
    assert result["rpe_rot_deg"] == pytest.approx(math.degrees(bias), rel=1e-6)
    assert result["rpe_trans_m"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("alignment", ["none", "scale"])
def test_metrics_match_a_port_of_the_devkit_loops(tmp_path, alignment):
    gt = _as_written(_winding_drive(1200), tmp_path)
    estimate = _as_written(_noisy_estimate(gt), tmp_path)
    result = evaluate_sequence(
        _write(tmp_path / "gt.txt", gt),
        _write(tmp_path / "est.txt", estimate),
        OdometryEvalConfig(alignment=alignment),
    ).to_dict()
    if alignment == "scale":
        positions = estimate[:, :3, 3]
        s = (positions * gt[:, :3, 3]).sum() / (positions**2).sum()
        estimate = estimate.copy()
        estimate[:, :3, 3] *= s
    t_rel, r_rel, count = _devkit_reference(list(gt), dict(enumerate(estimate)))
    assert result["segments"] == count
    assert result["t_rel_percent"] == pytest.approx(t_rel, rel=1e-7)
    assert result["r_rel_deg_per_100m"] == pytest.approx(r_rel, rel=1e-6)
    assert result["t_rel_percent"] > 0.1


def test_frames_missing_from_the_result(tmp_path):
    gt = _as_written(_winding_drive(1200), tmp_path)
    estimate = _as_written(_noisy_estimate(gt), tmp_path)
    keep = np.sort(np.random.default_rng(5).choice(1200, size=900, replace=False))
    keep[0] = 0
    result_file = _write(tmp_path / "est.txt", estimate[keep], frames=keep)
    result = evaluate_sequence(_write(tmp_path / "gt.txt", gt), result_file).to_dict()

    t_rel, r_rel, count = _devkit_reference(
        list(gt), dict(zip(keep.tolist(), estimate[keep], strict=True))
    )
    assert result["segments"] == count
    assert result["segments_skipped_missing"] > 0
    assert result["t_rel_percent"] == pytest.approx(t_rel, rel=1e-7)
    assert result["r_rel_deg_per_100m"] == pytest.approx(r_rel, rel=1e-6)
    assert result["evaluated_frames"] == 900
    assert result["missing_frames"] == 300
    assert result["rpe_pairs"] == int((np.diff(keep) == 1).sum())


def test_both_trajectories_are_taken_relative_to_the_first_estimated_frame(tmp_path):
    gt = _winding_drive(600)
    offset = np.eye(4)
    offset[:3, :3] = _rot_x(0.3) @ _rot_y(1.0)
    offset[:3, 3] = [5.0, -2.0, 40.0]
    frames = np.arange(50, 600)
    result_file = _write(tmp_path / "est.txt", offset @ gt[frames], frames=frames)
    result = evaluate_sequence(_write(tmp_path / "gt.txt", gt), result_file).to_dict()
    assert result["ate_m"] == pytest.approx(0.0, abs=1e-6)
    assert result["t_rel_percent"] == pytest.approx(0.0, abs=1e-6)
    assert result["missing_frames"] == 50


def test_nan_poses_are_reported_and_left_out(tmp_path):
    gt = _winding_drive(700)
    estimate = _noisy_estimate(gt)
    broken = estimate.copy()
    broken[[100, 101, 350]] = np.nan
    gt_file = _write(tmp_path / "gt.txt", gt)
    result = evaluate_sequence(gt_file, _write(tmp_path / "nan.txt", broken)).to_dict()
    keep = np.setdiff1d(np.arange(700), [100, 101, 350])
    without = evaluate_sequence(
        gt_file, _write(tmp_path / "gaps.txt", estimate[keep], frames=keep)
    ).to_dict()
    assert result["nan_frames"] == [100, 101, 350]
    for key in ("t_rel_percent", "r_rel_deg_per_100m", "ate_m", "rpe_trans_m", "segments"):
        assert result[key] == without[key]
        assert math.isfinite(result[key])


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3)) * 10
    rotation = _rot_x(0.4) @ _rot_y(-1.1)
    truth = Similarity(2.5, rotation, np.array([1.0, -3.0, 7.0]))
    found = umeyama(points, truth.apply_to_points(points), with_scale=True)
    assert found.scale == pytest.approx(2.5, rel=1e-12)
    np.testing.assert_allclose(found.rotation, rotation, atol=1e-12)
    np.testing.assert_allclose(found.translation, [1.0, -3.0, 7.0], atol=1e-10)
    rigid = umeyama(
        points, Similarity(1.0, rotation, truth.translation).apply_to_points(points), False
    )
    assert rigid.scale == 1.0
    np.testing.assert_allclose(rigid.rotation, rotation, atol=1e-12)


def test_7dof_alignment_moves_poses_onto_the_truth():
    gt = _winding_drive(300)
    truth = Similarity(0.3, _rot_x(0.2) @ _rot_y(0.7), np.array([4.0, 1.0, -2.0]))
    estimate = truth.apply_to_poses(gt)
    found = fit_alignment(estimate[:, :3, 3], gt[:, :3, 3], "7dof")
    np.testing.assert_allclose(found.apply_to_poses(estimate), gt, atol=1e-9)
    assert found.scale == pytest.approx(1 / 0.3, rel=1e-9)


def test_7dof_evaluation_removes_a_scale_error(tmp_path):
    gt = _winding_drive(500)
    scaled = gt.copy()
    scaled[:, :3, 3] *= 3.0
    result = evaluate_sequence(
        _write(tmp_path / "gt.txt", gt),
        _write(tmp_path / "est.txt", scaled),
        OdometryEvalConfig(alignment="7dof"),
    ).to_dict()
    assert result["alignment"]["scale"] == pytest.approx(1 / 3.0, rel=1e-9)
    assert result["ate_m"] == pytest.approx(0.0, abs=1e-6)
    assert result["t_rel_percent"] == pytest.approx(0.0, abs=1e-6)


def test_alignment_needs_enough_positions():
    with pytest.raises(AlignmentError, match="at least 3"):
        fit_alignment(np.zeros((2, 3)), np.zeros((2, 3)), "7dof")
    with pytest.raises(AlignmentError, match="all zero"):
        fit_alignment(np.zeros((4, 3)), np.ones((4, 3)), "scale")


def test_malformed_result_line_names_file_and_line(tmp_path):
    gt = _write(tmp_path / "gt.txt", _winding_drive(20))
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 2 3\n")
    with pytest.raises(PoseFileError, match=r"bad\.txt:2:"):
        evaluate_sequence(gt, bad)


def test_result_longer_than_its_ground_truth_is_an_error(tmp_path):
    gt = _write(tmp_path / "gt.txt", _winding_drive(20))
    longer = _write(tmp_path / "long.txt", _winding_drive(25))
    with pytest.raises(TrajectoryError, match="longer than its ground truth"):
        evaluate_sequence(gt, longer)


def test_result_with_no_frame_in_common_is_an_error(tmp_path):
    gt = _write(tmp_path / "gt.txt", _winding_drive(20))
    nothing = _write(tmp_path / "nan.txt", np.full((20, 4, 4), np.nan))
    with pytest.raises(TrajectoryError, match="no finite pose in common"):
        evaluate_sequence(gt, nothing)
    sparse_gt = _write(tmp_path / "sparse.txt", _winding_drive(3), frames=np.array([0, 5, 9]))
    with pytest.raises(TrajectoryError, match=r"frames \[1, 2\] are not in"):
        evaluate_sequence(sparse_gt, _write(tmp_path / "three.txt", _winding_drive(3)))


def test_pooled_metrics_weight_every_segment_equally(tmp_path):
    long_gt, short_gt = _winding_drive(1200), _winding_drive(400)
    a = evaluate_sequence(
        _write(tmp_path / "ga.txt", long_gt), _write(tmp_path / "a.txt", _noisy_estimate(long_gt))
    )
    b = evaluate_sequence(
        _write(tmp_path / "gb.txt", short_gt),
        _write(tmp_path / "b.txt", _noisy_estimate(short_gt, seed=9)),
    )
    pooled = pooled_metrics([a, b])
    da, db = a.to_dict(), b.to_dict()
    weighted = (da["t_rel_percent"] * da["segments"] + db["t_rel_percent"] * db["segments"]) / (
        da["segments"] + db["segments"]
    )
    assert pooled["t_rel_percent"] == pytest.approx(weighted, rel=1e-12)
    frames = da["evaluated_frames"] + db["evaluated_frames"]
    ate = math.sqrt(
        (da["ate_m"] ** 2 * da["evaluated_frames"] + db["ate_m"] ** 2 * db["evaluated_frames"])
        / frames
    )
    assert pooled["ate_m"] == pytest.approx(ate, rel=1e-12)


def test_short_sequences_have_no_segments_and_say_so(tmp_path):
    gt = _write(tmp_path / "gt.txt", _winding_drive(50))
    result = evaluate_sequence(gt, gt).to_dict()
    assert result["segments"] == 0
    assert result["t_rel_percent"] is None
    assert result["ate_m"] == pytest.approx(0.0)


def test_pairing_files_and_folders(tmp_path):
    gt_dir, result_dir = tmp_path / "gt", tmp_path / "res"
    for name in ("09", "10"):
        _write(gt_dir / f"{name}.txt", _winding_drive(10))
    _write(result_dir / "09.txt", _winding_drive(10))
    _write(result_dir / "11.txt", _winding_drive(10))
    assert [p[0] for p in pair_sequence_files(gt_dir, result_dir)] == ["09"]
    assert pair_sequence_files(gt_dir, result_dir, ["9"])[0][1] == gt_dir / "09.txt"
    assert pair_sequence_files(gt_dir, result_dir / "09.txt")[0][0] == "09"
    with pytest.raises(TrajectoryError, match=r"\['10'\]"):
        pair_sequence_files(gt_dir, result_dir, ["10"])
    with pytest.raises(TrajectoryError, match="does not exist"):
        pair_sequence_files(tmp_path / "nowhere", result_dir)


def test_config_round_trip_and_unknown_keys():
    config = OdometryEvalConfig(alignment="7dof")
    assert OdometryEvalConfig.from_dict(config.to_dict()) == config
    with pytest.raises(TrajectoryError, match="speed"):
        OdometryEvalConfig.from_dict({"alignment": "none", "speed": 1})
    with pytest.raises(TrajectoryError, match="alignment"):
        OdometryEvalConfig(alignment="8dof")


def test_snippet_error_hand_worked():
    gt = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    est = np.array([[0.0, 0, 0], [1, 1, 0], [2, 0, 0]])
    # scale = (1 + 4) / (1 + 1 + 4) = 5/6; residuals (0,0), (-1/6, 5/6), (-1/3, 0)
    assert snippet_error(gt, est) == pytest.approx(math.sqrt(30 / 36) / 3, rel=1e-12)
    assert snippet_error(gt, est * 7.0) == pytest.approx(math.sqrt(30 / 36) / 3, rel=1e-12)


def test_snippet_ate_of_scaled_truth_is_zero_and_counts_snippets(tmp_path):
    gt = _winding_drive(100)
    scaled = gt.copy()
    scaled[:, :3, 3] *= 0.1
    gt_file = _write(tmp_path / "gt.txt", gt)
    result = snippet_ate(gt_file, _write(tmp_path / "s.txt", scaled)).to_dict()
    assert result["snippets"] == 96
    assert result["ate_mean_m"] == pytest.approx(0.0, abs=1e-12)

    keep = np.setdiff1d(np.arange(100), [50])
    gaps = snippet_ate(gt_file, _write(tmp_path / "g.txt", scaled[keep], frames=keep)).to_dict()
    assert gaps["snippets"] == 91
    assert gaps["snippets_skipped_missing"] == 5


def test_snippet_ate_mean_and_std_over_snippets(tmp_path):
    gt = _as_written(_winding_drive(60), tmp_path)
    estimate = _as_written(_noisy_estimate(gt), tmp_path)
    result = snippet_ate(_write(tmp_path / "gt.txt", gt), _write(tmp_path / "e.txt", estimate))
    expected = []
    for start in range(56):
        g = np.linalg.inv(gt[start]) @ gt[start : start + 5]
        e = np.linalg.inv(estimate[start]) @ estimate[start : start + 5]
        gp, ep = g[:, :3, 3], e[:, :3, 3]
        s = (gp * ep).sum() / (ep**2).sum()
        expected.append(math.sqrt(((ep * s - gp) ** 2).sum()) / 5)
    summary = result.to_dict()
    assert summary["ate_mean_m"] == pytest.approx(np.mean(expected), rel=1e-9)
    assert summary["ate_std_m"] == pytest.approx(np.std(expected), rel=1e-9)
    assert summary["ate_mean_m"] > 0
