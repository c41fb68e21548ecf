"""The self-distillation teacher's motion targets: right even where the network is backwards."""

import cv2
import numpy as np
import pytest
import torch

from sganvo_ros.data import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.train.teacher import _other_starts, _turned
from sganvo_ros.vo.motion_refinement import RefinementConfig, refine_motion


@pytest.fixture(scope="module")
def reversed_pairs(tmp_path_factory):
    """Pairs played backwards: (previous, current, current's true depth, K, truth, forward)."""
    root = tmp_path_factory.mktemp("drive")
    synthesize(root, "00", 12, (416, 128), seed=5)
    seq = KittiSequence(root, "00")

    def image(frame):
        return torch.from_numpy(frame.left).permute(2, 0, 1)[None].float() / 255

    out = []
    for i in (3, 7, 10):  # three frames apart: a step of KITTI's speed, about 1 m
        earlier, later = seq.frame(i - 3), seq.frame(i)
        depth = torch.from_numpy(seq.depth(i - 3))[None, None].float()
        depth[depth <= 0] = 1e3  # sky: beyond the refinement's depth limit
        forward = np.linalg.inv(earlier.gt_pose) @ later.gt_pose
        out.append(
            (
                image(later),
                image(earlier),
                depth,
                torch.from_numpy(earlier.intrinsics).float(),
                np.linalg.inv(forward),
                torch.from_numpy(forward).float(),
            )
        )
    return out


def _translation_error(estimate: torch.Tensor, truth: np.ndarray) -> float:
    return float(np.linalg.norm((np.linalg.inv(truth) @ estimate.double().numpy())[:3, 3]))


def test_a_backwards_pair_started_from_the_forward_motion_gets_the_true_target(
    reversed_pairs,
):
    """A network that reads the scene says "forward" both ways; the target must not follow."""
    config = RefinementConfig()
    for previous, current, depth, k, truth, forward in reversed_pairs:
        assert np.linalg.norm(truth[:3, 3]) > 0.8  # far enough that the start is wrong
        refined = refine_motion(
            previous, current, depth, forward, k, config, alternatives=_other_starts(forward)
        )
        assert refined.kept and _translation_error(refined.motion, truth) < 0.05
    errors = []
    for previous, current, depth, k, truth, forward in reversed_pairs:
        refined = refine_motion(previous, current, depth, forward, k, config)
        errors.append(_translation_error(refined.motion, truth))
    assert max(errors) > 0.2  # from the forward start alone the alignment stays wrong


def test_a_turn_the_network_missed_by_degrees_gets_the_true_target(reversed_pairs):
    """A turn no single image shows (the rotation augmentation's): the network misses it."""
    config = RefinementConfig()
    errors_alone = []
    for previous, current, depth, k, truth, _ in reversed_pairs:
        missed = torch.from_numpy(truth).float() @ _turned(4.5, torch.float32)
        refined = refine_motion(
            previous, current, depth, missed, k, config, alternatives=_other_starts(missed)
        )
        residual = np.linalg.inv(truth) @ refined.motion.double().numpy()
        assert refined.kept and _translation_error(refined.motion, truth) < 0.05
        assert np.degrees(np.linalg.norm(cv2.Rodrigues(residual[:3, :3])[0])) < 0.2
        alone = refine_motion(previous, current, depth, missed, k, config)
        errors_alone.append(_translation_error(alone.motion, truth))
    assert max(errors_alone) > 0.2  # from the missed turn alone the alignment goes astray


def test_the_turned_starts_turn_about_the_vertical_axis():
    turn = _turned(2.0, torch.float64)
    assert float(torch.rad2deg(torch.atan2(turn[0, 2], turn[2, 2]))) == pytest.approx(2.0)
    np.testing.assert_allclose((turn.T @ turn).numpy(), np.eye(4), atol=1e-12)
    starts = _other_starts(torch.eye(4))
    assert len(starts) == 6 and torch.equal(starts[0], torch.eye(4))
