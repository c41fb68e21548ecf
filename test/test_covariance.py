"""The motion covariance: its maps checked against sampled errors, NEES, covariance.txt."""

import cv2
import numpy as np
import pytest

from sganvo_ros.covariance_file import CovarianceFileError, read_covariances, write_covariances
from sganvo_ros.evaluate.consistency import CHI2_95, CovarianceConsistency, motion_error, nees
from sganvo_ros.ros.conversion import FORWARD_OPTICAL_ROTATION
from sganvo_ros.vo.covariance import (
    StereoNoise,
    alignment_covariance,
    calibrated_covariance,
    compose_covariance,
    conjugate_covariance,
    disparity_noise_gain,
    skew,
)

RNG = np.random.default_rng(11)
SAMPLES = 20000


def _transform(rotation_vector, translation):
    transform = np.eye(4)
    transform[:3, :3] = cv2.Rodrigues(np.asarray(rotation_vector, dtype=np.float64))[0]
    transform[:3, 3] = translation
    return transform


def _random_covariance(scale):
    root = RNG.normal(size=(6, 6)) * scale
    return root @ root.T + 1e-3 * scale**2 * np.eye(6)


def _perturbed(transform, error):
    """Return the transform whose error against ``transform`` is ``error``."""
    out = transform.copy()
    out[:3, 3] = transform[:3, 3] + error[:3]
    out[:3, :3] = cv2.Rodrigues(error[3:])[0] @ transform[:3, :3]
    return out


def _sampled_covariance(errors):
    return errors.T @ errors / len(errors)


def _assert_close_covariance(sampled, expected, tolerance=0.05):
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    np.testing.assert_allclose(sampled / scale, expected / scale, atol=tolerance)


STEP = _transform([0.02, -0.15, 0.01], [0.3, -0.05, 1.2])


def test_alignment_covariance_is_that_of_the_left_perturbation_it_comes_from():
    normal_matrix = np.linalg.inv(_random_covariance(1e-3))
    perturbations = RNG.multivariate_normal(np.zeros(6), np.linalg.inv(normal_matrix), SAMPLES)
    errors = []
    for rho_phi in perturbations:  # the refinement's update: exp([rho, phi]) T
        update = _transform(rho_phi[3:], rho_phi[:3])
        errors.append(motion_error(update @ STEP, STEP))
    expected = alignment_covariance(normal_matrix, 1.0, STEP)
    _assert_close_covariance(_sampled_covariance(np.array(errors)), expected)


def test_alignment_covariance_scales_and_adds_the_depths_term_in_the_same_axes():
    normal_matrix = np.linalg.inv(_random_covariance(1e-3))
    sensitivity = np.linalg.inv(_random_covariance(1e-2))
    base = alignment_covariance(normal_matrix, 2.0, STEP)
    both = alignment_covariance(
        normal_matrix, 2.0, STEP, 25.0, depth_sensitivity=sensitivity, disparity_variance=0.3
    )
    inverse = np.linalg.inv(normal_matrix)
    depth_alone = alignment_covariance(np.linalg.inv(inverse @ sensitivity @ inverse), 0.3, STEP)
    np.testing.assert_allclose(both, 25.0 * base + depth_alone, rtol=1e-9, atol=1e-18)


def test_decorrelation_adds_each_axis_its_own_share_and_caps_the_correlations():
    """A nearly degenerate pair of axes (a ridge) keeps its variances but not its certainty."""
    ridge = np.eye(6) * 1e-4
    ridge[0, 4] = ridge[4, 0] = 0.99999e-4  # tx and ry almost the same motion
    photometric, depth, offset = ridge, _random_covariance(1e-6), _random_covariance(1e-5)
    plain = calibrated_covariance(photometric, depth, offset, 2.0, StereoNoise(0.5, 0.2, 0.0))
    expected = 2.0 * photometric + 0.25 * depth + 0.04 * offset
    np.testing.assert_allclose(plain, expected, rtol=1e-12)
    noise = StereoNoise(0.5, 0.2, decorrelation=0.1)
    decorrelated = calibrated_covariance(photometric, depth, offset, 2.0, noise)
    off_diagonal = ~np.eye(6, dtype=bool)
    np.testing.assert_allclose(decorrelated[off_diagonal], plain[off_diagonal], rtol=1e-12)
    np.testing.assert_allclose(np.diag(decorrelated), 1.1 * np.diag(plain), rtol=1e-12)
    stddev = np.sqrt(np.diag(decorrelated))
    correlation = decorrelated / np.outer(stddev, stddev)
    assert np.abs(correlation[off_diagonal]).max() <= 1 / 1.1 + 1e-12
    # the ridge's thin direction, the one a filter would trust most, widens many times over
    thin = np.array([1, 0, 0, 0, -1, 0]) / np.sqrt(2)
    assert thin @ decorrelated @ thin > 100 * (thin @ plain @ thin)
    stacked = calibrated_covariance(
        *(np.stack([term] * 3) for term in (photometric, depth, offset)), 2.0, noise
    )
    np.testing.assert_allclose(stacked, np.stack([decorrelated] * 3), rtol=1e-12)


