"""vo_node's health: the /diagnostics level and first reason of each condition, on a fake clock."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from sganvo_ros.ros.node_settings import NodeSettings
from sganvo_ros.ros.node_status import RECENT_S, NodeStatus, diagnostic_status
from sganvo_ros.vo.odometer import OdometryEstimate

SETTINGS = NodeSettings()


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def estimate(stereo=0.08, photometric=0.03, lost_reason=None) -> OdometryEstimate:
    eye, zeros = np.eye(4), np.zeros((6, 6))
    return OdometryEstimate(
        index=0,
        stamp_ns=1,
        t_odom_cam=eye,
        t_prev_cur=eye,
        dt_s=0.1,
        depth=np.ones((2, 2), np.float32),
        intrinsics=np.eye(3),
        input_crop=(0, 0, 2, 2),
        stereo_residual=stereo,
        photometric_residual=photometric,
        lost_reason=lost_reason,
        stereo_measured=0.5,
        step_covariance=zeros,
        covariance_source="alignment",
        step_covariance_terms=(np.eye(6), np.zeros((6, 6))),
        pose_covariance=zeros,
        hidden_reset=False,
        network_t_prev_cur=eye,
        network_t_odom_cam=eye,
        network_depth=np.ones((2, 2), np.float32),
    )


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def status(clock):
    return NodeStatus(warn_period_s=5.0, clock=clock)


def health(status, settings=SETTINGS) -> DiagnosticStatus:
    return diagnostic_status(status.values(), status.problems(settings, str), "vo: vo", "cam")


def track(status, clock, frames=1, **kwargs) -> None:
    for _ in range(frames):
        clock.now += 0.1
        status.pair_formed("camera_left")
        status.processed(0.05, estimate(**kwargs))


def test_frames_that_track_are_ok(status, clock):
    track(status, clock, 5)
    result = health(status)
    assert result.level == DiagnosticStatus.OK
    assert result.message == "tracking: 5 frames processed, 0 dropped, 0 failed, 0 lost"
    assert (result.name, result.hardware_id) == ("vo: vo", "cam")
    values = {kv.key: kv.value for kv in result.values}
    assert values["stereo_residual"] == "0.080" and values["drop_rate"] == "0.000"
    assert values["photometric_residual"] == "0.030" and status.camera_frame == "camera_left"


def test_no_pair_yet_warns_after_stale_input_s(status, clock):
    clock.now += 0.9
    assert health(status).level == DiagnosticStatus.OK
    clock.now += 0.2
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    assert result.message == "no stereo pair yet on left/image_rect and right/image_rect"


def test_stale_input_warns_and_clears_when_pairs_come_back(status, clock):
    track(status, clock)
    clock.now += 1.5
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    assert result.message == "input stale: no stereo pair for 1.5 s (stale_input_s 1)"
    longer = NodeSettings(stale_input_s=2.0)
    assert health(status, longer).level == DiagnosticStatus.OK
    track(status, clock)
    assert health(status).level == DiagnosticStatus.OK


def test_waiting_for_camera_info_warns_first(status, clock):
    status.pair_formed("camera_left")
    status.waiting_for_camera_info(True)
    for _ in range(3):
        status.count("dropped_no_camera_info")
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    assert result.message == "waiting for CameraInfo on left/camera_info and right/camera_info"
    status.waiting_for_camera_info(False)
    assert health(status).message.startswith("100% of the input of the last 10 s dropped")


def test_lost_tracking_warns_until_a_frame_tracks(status, clock):
    track(status, clock, 3)
    reason = "photometric residual 0.350 > lost_photometric_residual 0.2"
    track(status, clock, lost_reason=reason)
    status.count("lost_frames")
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    assert result.message == f"tracking lost: {reason}"
    track(status, clock)
    result = health(status)
    assert result.level == DiagnosticStatus.OK and result.message.endswith("1 lost")


def test_a_high_stereo_residual_warns(status, clock):
    track(status, clock, stereo=0.25)
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    assert result.message == "stereo residual 0.250 > warn_stereo_residual 0.2"
    assert health(status, NodeSettings(warn_stereo_residual=0.3)).level == DiagnosticStatus.OK


def test_the_drop_rate_of_the_recent_input_warns(status, clock):
    track(status, clock, 4)
    for _ in range(5):
        status.count("dropped_busy")
    assert health(status).level == DiagnosticStatus.WARN  # 5 of 9
    assert health(status).message == (
        "56% of the input of the last 10 s dropped (warn_drop_rate 0.5)"
    )
    assert health(status, NodeSettings(warn_drop_rate=0.6)).level == DiagnosticStatus.OK
    clock.now += RECENT_S + 0.5  # the drops leave the window; frames keep coming
    track(status, clock, 2)
    assert health(status).level == DiagnosticStatus.OK
    assert status.values()["dropped"] == 5


def test_a_failed_frame_warns_for_a_while(status, clock):
    track(status, clock)
    status.reject("failed_frames", "frame at 7 ns gave a non-finite motion or depth")
    result = health(status)
    assert result.level == DiagnosticStatus.WARN
    text = "frame at 7 ns gave a non-finite motion or depth"
    assert result.message == f"frame failed 0 s ago: {text}"
    clock.now += RECENT_S + 0.5
    track(status, clock)
    assert health(status).level == DiagnosticStatus.OK


def test_an_internal_error_is_an_error_first_and_clears_after_a_while(status, clock):
    track(status, clock, stereo=0.25)  # a warning as well
    status.reject("internal_errors", "KeyError: 'x'")
    clock.now += 2.0
    track(status, clock, stereo=0.25)
    result = health(status)
    assert result.level == DiagnosticStatus.ERROR
    assert result.message == "internal error 2 s ago: KeyError: 'x'"
    clock.now += RECENT_S
    track(status, clock)
    result = health(status)
    assert result.level == DiagnosticStatus.OK
    assert status.values()["internal_errors"] == 1


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("stale_input_s", 0.0),
        ("warn_drop_rate", 1.5),
        ("warn_stereo_residual", 0.0),
        ("lost_stereo_residual", 2.0),
        ("lost_photometric_residual", -0.1),
        ("lost_cost_growth", 0.5),
    ],
)
def test_health_and_lost_limits_are_checked(name, value):
    with pytest.raises(ValueError, match=f"invalid vo_node parameter\\(s\\): {name}="):
        NodeSettings(**{name: value})
