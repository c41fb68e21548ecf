"""Eigen-protocol depth metrics against hand-worked values, and the map loaders."""

import math

import cv2
import numpy as np
import pytest

from sganvo_ros.evaluate.depth import (
    DepthEvalConfig,
    DepthEvalError,
    DepthMaps,
    depth_errors,
    evaluate_depth,
    evaluate_depth_map,
    garg_crop_mask,
)

NO_CROP = DepthEvalConfig(garg_crop=False)


def test_metrics_hand_worked():
    # gt 0 (no depth) and 90 (beyond 80 m) are left out; pred 100 is clamped to 80.
    gt = np.array([[2.0, 4.0, 8.0], [0.0, 90.0, 50.0]])
    pred = np.array([[1.0, 4.0, 10.0], [3.0, 7.0, 100.0]])
    result = evaluate_depth_map(gt, pred, NO_CROP)
    # Valid pairs (gt, pred): (2, 1), (4, 4), (8, 10), (50, 80).
    assert result.pixels == 4
    m = result.metrics
    assert m["abs_rel"] == pytest.approx((1 / 2 + 0 + 2 / 8 + 30 / 50) / 4)
    assert m["sq_rel"] == pytest.approx((1 / 2 + 0 + 4 / 8 + 900 / 50) / 4)
    assert m["rmse"] == pytest.approx(math.sqrt((1 + 0 + 4 + 900) / 4))
    logs = [math.log(2), 0.0, math.log(0.8), math.log(50 / 80)]
    assert m["rmse_log"] == pytest.approx(math.sqrt(sum(x * x for x in logs) / 4))
    # Ratios 2, 1, 1.25 (not below 1.25: the test is strict) and 1.6.
    assert m["a1"] == pytest.approx(1 / 4)
    assert m["a2"] == pytest.approx(2 / 4)  # 1.5625: 1 and 1.25
    assert m["a3"] == pytest.approx(3 / 4)  # 1.953: also 1.6


def test_predictions_below_the_cap_are_clamped():
    gt = np.array([[0.5, 1.0]])
    pred = np.array([[0.0, -3.0]])
    result = evaluate_depth_map(gt, pred, DepthEvalConfig(min_depth_m=0.1, garg_crop=False))
    assert result.metrics["abs_rel"] == pytest.approx(((0.5 - 0.1) / 0.5 + (1 - 0.1) / 1) / 2)


def test_garg_crop_box():
    mask = garg_crop_mask(375, 1242)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (153, 371, 44, 1197)
    gt = np.full((375, 1242), 10.0)
    pred = np.full((375, 1242), 10.0)
    pred[0, 0] = 20.0  # outside the crop
    assert evaluate_depth_map(gt, pred, DepthEvalConfig()).metrics["abs_rel"] == 0.0
    assert evaluate_depth_map(gt, pred, NO_CROP).metrics["abs_rel"] > 0.0


def test_median_scaling_removes_a_scale_error():
    gt = np.random.default_rng(0).uniform(2, 60, size=(20, 30))
    config = DepthEvalConfig(garg_crop=False, median_scaling=True)
    scaled = evaluate_depth_map(gt, gt * 0.5, config)
    assert scaled.ratio == pytest.approx(2.0)
    assert scaled.metrics["abs_rel"] == pytest.approx(0.0, abs=1e-12)
    assert evaluate_depth_map(gt, gt * 0.5, NO_CROP).metrics["abs_rel"] == pytest.approx(0.5)


def test_images_are_averaged_not_pixels(tmp_path):
    gt_b = np.zeros((2, 2))
    gt_b[0, 0] = 10.0
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    np.save(tmp_path / "gt" / "a.npy", np.full((2, 2), 10.0))
    np.save(tmp_path / "gt" / "b.npy", gt_b)
    np.save(tmp_path / "pred" / "a.npy", np.full((2, 2), 10.0))
    np.save(tmp_path / "pred" / "b.npy", np.full((2, 2), 12.0))
    evaluation = evaluate_depth(DepthMaps(tmp_path / "gt"), DepthMaps(tmp_path / "pred"), NO_CROP)
    # Image a: 0; image b: one pixel at 0.2. Per-pixel pooling would give 0.04.
    assert evaluation.metrics()["abs_rel"] == pytest.approx(0.1)
    assert [i.pixels for i in evaluation.images] == [4, 1]


def test_prediction_is_resized_to_the_ground_truth():
    gt = np.full((8, 12), 5.0)
    result = evaluate_depth_map(gt, np.full((4, 6), 5.0, dtype=np.float32), NO_CROP)
    assert result.pixels == 96
    assert result.metrics["rmse"] == pytest.approx(0.0, abs=1e-6)


def test_depth_errors_of_a_perfect_prediction():
    depths = np.array([1.0, 5.0, 70.0])
    errors = depth_errors(depths, depths)
    assert errors["abs_rel"] == 0.0 and errors["rmse_log"] == 0.0 and errors["a1"] == 1.0