def test_composed_covariance_is_that_of_the_composed_transform():
    t_a_b = _transform([0.1, 0.4, -0.2], [5.0, -1.0, 20.0])
    cov_ab, cov_bc = _random_covariance(1e-3), _random_covariance(1e-3)
    errors_ab = RNG.multivariate_normal(np.zeros(6), cov_ab, SAMPLES)
    errors_bc = RNG.multivariate_normal(np.zeros(6), cov_bc, SAMPLES)
    truth = t_a_b @ STEP
    errors = [
        motion_error(_perturbed(t_a_b, e_ab) @ _perturbed(STEP, e_bc), truth)
        for e_ab, e_bc in zip(errors_ab, errors_bc, strict=True)
    ]
    expected = compose_covariance(cov_ab, t_a_b, cov_bc, STEP)
    _assert_close_covariance(_sampled_covariance(np.array(errors)), expected)


def test_conjugated_covariance_is_that_of_the_body_the_camera_is_mounted_on():
    t_base_cam = _transform([0.0, 0.0, 0.0], [1.5, 0.2, 1.1])
    t_base_cam[:3, :3] = FORWARD_OPTICAL_ROTATION
    covariance = _random_covariance(1e-3)
    inverse = np.linalg.inv(t_base_cam)
    truth = t_base_cam @ STEP @ inverse
    errors = [
        motion_error(t_base_cam @ _perturbed(STEP, e) @ inverse, truth)
        for e in RNG.multivariate_normal(np.zeros(6), covariance, SAMPLES)
    ]
    expected = conjugate_covariance(covariance, STEP, t_base_cam)
    _assert_close_covariance(_sampled_covariance(np.array(errors)), expected)


def test_a_camera_mounted_at_the_base_origin_only_turns_the_axes():
    t_base_cam = np.eye(4)
    t_base_cam[:3, :3] = FORWARD_OPTICAL_ROTATION
    covariance = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    moved = conjugate_covariance(covariance, STEP, t_base_cam)
    # optical z (forward, variance 3) becomes base x
    np.testing.assert_allclose(np.diag(moved), [3.0, 1.0, 2.0, 6.0, 4.0, 5.0])


def test_the_disparity_noise_grows_as_the_enlargement_squared_and_never_falls():
    """A view no larger than the camera keeps the calibrated noise; an enlarged one loses."""
    assert disparity_noise_gain(0.49) == disparity_noise_gain(1.0) == 1.0
    assert disparity_noise_gain(1.3) == pytest.approx(1.69)
    assert disparity_noise_gain(2.0) == pytest.approx(4.0)


def test_skew_is_the_cross_product():
    a, b = RNG.normal(size=3), RNG.normal(size=3)
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b))


def _consistency(covariance, reported, samples=4000):
    consistency = CovarianceConsistency.empty()
    for error in RNG.multivariate_normal(np.zeros(6), covariance, samples):
        consistency.add(_perturbed(STEP, error), STEP, reported)
    return consistency.to_dict()


def test_nees_of_errors_drawn_from_their_covariance_is_one():
    covariance = _random_covariance(1e-2)
    result = _consistency(covariance, covariance)
    for part in ("full", "translation", "rotation"):
        assert 0.9 < result[part]["mean_nees"] < 1.1, result
        assert 0.93 < result[part]["inside_95"] < 0.97, result


def test_nees_shows_a_covariance_four_times_too_small_or_large():
    covariance = _random_covariance(1e-2)
    assert 3.5 < _consistency(covariance, covariance / 4)["full"]["mean_nees"] < 4.5
    assert 0.2 < _consistency(covariance, covariance * 4)["full"]["mean_nees"] < 0.3


def test_a_singular_covariance_scores_inf_and_is_counted():
    consistency = CovarianceConsistency.empty()
    consistency.add(_perturbed(STEP, np.full(6, 1e-3)), STEP, np.zeros((6, 6)))
    consistency.skip("first")
    result = consistency.to_dict()
    assert result["full"]["mean_nees"] == np.inf and result["full"]["singular"] == 1
    assert result["unscored"] == {"first": 1, "lost": 0}
    assert nees(np.ones(6), np.eye(6)) == pytest.approx(1.0)
    assert CHI2_95[6] == pytest.approx(12.5916, abs=1e-4)


def test_covariance_file_round_trips_in_both_forms(tmp_path):
    covariances = np.stack([_random_covariance(1e-3) for _ in range(4)])
    covariances[0] = 0.0
    write_covariances(tmp_path / "plain.txt", covariances)
    frames, read = read_covariances(tmp_path / "plain.txt")
    assert list(frames) == [0, 1, 2, 3]
    np.testing.assert_allclose(read, covariances, rtol=1e-12)
    write_covariances(tmp_path / "indexed.txt", covariances, np.array([0, 2, 5, 6]))
    frames, read = read_covariances(tmp_path / "indexed.txt")
    assert list(frames) == [0, 2, 5, 6]
    np.testing.assert_allclose(read, covariances, rtol=1e-12)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no covariances"),
        ("1 2 3\n", "expected 36 numbers"),
        (" ".join(["x"] * 36) + "\n", "not a number"),
        (" ".join(["nan"] * 36) + "\n", "must be finite"),
    ],
)
def test_a_bad_covariance_file_is_one_line_naming_it(tmp_path, text, message):
    path = tmp_path / "covariance.txt"
    path.write_text(text)
    with pytest.raises(CovarianceFileError, match=message) as raised:
        read_covariances(path)
    assert str(path) in str(raised.value) and "\n" not in str(raised.value)
