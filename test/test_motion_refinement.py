"""Photometric motion refinement on a synthetic drive with its ground-truth depth."""

import numpy as np
import pytest
import torch

from sganvo_ros.data import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.geometry import invert_pose, mat_to_pose_vec, pose_vec_to_mat
from sganvo_ros.vo.motion_refinement import RefinementConfig, photometric_error, refine_motion


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    """Consecutive frames as tensors, the current frame's true depth, K and true motion."""
    root = tmp_path_factory.mktemp("drive")
    synthesize(root, "00", 12, (416, 128), seed=5)
    seq = KittiSequence(root, "00")
    out = []
    for i in (3, 7, 10):
        a, b = seq.frame(i - 1), seq.frame(i)
        depth = torch.from_numpy(seq.depth(i))[None, None].float()
        depth[depth <= 0] = 1e3  # sky: beyond the refinement's depth limit
        out.append(
            (
                torch.from_numpy(a.left).permute(2, 0, 1)[None].float() / 255,
                torch.from_numpy(b.left).permute(2, 0, 1)[None].float() / 255,
                depth,
                torch.from_numpy(a.intrinsics).float(),
                torch.from_numpy(np.linalg.inv(a.gt_pose) @ b.gt_pose).float(),
            )
        )
    return out


def _error(estimate, truth):
    vec = mat_to_pose_vec(invert_pose(truth.double()) @ estimate.double())
    return float(vec[:3].norm()), float(vec[3:].norm())


def test_recovers_the_true_motion_from_a_perturbed_start(pairs):
    generator = torch.Generator().manual_seed(0)
    for previous, current, depth, k, truth in pairs:
        noise = torch.cat([torch.randn(3, generator=generator) * 0.15,
                           torch.randn(3, generator=generator) * 0.02])  # fmt: skip
        start = pose_vec_to_mat(noise) @ truth
        refined, kept = refine_motion(previous, current, depth, start, k, RefinementConfig())
        assert kept
        start_t, start_r = _error(start, truth)
        end_t, end_r = _error(refined, truth)
        assert end_t < 0.05 and end_t < start_t / 3
        assert end_r < 2e-3 and end_r < start_r / 5


def test_keeps_the_start_unless_the_photometric_error_falls(pairs):
    previous, current, depth, k, truth = pairs[0]
    cfg = RefinementConfig()
    refined, kept = refine_motion(previous, current, depth, truth, k, cfg)
    before = photometric_error(previous, current, depth, truth, k, cfg)
    after = photometric_error(previous, current, depth, refined, k, cfg)
    assert after <= before
    if not kept:
        assert torch.equal(refined, truth)


def test_zero_iterations_is_the_raw_motion(pairs):
    previous, current, depth, k, truth = pairs[0]
    refined, kept = refine_motion(
        previous, current, depth, truth, k, RefinementConfig(iterations=0)
    )
    assert refined is truth and not kept


def test_config_round_trip_and_unknown_keys():
    cfg = RefinementConfig(iterations=3)
    assert RefinementConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown RefinementConfig keys: bogus"):
        RefinementConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError):
        RefinementConfig(levels=0)
