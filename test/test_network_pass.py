"""Pipelined frames equal frame-by-frame ones, the stereo matching beside the network too."""

import queue
import threading
from dataclasses import replace

import numpy as np
import pytest
from vo_testkit import BASELINE, INTRINSICS, PERIOD_NS, START_NS, texture_frames, tiny_model

from sganvo_ros.vo.odometer import Odometer, OdometerConfig

FRAMES = texture_frames(9)
NOISE = np.random.default_rng(1).integers(0, 256, FRAMES[0][0].shape, np.uint8)
# frame 3's right image is noise: its stereo residual (0.16 against 0.08) loses tracking
LOST_AT = 3
CONFIG = OdometerConfig(lost_stereo_residual=0.12, reset_every=2)


def _frame(index: int) -> tuple:
    left, right = FRAMES[index]
    if index == LOST_AT:
        right = NOISE
    return left, right, INTRINSICS, START_NS + index * PERIOD_NS, BASELINE


def _same(actual, expected) -> None:
    assert len(actual) == len(expected)
    for a, e in zip(actual, expected, strict=True):
        assert a.lost_reason == e.lost_reason and a.hidden_reset == e.hidden_reset
        for name in ("t_odom_cam", "network_t_odom_cam", "depth", "step_covariance"):
            np.testing.assert_array_equal(getattr(a, name), getattr(e, name), err_msg=name)


def _stepped(indices, config=CONFIG) -> list:
    odometer = Odometer(tiny_model(), config)
    return [odometer.step(*_frame(i)) for i in indices]


def _pipelined(odometer: Odometer, indices) -> list:
    """Begin each frame before the one ahead of it is finished, as the node's threads do."""
    estimates, waiting = [], None
    for i in indices:
        begun = odometer.begin(*_frame(i))
        if waiting is not None:
            estimates.append(odometer.finish(waiting))
        waiting = begun
    return [*estimates, odometer.finish(waiting)]


@pytest.mark.parametrize("stereo_beside_network", [False, True])
def test_pipelined_frames_equal_stepped_ones_through_a_lost_frame_and_state_resets(
    stereo_beside_network,
):
    indices = range(len(FRAMES))
    expected = _stepped(indices)
    assert expected[LOST_AT].tracking_lost and not expected[LOST_AT + 1].tracking_lost
    assert any(e.hidden_reset for e in expected)
    config = replace(CONFIG, stereo_beside_network=stereo_beside_network)
    _same(_pipelined(Odometer(tiny_model(), config), indices), expected)


def test_matching_beside_the_network_gives_the_one_thread_odometer():
    beside = replace(CONFIG, stereo_beside_network=True)
    odometer = Odometer(tiny_model(), beside)
    _same([odometer.step(*_frame(i)) for i in range(len(FRAMES))], _stepped(range(len(FRAMES))))
    assert odometer._stereo_executor is not None  # the match was made in its thread


def test_a_frame_begun_and_never_finished_is_as_if_it_never_came():
    odometer = Odometer(tiny_model(), CONFIG)
    first = [odometer.step(*_frame(i)) for i in range(2)]
    odometer.begin(*_frame(2))  # dropped by the caller, as the node drops a duplicate stamp
    rest = [odometer.step(*_frame(i)) for i in range(4, 6)]
    _same([*first, *rest], _stepped([0, 1, 4, 5]))


def test_a_reset_between_begin_and_finish_makes_the_frame_a_first_frame():
    odometer = Odometer(tiny_model(), CONFIG)
    [odometer.step(*_frame(i)) for i in range(2)]
    begun = odometer.begin(*_frame(2))
    odometer.reset()
    _same([odometer.finish(begun), odometer.step(*_frame(4))], _stepped([2, 4]))


def test_a_reconfiguration_between_begin_and_finish_applies_to_the_frame():
    changed = OdometerConfig(lost_stereo_residual=0.12, reset_every=0)
    odometer = Odometer(tiny_model(), CONFIG)
    estimates = [odometer.step(*_frame(i)) for i in range(2)]
    begun = odometer.begin(*_frame(2))
    odometer.reconfigure(changed)
    estimates.append(odometer.finish(begun))

    reference = Odometer(tiny_model(), CONFIG)
    expected = [reference.step(*_frame(i)) for i in range(2)]
    reference.reconfigure(changed)
    expected.append(reference.step(*_frame(2)))
    assert expected[2].hidden_reset is False and _stepped(range(3))[2].hidden_reset is True
    _same(estimates, expected)


@pytest.mark.parametrize("ahead", [False, True])
def test_begin_in_one_thread_and_finish_in_another_give_the_stepped_trajectory(ahead):
    odometer = Odometer(tiny_model(), CONFIG)
    handoff: queue.Queue = queue.Queue(maxsize=1)

    def begin_all() -> None:
        for i in range(len(FRAMES)):
            handoff.put(odometer.begin(*_frame(i)))
            if ahead:  # as the node's network thread does once it has handed a frame on
                odometer.prepare_next()

    thread = threading.Thread(target=begin_all)
    thread.start()
    estimates = [odometer.finish(handoff.get(timeout=30)) for _ in FRAMES]
    thread.join(timeout=30)
    _same(estimates, _stepped(range(len(FRAMES))))


def test_the_recurrence_run_ahead_between_frames_gives_the_stepped_trajectory():
    odometer = Odometer(tiny_model(), CONFIG)
    estimates = []
    for i in range(len(FRAMES)):
        estimates.append(odometer.step(*_frame(i)))
        odometer.prepare_next()
    _same(estimates, _stepped(range(len(FRAMES))))


def test_a_frame_run_ahead_does_not_run_its_network_passes_again():
    odometer = Odometer(tiny_model(), CONFIG)
    odometer.step(*_frame(0))
    odometer.prepare_next()
    calls = {"top_down": 0, "bottom_up": 0}
    for name in calls:
        original = getattr(odometer.model, name)

        def counted(*args, _name=name, _original=original, **kwargs):
            calls[_name] += 1
            return _original(*args, **kwargs)

        setattr(odometer.model, name, counted)
    odometer.step(*_frame(1))  # its ConvLSTM states were made ahead
    assert calls == {"top_down": 0, "bottom_up": 0}
    odometer.step(*_frame(2))  # not run ahead: made when it begins, once each
    assert calls == {"top_down": 1, "bottom_up": 1}


def test_two_threads_asking_for_the_recurrence_ahead_get_one_result():
    odometer = Odometer(tiny_model(), CONFIG)
    pending = odometer.begin(*_frame(0)).ahead
    results: list = []
    threads = [
        threading.Thread(target=lambda: results.append(pending.hidden(False))) for _ in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=30)
    assert len(results) == 4 and all(r is results[0] for r in results)
