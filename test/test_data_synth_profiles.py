"""The named drive profiles and the stepped-exposure sensor do what their names say."""

import numpy as np
import pytest

from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import main
from sganvo_ros.data.synth_drive import PROFILES, random_drive
from sganvo_ros.data.synth_sensor import SensorModel

FRAMES = 150
RATE_HZ = 10.0


def _steps(poses: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)


def _yaw_rate_deg_s(poses: np.ndarray) -> np.ndarray:
    yaw = np.unwrap(np.arctan2(poses[:, 0, 2], poses[:, 2, 2]))
    return np.degrees(np.abs(np.diff(yaw))) * RATE_HZ


def test_stop_and_go_stands_still_for_whole_frames_then_drives_on():
    poses = random_drive(FRAMES, 909, RATE_HZ, PROFILES["stop_and_go"]).poses
    still = np.array([np.array_equal(a, b) for a, b in zip(poses[:-1], poses[1:], strict=True)])
    assert still.sum() >= 10  # at least a second standing, pose for pose
    assert _steps(poses)[np.flatnonzero(still)[-1] :].max() > 0.3  # and it goes again


def test_highway_steps_about_three_metres_a_frame():
    steps = _steps(random_drive(FRAMES, 909, RATE_HZ, PROFILES["highway"]).poses)
    assert 2.7 < steps.min() and steps.max() < 3.3


def test_sharp_turns_turn_faster_than_the_default_drive():
    sharp = _yaw_rate_deg_s(random_drive(FRAMES, 909, RATE_HZ, PROFILES["sharp_turns"]).poses)
    default = _yaw_rate_deg_s(random_drive(FRAMES, 909, RATE_HZ).poses)
    assert sharp.max() > 25.0 > default.max()


def test_exposure_steps_go_up_and_down_by_the_step():
    times = np.arange(200) / RATE_HZ
    drift = SensorModel().exposures(times, 3)
    stepped = SensorModel(exposure_step=0.3).exposures(times, 3)
    ratio = stepped / drift
    assert np.allclose(sorted(set(np.round(ratio, 9))), [0.7, 1.0, 1.3])


def test_cli_exposure_step_and_noise_show_in_the_rendered_images(tmp_path):
    argv = ["--frames", "60", "--size", "32x16", "--seed", "3"]
    assert main(["--out", str(tmp_path / "plain"), *argv]) == 0
    assert main(["--out", str(tmp_path / "steps"), *argv, "--exposure-steps", "0.3"]) == 0
    assert main(["--out", str(tmp_path / "noisy"), *argv, "--noise", "0.05"]) == 0
    plain, steps, noisy = (
        KittiSequence(tmp_path / name, "00") for name in ("plain", "steps", "noisy")
    )
    # Gain 1 for the first 5 s, then 1.3 (a tunnel exit): the mean brightness follows.
    ratios = [steps.frame(i).left.mean() / plain.frame(i).left.mean() for i in (10, 55)]
    assert ratios[0] == pytest.approx(1.0) and 1.2 < ratios[1] < 1.35
    assert np.abs(plain.frame(5).left.astype(int) - noisy.frame(5).left).mean() > 3.0


@pytest.mark.parametrize("argv", [["--profile", "bogus"], ["--exposure-steps", "1.5"]])
def test_cli_rejects_unknown_profile_and_out_of_range_step(tmp_path, argv):
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), *argv])


def test_cli_profile_renders_its_drive(tmp_path):
    assert (
        main(["--out", str(tmp_path), "--frames", "6", "--size", "32x16", "--profile", "highway"])
        == 0
    )
    poses = KittiSequence(tmp_path, "00").poses
    assert _steps(poses).min() > 2.7


def test_still_never_moves_but_has_a_street_ahead():
    drive = random_drive(FRAMES, 909, RATE_HZ, PROFILES["still"])
    np.testing.assert_array_equal(drive.poses, np.tile(np.eye(4), (FRAMES, 1, 1)))
    np.testing.assert_allclose(drive.times, np.arange(FRAMES) / RATE_HZ)
    assert drive.path[:, 2].max() > 100.0  # the world builder's road runs on ahead


@pytest.mark.parametrize("seed", [909, 910, 911])
def test_slow_start_stands_two_to_four_seconds_then_creeps_off(seed):
    poses = random_drive(300, seed, RATE_HZ, PROFILES["slow_start"]).poses
    still = [np.array_equal(poses[0], pose) for pose in poses]
    standing = still.index(False)  # the first frame that moved
    assert 2.0 <= standing / RATE_HZ <= 4.1 and not any(still[standing:])
    speeds = _steps(poses) * RATE_HZ
    assert speeds[standing - 1] < 0.1 and 0.3 < speeds.max() < 1.2  # gently up to walking pace
    assert 0.0 < _yaw_rate_deg_s(poses).max() < 10.0  # it turns, gently


def test_cli_lists_the_still_profiles(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "random,sharp_turns,slow_start,still,stop_and_go}" in capsys.readouterr().out