def test_kitti_pngs_read_as_metres_and_8_bit_ones_are_refused(tmp_path):
    (tmp_path / "gt").mkdir()
    raw = np.array([[0, 256, 512 + 128]], dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "gt" / "d.png"), raw)
    np.testing.assert_allclose(DepthMaps(tmp_path / "gt").read("d"), [[0.0, 1.0, 2.5]])
    cv2.imwrite(str(tmp_path / "gt" / "eight.png"), np.zeros((2, 2), dtype=np.uint8))
    with pytest.raises(ValueError, match="eight.png: .*16-bit"):
        DepthMaps(tmp_path / "gt").read("eight")


def test_loaders_folder_npz_and_stacked_npy(tmp_path):
    (tmp_path / "png").mkdir()
    cv2.imwrite(str(tmp_path / "png" / "0000.png"), np.full((3, 4), 2560, dtype=np.uint16))
    folder = DepthMaps(tmp_path / "png")
    assert folder.names == ["0000"]
    assert folder.read("0000")[0, 0] == 10.0
    np.savez(tmp_path / "keys.npz", a=np.ones((3, 4)), b=np.ones((3, 4)))
    assert DepthMaps(tmp_path / "keys.npz").names == ["a", "b"]
    np.savez(tmp_path / "stacked.npz", data=np.ones((2, 3, 4)))
    np.save(tmp_path / "stacked.npy", np.ones((2, 3, 4)))
    assert DepthMaps(tmp_path / "stacked.npz").names == ["0", "1"]
    assert DepthMaps(tmp_path / "stacked.npy").read("1").shape == (3, 4)


def test_pickled_npz_is_refused(tmp_path):
    ragged = np.empty(2, dtype=object)
    ragged[0], ragged[1] = np.ones((2, 2)), np.ones((3, 3))
    np.savez(tmp_path / "gt_depths.npz", data=ragged)
    with pytest.raises(DepthEvalError, match="gt_depths.npz: cannot load without pickle"):
        DepthMaps(tmp_path / "gt_depths.npz")


@pytest.mark.parametrize(
    ("name", "data", "words"),
    [
        ("cut.npz", b"PK\x03\x04" + bytes(40), r"damaged \(BadZipFile"),
        ("noise.npz", bytes(range(64)), "not an .npy or .npz file"),
        ("cut.npy", b"\x93NUMPY\x01\x00" + bytes(20), "damaged"),
    ],
    ids=["cut-npz", "noise-npz", "cut-npy"],
)
def test_damaged_numpy_files_name_the_file(tmp_path, name, data, words):
    """A corrupt .npz used to escape as a BadZipFile traceback."""
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(DepthEvalError, match=words) as err:
        DepthMaps(path)
    assert str(path) in str(err.value)


def test_damaged_npy_in_a_folder_names_the_file(tmp_path):
    (tmp_path / "pred").mkdir()
    (tmp_path / "pred" / "a.npy").write_bytes(b"garbage")
    with pytest.raises(DepthEvalError, match=r"pred/a\.npy: not an \.npy"):
        DepthMaps(tmp_path / "pred").read("a")


def test_non_finite_prediction_names_its_file(tmp_path):
    np.savez(tmp_path / "gt.npz", a=np.ones((3, 4)))
    np.savez(tmp_path / "pred.npz", a=np.full((3, 4), np.nan))
    with pytest.raises(DepthEvalError, match=r"pred\.npz\[a\]: 12 non-finite depths"):
        evaluate_depth(DepthMaps(tmp_path / "gt.npz"), DepthMaps(tmp_path / "pred.npz"), NO_CROP)


def test_non_finite_ground_truth_is_no_depth(tmp_path):
    gt = np.full((3, 4), 2.0)
    gt[0] = np.nan
    result = evaluate_depth_map(gt, np.full((3, 4), 2.0), NO_CROP)
    assert result.pixels == 8 and result.metrics["abs_rel"] == 0.0


def test_missing_predictions_and_bad_values_are_errors(tmp_path):
    np.savez(tmp_path / "gt.npz", a=np.ones((3, 4)), b=np.ones((3, 4)))
    np.savez(tmp_path / "pred.npz", a=np.ones((3, 4)))
    with pytest.raises(DepthEvalError, match="1 ground-truth maps .* no prediction .*: b"):
        evaluate_depth(DepthMaps(tmp_path / "gt.npz"), DepthMaps(tmp_path / "pred.npz"))
    with pytest.raises(DepthEvalError, match="prediction x: 1 non-finite"):
        evaluate_depth_map(np.ones((2, 2)), np.array([[1, np.nan], [1, 1]]), NO_CROP, "x")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DepthEvalError, match="no depth maps"):
        DepthMaps(tmp_path / "empty")


def test_config_round_trip_and_unknown_keys():
    config = DepthEvalConfig(median_scaling=True)
    assert DepthEvalConfig.from_dict(config.to_dict()) == config
    with pytest.raises(DepthEvalError, match="crop"):
        DepthEvalConfig.from_dict({"crop": "garg"})
    with pytest.raises(DepthEvalError, match="min_depth_m"):
        DepthEvalConfig(min_depth_m=90.0)
