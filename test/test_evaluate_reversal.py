"""Forward against backward pairs: a motion reader and a scene reader tell themselves apart."""

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from sganvo_ros.evaluate.reversal import reversal_agreement


@dataclass
class _Frame:
    left: np.ndarray
    intrinsics: np.ndarray
    stamp_ns: int
    baseline: float


@dataclass
class _Estimate:
    t_odom_cam: np.ndarray


def _drive(count: int, seed: int = 0) -> np.ndarray:
    """``T_world_cam`` of a camera that moves forward and turns by a random amount a frame."""
    rng = np.random.default_rng(seed)
    poses = [np.eye(4)]
    for _ in range(count - 1):
        step = np.eye(4)
        step[:3, :3] = cv2.Rodrigues(np.array([0.0, rng.normal(0, 0.02), 0.0]))[0]
        step[2, 3] = 1.0
        poses.append(poses[-1] @ step)
    return np.stack(poses)


class _MotionReader:
    """Measures the motion between the images it is given (each image names its frame)."""

    def __init__(self, poses: np.ndarray) -> None:
        self.poses = poses

    def reset(self) -> None:
        self.first = None

    def step(self, left, right, intrinsics, stamp_ns, baseline) -> _Estimate:
        index = int(left[0, 0, 0])
        self.first = index if self.first is None else self.first
        return _Estimate(np.linalg.inv(self.poses[self.first]) @ self.poses[index])


class _SceneReader(_MotionReader):
    """Answers the forward motion into the later of its two images, whichever way they come."""

    def step(self, left, right, intrinsics, stamp_ns, baseline) -> _Estimate:
        index = int(left[0, 0, 0])
        if self.first is None:
            self.first = index
            return _Estimate(np.eye(4))
        later = max(index, self.first)
        return _Estimate(np.linalg.inv(self.poses[later - 1]) @ self.poses[later])


@pytest.fixture
def frames_and_poses():
    poses = _drive(40)
    frames = [
        _Frame(np.full((2, 2, 3), i, np.uint8), np.eye(3), 1_000 + i, 0.5) for i in range(40)
    ]
    return frames, poses


def test_a_network_that_reads_the_motion_flips_with_time(frames_and_poses):
    frames, poses = frames_and_poses
    figures = reversal_agreement(_MotionReader(poses), frames, poses).to_dict()
    assert figures["pairs"] == 39
    assert figures["reversal_correlation"] == pytest.approx(1.0)
    assert figures["motion_yaw_correlation"] == pytest.approx(1.0)
    assert figures["appearance_share"] == pytest.approx(0.0, abs=1e-9)
    assert figures["forward_m"] == pytest.approx(1.0)
    assert figures["reversed_forward_m"] == pytest.approx(-1.0, abs=0.01)


def test_a_network_that_reads_the_scene_does_not(frames_and_poses):
    """Its forward turns follow the truth exactly, which the plain yaw correlation rewards."""
    frames, poses = frames_and_poses
    figures = reversal_agreement(_SceneReader(poses), frames, poses, every=2).to_dict()
    assert figures["pairs"] == 20
    assert figures["reversal_correlation"] == pytest.approx(-1.0)
    assert figures["motion_yaw_correlation"] == 0.0
    assert figures["appearance_share"] == pytest.approx(1.0)
    assert figures["reversed_forward_m"] == pytest.approx(1.0)


def test_one_frame_is_refused(frames_and_poses):
    frames, poses = frames_and_poses
    with pytest.raises(ValueError, match="at least two frames"):
        reversal_agreement(_MotionReader(poses), frames[:1], poses)
