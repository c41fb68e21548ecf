"""The covariance gain and gap: the two-way disagreement, its median, and the odometer's use."""

import math

import numpy as np
import pytest
import torch
from vo_testkit import INTRINSICS, PERIOD_NS, START_NS, texture_frames, tiny_model

from sganvo_ros.geometry import pose_vec_to_mat
from sganvo_ros.vo.covariance_gain import (
    GAP_THRESHOLD,
    MIN_DISAGREEMENTS,
    DisagreementHistory,
    disagreement,
    gap_covariance,
    two_way_gap,
)
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

NARROW = 0.1  # m: fx * b 7 px m at the network size, so the default aligns both ways


def _transform(x, y, z, rx, ry, rz) -> np.ndarray:
    vector = torch.tensor([[x, y, z, rx, ry, rz]], dtype=torch.float64)
    return pose_vec_to_mat(vector)[0].numpy()


def test_the_disagreement_is_the_difference_normalised_by_both_covariances():
    forward = _transform(0.1, 0.0, 1.0, 0.0, 0.02, 0.0)
    assert disagreement(forward, np.eye(6), forward, np.eye(6)) == pytest.approx(0.0, abs=1e-20)
    # 3 cm further and a turn of 2 mrad about y, each axis with variances 1e-4 and 1e-6 a side
    backward = _transform(0.1, 0.0, 0.97, 0.0, 0.018, 0.0)
    variances = np.array([1e-4] * 3 + [1e-6] * 3)
    covariance = np.diag(variances)
    expected = (0.03**2 / 2e-4 + 0.002**2 / 2e-6) / 6
    assert disagreement(forward, covariance, backward, covariance) == pytest.approx(expected)
    # symmetric in the two, and a covariance twice as large halves it
    assert disagreement(backward, covariance, forward, covariance) == pytest.approx(expected)
    doubled = disagreement(forward, 2 * covariance, backward, 2 * covariance)
    assert doubled == pytest.approx(expected / 2)
    assert disagreement(forward, np.zeros((6, 6)), backward, np.zeros((6, 6))) == math.inf


def test_the_gap_is_the_difference_in_the_covariance_convention():
    forward = _transform(0.1, 0.0, 1.0, 0.0, 0.02, 0.0)
    backward = _transform(0.1, 0.01, 0.97, 0.0, 0.018, 0.0)
    gap = two_way_gap(forward, backward)
    np.testing.assert_allclose(gap[:3], [0.0, -0.01, 0.03], atol=1e-12)
    np.testing.assert_allclose(gap[3:], [0.0, 0.002, 0.0], atol=1e-9)
    np.testing.assert_allclose(two_way_gap(backward, forward), -gap, atol=1e-12)


def test_a_frame_takes_in_its_gap_only_beyond_the_threshold():
    forward = _transform(0.1, 0.0, 1.0, 0.0, 0.02, 0.0)
    backward = _transform(0.1, 0.01, 0.97, 0.0, 0.018, 0.0)
    gap = two_way_gap(forward, backward)
    expected = np.outer(gap, gap) / 4.0  # the midpoint carries half of the gap
    motions = (forward, backward)
    np.testing.assert_allclose(
        gap_covariance(*motions, GAP_THRESHOLD + 0.1, GAP_THRESHOLD), expected
    )
    np.testing.assert_allclose(gap_covariance(*motions, math.inf, GAP_THRESHOLD), expected)
    assert gap_covariance(*motions, GAP_THRESHOLD, GAP_THRESHOLD) is None  # within the bound
    assert gap_covariance(*motions, math.nan, GAP_THRESHOLD) is None
    assert gap_covariance(*motions, 1e6, 0.0) is None  # off
    # chi-square's 99 % point of 6 degrees of freedom, over 6
    assert GAP_THRESHOLD == pytest.approx(16.812 / 6, abs=1e-3)


def test_the_gain_is_the_running_median_over_the_reference_never_below_one():
    history = DisagreementHistory()
    for _ in range(MIN_DISAGREEMENTS - 1):
        history.record(4.0, window=100)
    assert history.gain(1.0) == 1.0  # too few yet
    history.record(4.0, window=100)
    assert history.gain(1.0) == pytest.approx(4.0)
    assert history.gain(8.0) == 1.0  # a camera calmer than the calibration's keeps its factors
    assert history.gain(0.0) == 1.0  # off
    history.record(math.inf, window=100)  # a singular covariance is left out
    history.record(math.nan, window=100)
    assert len(history.values) == MIN_DISAGREEMENTS
    for _ in range(MIN_DISAGREEMENTS):
        history.record(1.0, window=MIN_DISAGREEMENTS)  # the window forgets the first ones
    assert history.values == [1.0] * MIN_DISAGREEMENTS
    assert history.gain(0.5) == pytest.approx(2.0)


