"""The pose network must keep depending on its input, at initialisation and while it trains.

Before version 2 of the checkpoints, PoseNet's globally averaged features barely varied
across frame pairs, its heads' ReLUs died one by one in training, and the shipped network
output the same motion for every frame (``docs/model.md``, "The pose collapse"). These
checks run the ``lite`` preset's PoseNet, at the network size, over the frame pairs of a
short synthetic drive (forwards, backwards, two frames apart), before and after ten steps
of the temporal photometric loss at the shipped recipe's learning rate, and ask that:

- its pooled features vary across pairs by at least ``MIN_FEATURE_SPREAD`` (2 %) of their
  size (mean over channels of the spread, over the mean magnitude);
- each of its six outputs varies across pairs by at least ``MIN_OUTPUT_SPREAD`` (0.5 %) of
  its mean size;
- fewer than half the hidden units of each head are dead: the same value for every pair.

Measured on this drive: the version 1 network varies by at most 0.3 % (features) and 0.1 %
(outputs), with 55 % of its rotation units dead, at initialisation and after training; the
current one by 8 % to 32 % and 1.8 % to 18 %, with no dead unit. At a learning rate of
5e-4 the current one falls to 1.2 % and 0.2 % within ten steps: why the recipe uses 2e-4.
The version 1 network is run through the same checks and must fail them, so they can.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.geometry import inverse_warp, pose_vec_to_mat
from sganvo_ros.losses import LossWeights, photometric_error
from sganvo_ros.model import SGANVOConfig
from sganvo_ros.model.config import VERSION_1_FIELDS
from sganvo_ros.model.pose_net import PoseNet
from sganvo_ros.train.config import load_config

MIN_FEATURE_SPREAD = 0.02
MIN_OUTPUT_SPREAD = 0.005
MAX_DEAD = 0.5
TRAINING_STEPS = 10
RECIPE = Path(__file__).resolve().parents[1] / "config" / "train_lite.yaml"
LEARNING_RATE = load_config(RECIPE).optim.lr  # the shipped model's


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """Frame pairs of a 12-frame drive: forwards, backwards and two frames apart."""
    root = tmp_path_factory.mktemp("collapse")
    synthesize(root, "00", frames=12, size=(416, 128), seed=31)
    sequence = KittiSequence(root, "00")
    images, depths = [], []
    for position in range(len(sequence)):
        frame = sequence.frame(position)
        images.append(torch.from_numpy(frame.left).permute(2, 0, 1).float() / 255.0)
        depth = sequence.depth(position)
        depths.append(torch.from_numpy(np.where(depth > 0, depth, 1000.0)).float())
    pairs = [(t - 1, t) for t in range(1, 12)] + [(t, t - 1) for t in range(1, 12, 2)]
    pairs += [(t - 2, t) for t in range(2, 12, 3)]
    source = torch.stack([images[a] for a, _ in pairs])
    target = torch.stack([images[b] for _, b in pairs])
    depth = torch.stack([depths[b] for _, b in pairs])[:, None]
    k = torch.from_numpy(sequence.calibration.left_intrinsics).float()
    return source, target, depth, k.expand(len(pairs), 3, 3)


def _pose_net(config: SGANVOConfig) -> PoseNet:
    torch.manual_seed(0)
    return PoseNet(config)


def _train(net: PoseNet, drive, config: SGANVOConfig) -> None:
    """Train a few steps of the temporal photometric loss under the true depth, batches of 4."""
    source, target, depth, k = drive
    optimiser = torch.optim.Adam(net.parameters(), lr=LEARNING_RATE)
    weights = LossWeights.preset("lite")
    generator = torch.Generator().manual_seed(0)
    for _ in range(TRAINING_STEPS):
        pick = torch.randperm(len(source), generator=generator)[:4]
        r0 = source.new_zeros(4, config.r0_channels, *source.shape[-2:])
        motion = net(source[pick], target[pick], r0)
        warped, valid = inverse_warp(source[pick], depth[pick], pose_vec_to_mat(motion), k[pick])
        loss = photometric_error(target[pick], warped, valid, weights)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()


def _spreads(net: PoseNet, drive, config: SGANVOConfig) -> dict[str, float]:
    source, target, _, _ = drive
    r0 = source.new_zeros(len(source), config.r0_channels, *source.shape[-2:])
    with torch.no_grad():
        features = net.features(source, target, r0)
        outputs = net(source, target, r0)
        dead = []
        for head in (net.translation, net.rotation):
            hidden = head[1](head[0](features))  # the first hidden layer, activated
            dead.append(float((hidden.std(dim=0) < 1e-7).float().mean()))
    feature_spread = features.std(dim=0).mean() / features.abs().mean().clamp_min(1e-12)
    output_spread = outputs.std(dim=0) / outputs.abs().mean(dim=0).clamp_min(1e-12)
    return {
        "features": float(feature_spread),
        "outputs": float(output_spread.min()),
        "dead": max(dead),
    }


def _healthy(spreads: dict[str, float]) -> bool:
    return (
        spreads["features"] >= MIN_FEATURE_SPREAD
        and spreads["outputs"] >= MIN_OUTPUT_SPREAD
        and spreads["dead"] < MAX_DEAD
    )


def test_pose_net_depends_on_its_input_at_initialisation_and_after_training(drive) -> None:
    config = SGANVOConfig.preset("lite")
    net = _pose_net(config)
    at_start = _spreads(net, drive, config)
    assert _healthy(at_start), at_start
    _train(net, drive, config)
    trained = _spreads(net, drive, config)
    assert _healthy(trained), trained


def test_the_version_1_pose_net_fails_the_same_checks(drive) -> None:
    """The checks can fail: the network that collapsed is caught before and after training."""
    config = dataclasses.replace(SGANVOConfig.preset("lite"), **VERSION_1_FIELDS)
    net = _pose_net(config)
    at_start = _spreads(net, drive, config)
    assert at_start["features"] < MIN_FEATURE_SPREAD, at_start
    _train(net, drive, config)
    trained = _spreads(net, drive, config)
    assert not _healthy(trained), trained
