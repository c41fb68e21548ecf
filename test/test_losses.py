"""Losses against hand-computed cases: gradient penalty, signs, stereo warps, weights."""

import dataclasses
import json

import pytest
import torch
from model_testkit import BASELINE, FX, PLANE_DEPTH, intrinsics, plane_window, tiny_config
from torch import nn

from sganvo_ros.losses import (
    DistillationTargets,
    LossWeights,
    critic_loss,
    distillation_terms,
    generator_loss,
    gradient_penalty,
    photometric_error,
    ssim_distance,
)
from sganvo_ros.model import SGANVO, SGANVOCritics, StepOutput


class LinearCritic(nn.Module):
    """``D(x) = <w, x>`` per sample: its input gradient is ``w`` everywhere."""

    def __init__(self, weight: torch.Tensor) -> None:
        super().__init__()
        self.weight = nn.Parameter(weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x * self.weight).flatten(1).sum(1)


class HalfSquareCritic(nn.Module):
    """``D(x) = ||x||^2 / 2``: its input gradient is ``x`` itself."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return 0.5 * (x * x).flatten(1).sum(1)


class ConstantCritic(nn.Module):
    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = nn.Parameter(torch.tensor(value))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.value.expand(x.shape[0]) + 0.0 * x.flatten(1).sum(1)


def test_gradient_penalty_of_a_linear_critic() -> None:
    weight = torch.tensor([[[[3.0, 0.0], [0.0, 0.0]]], [[[0.0, 0.0], [0.0, 2.0]]]])
    weight = weight.reshape(1, 2, 2, 2)  # ||w|| = sqrt(9 + 4)
    critic = LinearCritic(weight)
    real, fake = torch.rand(4, 2, 2, 2), torch.rand(4, 2, 2, 2)
    expected = (13.0**0.5 - 1.0) ** 2
    assert gradient_penalty(critic, real, fake).item() == pytest.approx(expected, rel=1e-6)
    penalty = gradient_penalty(critic, real, fake)
    penalty.backward()
    # d/dw (||w|| - 1)^2 = 2 (||w|| - 1) w / ||w||: the penalty trains the critic.
    norm = 13.0**0.5
    assert torch.allclose(critic.weight.grad, 2 * (norm - 1) * weight / norm)


def test_gradient_penalty_interpolates_per_sample() -> None:
    real = torch.tensor([[1.0, 0.0], [0.0, 4.0]]).reshape(2, 2, 1, 1)
    fake = torch.tensor([[0.0, 2.0], [0.0, 0.0]]).reshape(2, 2, 1, 1)
    epsilon = torch.tensor([0.25, 0.5])
    # x' = eps x + (1 - eps) x_hat: sample 0 -> (0.25, 1.5), sample 1 -> (0, 2).
    norms = torch.tensor([(0.25**2 + 1.5**2) ** 0.5, 2.0])
    expected = ((norms - 1) ** 2).mean()
    got = gradient_penalty(HalfSquareCritic(), real, fake, epsilon)
    assert got.item() == pytest.approx(expected.item(), rel=1e-6)
    torch.manual_seed(7)
    drawn = gradient_penalty(HalfSquareCritic(), real, fake)
    torch.manual_seed(7)
    epsilon = torch.rand(2)  # one U(0, 1) number per sample
    assert drawn.item() == pytest.approx(
        gradient_penalty(HalfSquareCritic(), real, fake, epsilon).item(), rel=1e-6
    )


def _model_outputs(window: int = 2, stereo: bool = True):
    torch.manual_seed(0)
    cfg = tiny_config(num_layers=2, window=window)
    model = SGANVO(cfg)
    left, right = plane_window(window)
    outputs, _ = model.forward_window(
        left, intrinsics(), torch.tensor([BASELINE]), right if stereo else None
    )
    return cfg, outputs, left, right


def test_paper_generator_loss_by_hand() -> None:
    """Monocular, paper weights: ``L_g^N`` is the weighted mean error, ``L_g^D = -sum l D``."""
    cfg, outputs, left, _ = _model_outputs(window=2, stereo=False)
    critics = [ConstantCritic(c) for c in (2.0, -1.0, 4.0)]
    weights = LossWeights(layer_weights=(1.0, 0.5, 0.25), time_weights=(0.0, 2.0))
    losses = generator_loss(
        outputs, left, None, intrinsics(), torch.tensor([BASELINE]), critics, weights
    )
    expected_error = 2.0 * sum(
        w * outputs[1].errors[layer].mean() for layer, w in enumerate((1.0, 0.5, 0.25))
    )
    assert losses["error"].item() == pytest.approx(expected_error.item(), rel=1e-5)
    assert losses["adversarial"].item() == pytest.approx(-(2.0 - 0.5 + 1.0), rel=1e-6)
    assert losses["consistency"].item() == 0.0
    assert losses["stereo"].item() == 0.0
    expected_total = 1e-4 * losses["adversarial"] + expected_error
    assert losses["total"].item() == pytest.approx(expected_total.item(), rel=1e-5)
    assert set(losses) >= {"total", "adversarial", "error", "consistency", "smoothness"}


def _plane_output(disparity: float) -> StepOutput:
    disp = torch.full((1, 1, 32, 96), disparity)
    zeros = [torch.zeros(1, 6, 32, 96)]
    return StepOutput(
        disparities=[disp, disp[..., ::2, ::2]],
        right_disparities=[disp, disp[..., ::2, ::2]],
        depth=FX * BASELINE / (disp * 96),
        pose_vec=torch.zeros(1, 6),
        t_prev_cur=torch.eye(4)[None],
        previous=plane_window(1)[0][:, 0],
        reconstruction=plane_window(1)[0][:, 0],
        valid_mask=torch.ones(1, 1, 32, 96),
        targets=[torch.zeros(1, 3, 32, 96)],
        predictions=[torch.zeros(1, 3, 32, 96)],
        errors=zeros,
    )


@pytest.mark.parametrize("preset", ["paper", "lite"])
@pytest.mark.parametrize("upsample", [False, True])
def test_stereo_terms_vanish_at_the_true_disparity(preset: str, upsample: bool) -> None:
    """A plane at 5 m: both photometric and consistency terms are smallest at the truth."""
    left, right = plane_window(1)
    truth = FX * BASELINE / PLANE_DEPTH / 96  # fraction of the width, at every scale
    weights = LossWeights.preset(preset)
    weights = dataclasses.replace(weights, alpha=0.0, upsample_scales=upsample)
    stereo = {}
    for factor in (0.5, 0.8, 1.0, 1.25):
        losses = generator_loss(
            [_plane_output(factor * truth)],
            left,
            right,
            intrinsics(),
            torch.tensor([BASELINE]),
            [ConstantCritic(0.0)],
            dataclasses.replace(weights, layer_weights=(1.0,)),
        )
        stereo[factor] = losses["stereo"].item()
        assert losses["consistency"].item() == pytest.approx(0.0, abs=1e-6)
    assert stereo[1.0] < 0.3 * min(stereo[0.5], stereo[0.8], stereo[1.25]), stereo
    assert stereo[1.0] < 0.01


def test_consistency_sees_disagreeing_views() -> None:
    left, right = plane_window(1)
    out = _plane_output(0.05)
    out.right_disparities = [d * 1.5 for d in out.right_disparities]
    losses = generator_loss(
        [out],
        left,
        right,
        intrinsics(),
        torch.tensor([BASELINE]),
        [ConstantCritic(0.0)],
        LossWeights(layer_weights=(1.0,)),
    )
    # Everywhere inside the image |d_l - d_r| = 0.025, in both directions.
    assert losses["consistency"].item() == pytest.approx(0.025, rel=0.05)


def test_critic_loss_signs_and_terms() -> None:
    _, outputs, _, _ = _model_outputs()
    critics = [ConstantCritic(1.0) for _ in range(3)]
    losses = critic_loss(outputs, critics, LossWeights())
    assert losses["wasserstein"].item() == pytest.approx(0.0, abs=1e-6)
    assert losses["gp"].item() == pytest.approx(1.2, rel=1e-5)  # (0 - 1)^2 * (1 + .1 + .1)
    assert losses["total"].item() == pytest.approx(12.0, rel=1e-5)
    # D(x) = <1, x>: the distance estimate is the mean of sum(I_t - I_hat_t) at t = 2.
    real = outputs[1].targets[0]
    fake = outputs[1].predictions[0]
    linear = LinearCritic(torch.ones(1, 3, 32, 96))
    critics = [linear, ConstantCritic(0.0), ConstantCritic(0.0)]
    losses = critic_loss(outputs[1:], critics, LossWeights())
    distance = (real - fake).flatten(1).sum(1).mean()
    assert abs(distance.item()) > 1.0
    assert losses["wasserstein"].item() == pytest.approx(distance.item(), rel=1e-4)


def test_generator_loss_keeps_critics_untouched() -> None:
    cfg, outputs, left, right = _model_outputs()
    critics = SGANVOCritics(cfg)
    losses = generator_loss(
        outputs, left, right, intrinsics(), torch.tensor([BASELINE]), critics, LossWeights()
    )
    losses["total"].backward()
    assert all(p.grad is None and p.requires_grad for p in critics.parameters())


def test_photometric_error_is_the_mean_error_image_in_paper_form() -> None:
    target, recon = torch.rand(2, 3, 8, 8), torch.rand(2, 3, 8, 8)
    weights = LossWeights()
    mean_e0 = torch.cat([(target - recon).clamp_min(0), (recon - target).clamp_min(0)], 1).mean()
    assert photometric_error(target, recon, None, weights).item() == pytest.approx(
        mean_e0.item(), rel=1e-6
    )
    assert ssim_distance(target, target).abs().max().item() < 1e-6
    mask = torch.zeros(2, 1, 8, 8)
    mask[..., :4] = 1.0
    masked = photometric_error(
        target, recon, mask, dataclasses.replace(weights, mask_invalid=True)
    )
    expected = (target - recon)[..., :4].abs().mean() / 2
    assert masked.item() == pytest.approx(expected.item(), rel=1e-5)


def test_loss_weights_dict_round_trip_and_checks() -> None:
    for name in ("paper", "lite"):
        weights = LossWeights.preset(name)
        assert LossWeights.from_dict(json.loads(json.dumps(weights.to_dict()))) == weights
    paper = LossWeights.preset("paper")
    assert (paper.alpha, paper.beta, paper.gamma, paper.lambda_d) == (1e-4, 1.0, 0.1, 10.0)
    assert (paper.ssim_weight, paper.smoothness_weight, paper.mask_invalid) == (0.0, 0.0, False)
    with pytest.raises(ValueError, match="unknown LossWeights keys: delta"):
        LossWeights.from_dict({"delta": 1.0})
    with pytest.raises(ValueError, match="2 values; the network has 3 layers"):
        LossWeights(layer_weights=(1.0, 0.1)).layers(2)
    with pytest.raises(ValueError, match="ssim_weight"):
        LossWeights(ssim_weight=1.5)
    with pytest.raises(ValueError, match="loss mask_invalid must be true or false"):
        LossWeights.from_dict({"mask_invalid": "yes"})


def test_layer_targets_are_detached_from_their_own_term() -> None:
    """``|A^l - A_hat^l|`` must not move ``A^l``: that minimum is the collapsed stack."""
    model = SGANVO(tiny_config(num_layers=2, window=1))
    left, right = plane_window(1)
    k, b = intrinsics(), torch.tensor([BASELINE])
    critics = [ConstantCritic(0.0) for _ in range(3)]
    grads = {}
    for detach in (True, False):
        model.zero_grad()
        outputs, _ = model.forward_window(left, k, b, right)
        weights = LossWeights(alpha=0.0, detach_layer_targets=detach)
        generator_loss(outputs, left, right, k, b, critics, weights)["total"].backward()
        grads[detach] = [p.grad for p in model.a_units.parameters()]
    # One step: the A-units reach nothing else, so a detached target gets no gradient.
    assert all(g is None or not g.any() for g in grads[True])
    assert any(g is not None and g.abs().sum() > 0 for g in grads[False])


def _targets_from(outputs, shift: torch.Tensor) -> DistillationTargets:
    disparity = torch.stack([o.disparities[0].detach() for o in outputs], dim=1)
    pose = torch.stack([o.pose_vec.detach() for o in outputs], dim=1) + shift
    return DistillationTargets(
        disparity=disparity,
        disparity_mask=torch.ones_like(disparity),
        pose_vec=pose,
        pose_mask=torch.ones(pose.shape[:2]),
    )


def test_distillation_is_zero_at_its_targets_and_weighs_rotation() -> None:
    _, outputs, _, _ = _model_outputs(window=2)
    weights = LossWeights(rotation_weight=100.0)
    depth, pose = distillation_terms(outputs, _targets_from(outputs, torch.zeros(6)), weights)
    assert pose.item() == 0.0
    # Only the finest scale equals the target; the coarser ones differ a little.
    assert 0.0 <= depth.item() < 0.05
    shift = torch.tensor([0.1, 0.0, 0.0, 0.0, 0.001, 0.0])
    _, pose = distillation_terms(outputs, _targets_from(outputs, shift), weights)
    assert pose.item() == pytest.approx(2 * (0.1 + 100 * 0.001), rel=1e-4)  # two steps
    masked = _targets_from(outputs, shift)
    masked.pose_mask[:, 0] = 0.0
    _, pose = distillation_terms(outputs, masked, weights)
    assert pose.item() == pytest.approx(0.1 + 100 * 0.001, rel=1e-4)