def _run(config: OdometerConfig, frames) -> list:
    odometer = Odometer(tiny_model(), config)
    return [
        odometer.step(left, right, INTRINSICS, START_NS + i * PERIOD_NS, NARROW)
        for i, (left, right) in enumerate(frames)
    ]


def _both_ways(**settings) -> OdometerConfig:
    """Every frame aligned both ways against the frame before it.

    Under semi-global matches, dense on these small frames, so that every alignment is kept.
    """
    return OdometerConfig(
        alignment_directions="both",
        alignment_matcher="same",
        keyframe_max_flow_px=0.0,
        **settings,
    )


def test_the_odometer_multiplies_an_alignments_covariance_by_the_gain_and_not_the_motion():
    frames = texture_frames(MIN_DISAGREEMENTS + 4)
    base = _both_ways(covariance_gap_threshold=0.0)  # the gain alone
    off = _run(OdometerConfig(**{**base.to_dict(), "covariance_gain_reference": 0.0}), frames)
    reference = 1e-6  # far below these frames' disagreements: the gain is large
    on = _run(OdometerConfig(**{**base.to_dict(), "covariance_gain_reference": reference}), frames)
    history = DisagreementHistory()
    for plain, gained in zip(off[1:], on[1:], strict=True):
        assert gained.covariance_source == plain.covariance_source == "alignment"
        np.testing.assert_array_equal(gained.t_prev_cur, plain.t_prev_cur)
        assert gained.two_way_disagreement == pytest.approx(plain.two_way_disagreement)
        assert plain.covariance_gain == 1.0
        history.record(gained.two_way_disagreement, base.covariance_gain_window)
        assert gained.covariance_gain == pytest.approx(history.gain(reference))
        np.testing.assert_allclose(
            gained.step_covariance, gained.covariance_gain * plain.step_covariance, rtol=1e-9
        )
        for term, plain_term in zip(
            gained.step_covariance_terms, plain.step_covariance_terms, strict=True
        ):
            np.testing.assert_allclose(term, gained.covariance_gain * plain_term, rtol=1e-9)
    assert on[-1].covariance_gain > 10.0
    assert on[MIN_DISAGREEMENTS - 1].covariance_gain == 1.0  # nine disagreements so far
    # the pose covariance composes the gained steps
    assert np.trace(on[-1].pose_covariance) > 10.0 * np.trace(off[-1].pose_covariance)


def test_a_frame_whose_directions_disagree_adds_its_gap_to_its_covariance_not_its_terms():
    frames = texture_frames(MIN_DISAGREEMENTS)
    base = _both_ways(covariance_gain_reference=0.0)  # the gap alone
    off = _run(OdometerConfig(**{**base.to_dict(), "covariance_gap_threshold": 0.0}), frames)
    disagreements = sorted(e.two_way_disagreement for e in off if e.two_way_disagreement)
    assert len(disagreements) >= 5
    threshold = disagreements[len(disagreements) // 2]  # half the frames pass it
    on = _run(OdometerConfig(**{**base.to_dict(), "covariance_gap_threshold": threshold}), frames)
    passed = 0
    for plain, gapped in zip(off[1:], on[1:], strict=True):
        assert plain.gap_covariance is None
        np.testing.assert_array_equal(gapped.t_prev_cur, plain.t_prev_cur)
        for term, plain_term in zip(
            gapped.step_covariance_terms, plain.step_covariance_terms, strict=True
        ):
            np.testing.assert_array_equal(term, plain_term)
        assert gapped.two_way_disagreement == plain.two_way_disagreement
        if gapped.two_way_disagreement is None or gapped.two_way_disagreement <= threshold:
            assert gapped.gap_covariance is None
            np.testing.assert_array_equal(gapped.step_covariance, plain.step_covariance)
            continue
        passed += 1
        gap = gapped.gap_covariance
        assert np.linalg.matrix_rank(gap, tol=1e-12 * np.trace(gap)) == 1
        assert np.trace(gap) > 0.0
        np.testing.assert_allclose(
            gapped.step_covariance, plain.step_covariance + gap, rtol=1e-9, atol=1e-15
        )
    assert passed >= 2


def test_a_step_aligned_one_way_has_no_disagreement():
    estimates = _run(OdometerConfig(alignment_directions="forward"), texture_frames(4))
    assert all(e.two_way_disagreement is None and e.covariance_gain == 1.0 for e in estimates)
    assert all(e.gap_covariance is None for e in estimates)


@pytest.mark.parametrize(
    ("field", "value"),
    [("covariance_gain_reference", -1.0), ("covariance_gain_reference", math.inf),
     ("covariance_gain_window", 0), ("covariance_gain_window", 2.5),
     ("covariance_gap_threshold", -1.0), ("covariance_gap_threshold", math.nan)],
)  # fmt: skip
def test_the_gains_settings_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        OdometerConfig(**{field: value})
