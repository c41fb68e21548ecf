"""Generator and critic losses of the paper's Section III, with documented, optional extras.

Signs: the critics score real inputs high. The generator *minimises*
``L_g^D = -sum_l lambda_l E[D_l(x_hat^l)]`` (the paper writes ``+E[D(x_hat)]``, which under
its own critic loss would reward looking fake), and each critic minimises
``E[D(x_hat)] - E[D(x)] + lambda_D E[(||grad D(x')||_2 - 1)^2]``, the WGAN-GP form of the
paper's ``argmax`` of ``E[D(x)] - E[D(x_hat)]`` with the penalty as a cost.

Stereo enters as a second error image of the bottom layer: the left image reconstructed from
the right one through the left disparity (and the right from the left through the right
disparity) gives an error ``[ReLU(I - I_hat^s); ReLU(I_hat^s - I)]`` that is summed into the
``l = 0`` term of ``L_g^N`` beside the temporal ``E^0_t``. Only this term sees the baseline,
so it is what makes depth, and through the temporal warp the motion, metric.
It is a loss-side error: the recurrent ``E^0`` the network feeds back stays the temporal one,
so inference with the left camera alone sees the same inputs as training.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros import geometry
from sganvo_ros.model.layers import error_unit
from sganvo_ros.model.sganvo import StepOutput
from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict

_SSIM_C1 = 0.01**2
_SSIM_C2 = 0.03**2


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


@dataclass(frozen=True)
class LossWeights:
    """Weights of every loss term; ``paper`` keeps only the paper's terms.

    ``layer_weights`` (``lambda_l``, length ``L + 1``) defaults to 1 for the bottom layer and
    0.1 above it; ``time_weights`` (``lambda_t``, length ``N``) defaults to 1. The extras,
    all off in ``paper``:
    ``ssim_weight`` w mixes SSIM into the bottom layer's photometric errors,
    ``(1 - w) * L1 + w * (1 - SSIM) / 2`` (Monodepth's 0.85);
    ``smoothness_weight`` adds an edge-aware smoothness of the mean-normalised disparity;
    ``mask_invalid`` leaves pixels whose warp samples outside the source image out of the
    photometric and consistency terms;
    ``upsample_scales`` judges every disparity scale at the input size (Monodepth2) instead of
    at its own size against downsampled images (Monodepth, the paper's reference; 3x cheaper).

    ``detach_layer_targets`` (on in both presets) keeps ``L_g^N``'s higher-layer terms from
    moving their own targets: ``A^l`` is a trainable function of the errors below, and
    ``|A^l - A_hat^l|`` has the trivial minimum ``A^l = A_hat^l = 0``, which collapsed the
    stack (``docs/model.md``). The recurrent ``E^l`` still carries gradient into the A-units.

    Self-distillation (beyond the paper; :mod:`sganvo_ros.train.teacher` makes the targets):
    ``depth_distillation_weight`` weighs ``|log d - log d_stereo|`` over the pixels stereo
    block matching measured, every scale up-sampled to the input size;
    ``pose_distillation_weight`` weighs ``|t - t*|_1 + rotation_weight |r - r*|_1`` against the
    refined motions. ``rotation_weight`` is the paper's "increased weight of rotational
    data": a frame's rotation in radians is about a hundred times smaller than its
    translation in metres.
    """

    alpha: float = 1e-4
    beta: float = 1.0
    gamma: float = 0.1
    lambda_d: float = 10.0
    layer_weights: tuple[float, ...] | None = None
    time_weights: tuple[float, ...] | None = None
    stereo_weight: float = 1.0
    ssim_weight: float = 0.0
    smoothness_weight: float = 0.0
    mask_invalid: bool = False
    upsample_scales: bool = False
    detach_layer_targets: bool = True
    depth_distillation_weight: float = 0.0
    pose_distillation_weight: float = 0.0
    rotation_weight: float = 1.0

    def __post_init__(self) -> None:
        for field in fields(self):
            value = getattr(self, field.name)
            if field.type == "bool":
                if not isinstance(value, bool):
                    raise ValueError(f"loss {field.name} must be true or false, got {value!r}")
            elif field.type == "float":
                if not _is_number(value):
                    raise ValueError(f"loss {field.name} must be a number, got {value!r}")
                object.__setattr__(self, field.name, float(value))
            elif value is not None:
                if not isinstance(value, list | tuple) or not all(map(_is_number, value)):
                    raise ValueError(f"loss {field.name} must be a list of numbers, got {value!r}")
                object.__setattr__(self, field.name, tuple(float(v) for v in value))
        if not 0.0 <= self.ssim_weight <= 1.0:
            raise ValueError(f"loss ssim_weight must be in [0, 1], got {self.ssim_weight}")
        for name in (
            "alpha",
            "beta",
            "gamma",
            "lambda_d",
            "stereo_weight",
            "smoothness_weight",
            "depth_distillation_weight",
            "pose_distillation_weight",
            "rotation_weight",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"loss weight {name} must be >= 0, got {getattr(self, name)}")

    def layers(self, num_layers: int) -> tuple[float, ...]:
        """``lambda_l`` for ``l = 0..L``."""
        if self.layer_weights is None:
            return (1.0,) + (0.1,) * num_layers
        if len(self.layer_weights) != num_layers + 1:
            raise ValueError(
                f"loss layer_weights has {len(self.layer_weights)} values; the network has "
                f"{num_layers + 1} layers (L + 1)"
            )
        return self.layer_weights

    def times(self, window: int) -> tuple[float, ...]:
        """``lambda_t`` for ``t = 1..N``."""
        if self.time_weights is None:
            return (1.0,) * window
        if len(self.time_weights) != window:
            raise ValueError(
                f"loss time_weights has {len(self.time_weights)} values; the window has "
                f"{window} frames"
            )
        return self.time_weights

    def to_dict(self) -> dict[str, Any]:
        """Plain python values only, for YAML and checkpoints."""
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LossWeights:
        """Build from :meth:`to_dict` output; unknown keys are an error that names them."""
        return from_plain_dict(cls, data)

    @classmethod
    def preset(cls, name: str) -> LossWeights:
        """Return ``paper`` (the paper's terms only) or ``lite`` (extras for fast CPU training)."""
        if name not in LOSS_PRESETS:
            raise ValueError(f"unknown loss preset {name!r}; presets: {', '.join(LOSS_PRESETS)}")
        return LOSS_PRESETS[name]


LOSS_PRESETS: dict[str, LossWeights] = {
    "paper": LossWeights(),
    # SSIM, edge-aware smoothness and warp masks: the standard aids that make unsupervised
    # stereo depth converge in few iterations (Monodepth, Monodepth2).
    "lite": LossWeights(ssim_weight=0.85, smoothness_weight=1e-3, mask_invalid=True),
}


def gradient_penalty(
    critic: nn.Module,
    real: torch.Tensor,
    fake: torch.Tensor,
    epsilon: torch.Tensor | None = None,
) -> torch.Tensor:
    """WGAN-GP: ``E[(||grad D(x')||_2 - 1)^2]``, ``x' = eps x + (1 - eps) x_hat``.

    ``epsilon`` is one ``U(0, 1)`` number per sample unless given (shape ``[B]``). The penalty
    keeps its graph, so its gradient reaches the critic's parameters.
    """
    if real.shape != fake.shape:
        raise ValueError(f"real {tuple(real.shape)} and fake {tuple(fake.shape)} differ")
    batch = real.shape[0]
    if epsilon is None:
        epsilon = torch.rand(batch, device=real.device, dtype=real.dtype)
    epsilon = epsilon.reshape(batch, *([1] * (real.dim() - 1)))
    mixed = (epsilon * real.detach() + (1.0 - epsilon) * fake.detach()).requires_grad_(True)
    with torch.enable_grad():
        scores = critic(mixed)
        (grad,) = torch.autograd.grad(scores.sum(), mixed, create_graph=True)
    norms = grad.reshape(batch, -1).norm(dim=1)
    return ((norms - 1.0) ** 2).mean()


def critic_loss(
    outputs: Sequence[StepOutput], critics: Sequence[nn.Module], weights: LossWeights
) -> dict[str, torch.Tensor]:
    """Return ``total = sum_l lambda_l (E[D(x_hat)] - E[D(x)] + lambda_D GP)``, minimised.

    ``wasserstein`` is ``sum_l lambda_l (E[D(x)] - E[D(x_hat)])``, the critics' estimate of
    the distance (it rises as they learn); the generators' outputs are detached here.
    """
    if len(critics) != len(outputs[0].targets):
        raise ValueError(
            f"{len(critics)} critics for a network of {len(outputs[0].targets)} layers"
        )
    layer_weights = weights.layers(len(critics) - 1)
    wasserstein = outputs[0].targets[0].new_zeros(())
    penalty = wasserstein.clone()
    for layer, critic in enumerate(critics):
        real = torch.cat([out.targets[layer].detach() for out in outputs])
        fake = torch.cat([out.predictions[layer].detach() for out in outputs])
        distance = critic(real).mean() - critic(fake).mean()
        wasserstein = wasserstein + layer_weights[layer] * distance
        penalty = penalty + layer_weights[layer] * gradient_penalty(critic, real, fake)
    total = -wasserstein + weights.lambda_d * penalty
    return {"total": total, "wasserstein": wasserstein, "gp": penalty}


@contextmanager
def _frozen(module_list: Sequence[nn.Module]) -> Iterator[None]:
    """Keep the generator's loss from building graphs into (and gradients for) the critics."""
    params = [p for m in module_list for p in m.parameters()]
    flags = [p.requires_grad for p in params]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(params, flags, strict=True):
            p.requires_grad_(flag)


def _box3(x: torch.Tensor) -> torch.Tensor:
    """3x3 mean of a padded map, as two 1-D sums: ten times faster than avg_pool2d on CPU."""
    rows = x[..., :, :-2] + x[..., :, 1:-1] + x[..., :, 2:]
    return (rows[..., :-2, :] + rows[..., 1:-1, :] + rows[..., 2:, :]) / 9.0


def ssim_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Per-pixel ``(1 - SSIM) / 2`` over 3x3 windows (Monodepth's form), ``[B, C, H, W]``."""
    stats = torch.cat([x, y, x * x, y * y, x * y], dim=1)
    mu_x, mu_y, xx, yy, xy = _box3(F.pad(stats, (1, 1, 1, 1), mode="reflect")).chunk(5, dim=1)
    mu_xy = mu_x * mu_y
    mu_sq = mu_x * mu_x + mu_y * mu_y
    num = (2 * mu_xy + _SSIM_C1) * (2 * (xy - mu_xy) + _SSIM_C2)
    den = (mu_sq + _SSIM_C1) * (xx + yy - mu_sq + _SSIM_C2)
    return ((1 - num / den) / 2).clamp(0.0, 1.0)


def photometric_error(
    target: torch.Tensor,
    reconstruction: torch.Tensor,
    valid: torch.Tensor | None,
    weights: LossWeights,
) -> torch.Tensor:
    """Bottom-layer error of one reconstruction, ``(1 / n_0) sum |E^0|`` with ``w = 0``.

    With ``ssim_weight`` w the per-pixel error is ``(1 - w) * mean_c E + w * (1 - SSIM) / 2``;
    with ``mask_invalid`` the mean runs over the pixels where ``valid`` is 1.
    """
    error = error_unit(target, reconstruction).mean(dim=1, keepdim=True)
    if weights.ssim_weight > 0:
        ssim = ssim_distance(target, reconstruction).mean(dim=1, keepdim=True)
        error = (1.0 - weights.ssim_weight) * error + weights.ssim_weight * ssim
    return _masked_mean(error, valid if weights.mask_invalid else None)


def _masked_mean(values: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    if mask is None:
        return values.mean()
    return (values * mask).sum() / (mask.sum() * values.shape[1]).clamp_min(1.0)


def _lateral(baseline: torch.Tensor, sign: float) -> torch.Tensor:
    """``T_source_target`` of a rectified pair: the source camera ``sign * b`` along x."""
    transform = torch.eye(4, dtype=baseline.dtype, device=baseline.device)
    transform = transform.repeat(baseline.shape[0], 1, 1)
    transform[:, 0, 3] = -sign * baseline
    return transform


def _resized(image: torch.Tensor, size: tuple[int, int], mode: str) -> torch.Tensor:
    if image.shape[-2:] == size:
        return image
    if mode == "area":
        return F.interpolate(image, size=size, mode="area")
    return F.interpolate(image, size=size, mode=mode, align_corners=False)


def _to_depth(
    disparity: torch.Tensor, intrinsics: torch.Tensor, baseline: torch.Tensor
) -> torch.Tensor:
    batch, _, _, width = disparity.shape
    fx = intrinsics[:, 0, 0].reshape(batch, 1, 1, 1)
    return geometry.disparity_to_depth(disparity * width, fx, baseline.reshape(batch, 1, 1, 1))


def smoothness(disparity: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Edge-aware first-order smoothness of ``disparity / mean(disparity)`` (Monodepth2)."""
    disparity = disparity / disparity.mean(dim=(2, 3), keepdim=True).clamp_min(1e-7)
    if image.shape[-2:] != disparity.shape[-2:]:
        image = F.interpolate(image, size=disparity.shape[-2:], mode="area")
    grad_dx = (disparity[..., :, 1:] - disparity[..., :, :-1]).abs()
    grad_dy = (disparity[..., 1:, :] - disparity[..., :-1, :]).abs()
    edge_x = torch.exp(-(image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True))
    edge_y = torch.exp(-(image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True))
    return (grad_dx * edge_x).mean() + (grad_dy * edge_y).mean()


def _stereo_terms(
    output: StepOutput,
    left: torch.Tensor,
    right: torch.Tensor,
    intrinsics: torch.Tensor,
    baseline: torch.Tensor,
    weights: LossWeights,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Stereo photometric error and left-right consistency, averaged over scales and views.

    Each scale is judged at its own resolution against area-downsampled images (Monodepth),
    or, with ``upsample_scales``, up-sampled to the input size first (Monodepth2). The right
    disparity is warped into the left view through the left depth (and the left into the
    right), then compared pixel by pixel.
    """
    if output.right_disparities is None:
        raise ValueError("stereo losses need right_disparities: pass the right images to step()")
    height, width = left.shape[-2:]
    right_of_left = _lateral(baseline, 1.0)  # T_right_left: right camera at +b along x
    left_of_right = _lateral(baseline, -1.0)
    photometric = left.new_zeros(())
    consistency = left.new_zeros(())
    scales = list(zip(output.disparities, output.right_disparities, strict=True))
    for disp_left, disp_right in scales:
        if weights.upsample_scales:
            disp_left = _resized(disp_left, (height, width), "bilinear")
            disp_right = _resized(disp_right, (height, width), "bilinear")
        size = disp_left.shape[-2:]
        image_left = _resized(left, size, "area")
        image_right = _resized(right, size, "area")
        k = geometry.scale_intrinsics(intrinsics, size[1] / width, size[0] / height)
        depth_left = _to_depth(disp_left, k, baseline)
        depth_right = _to_depth(disp_right, k, baseline)
        sources = torch.cat([image_right, disp_right], dim=1)
        warped, valid_left = geometry.inverse_warp(sources, depth_left, right_of_left, k)
        left_hat, right_disp_in_left = warped[:, :3], warped[:, 3:]
        sources = torch.cat([image_left, disp_left], dim=1)
        warped, valid_right = geometry.inverse_warp(sources, depth_right, left_of_right, k)
        right_hat, left_disp_in_right = warped[:, :3], warped[:, 3:]
        photometric = photometric + 0.5 * (
            photometric_error(image_left, left_hat, valid_left, weights)
            + photometric_error(image_right, right_hat, valid_right, weights)
        )
        mask_left = valid_left if weights.mask_invalid else None
        mask_right = valid_right if weights.mask_invalid else None
        consistency = consistency + 0.5 * (
            _masked_mean((disp_left - right_disp_in_left).abs(), mask_left)
            + _masked_mean((disp_right - left_disp_in_right).abs(), mask_right)
        )
    return photometric / len(scales), consistency / len(scales)


@dataclass
class DistillationTargets:
    """Self-distillation targets of a batch of windows of ``N`` steps (no gradient)."""

    disparity: torch.Tensor  # [B, N, 1, H, W] measured disparity, fraction of the width
    disparity_mask: torch.Tensor  # [B, N, 1, H, W] 1 where block matching measured it
    pose_vec: torch.Tensor  # [B, N, 6] refined motion of each step, T_prev_cur
    pose_mask: torch.Tensor  # [B, N] 1 where the refinement lowered the photometric error


def distillation_terms(
    outputs: Sequence[StepOutput], targets: DistillationTargets, weights: LossWeights
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the depth and pose distillation terms (:class:`LossWeights`), summed over time."""
    height, width = targets.disparity.shape[-2:]
    depth_term = targets.disparity.new_zeros(())
    pose_term = depth_term.clone()
    axis_weights = torch.tensor(
        [1.0, 1.0, 1.0] + [weights.rotation_weight] * 3, device=targets.pose_vec.device
    )
    for t, out in enumerate(outputs):
        target = targets.disparity[:, t].clamp_min(1e-6).log()
        mask = targets.disparity_mask[:, t]
        for disparity in out.disparities:
            disparity = _resized(disparity, (height, width), "bilinear")
            error = (disparity.log() - target).abs()
            depth_term = depth_term + _masked_mean(error, mask) / len(out.disparities)
        pose_error = ((out.pose_vec - targets.pose_vec[:, t]).abs() * axis_weights).sum(dim=1)
        kept = targets.pose_mask[:, t]
        pose_term = pose_term + (pose_error * kept).sum() / kept.sum().clamp_min(1.0)
    return depth_term, pose_term


def generator_loss(
    outputs: Sequence[StepOutput],
    left_seq: torch.Tensor,
    right_seq: torch.Tensor | None,
    intrinsics: torch.Tensor,
    baseline: torch.Tensor,
    critics: Sequence[nn.Module],
    weights: LossWeights,
    distillation: DistillationTargets | None = None,
) -> dict[str, torch.Tensor]:
    """Return ``alpha L_g^D + beta L_g^N + gamma L_g^d`` (eq. 7), the extras, and every term.

    Keys: ``total``; ``adversarial`` (``L_g^D``), ``error`` (``L_g^N``), ``consistency``
    (``L_g^d``), ``smoothness``, ``depth_distillation``, ``pose_distillation`` (zero without
    ``distillation`` targets); and, as parts of ``error`` for logging, ``temporal`` and
    ``stereo`` (the bottom layer's two photometric errors, summed over time).
    Without ``right_seq`` the stereo, consistency and smoothness-of-right terms are zero.
    The critics only score here: no gradient reaches their parameters.
    """
    num_layers = len(outputs[0].errors) - 1
    if len(critics) != num_layers + 1:
        raise ValueError(f"{len(critics)} critics for a network of {num_layers + 1} layers")
    if left_seq.shape[1] != len(outputs):
        raise ValueError(f"left_seq has {left_seq.shape[1]} frames, outputs {len(outputs)}")
    layer_weights = weights.layers(num_layers)
    time_weights = weights.times(len(outputs))
    baseline = torch.as_tensor(baseline, dtype=left_seq.dtype, device=left_seq.device)
    baseline = baseline.reshape(-1).expand(left_seq.shape[0])
    zero = left_seq.new_zeros(())
    adversarial, error, consistency, smooth = zero, zero, zero, zero
    temporal_total, stereo_total = zero, zero

    with _frozen(critics):
        for layer, critic in enumerate(critics):
            fake = torch.cat([out.predictions[layer] for out in outputs])
            adversarial = adversarial - layer_weights[layer] * critic(fake).mean()

    for t, out in enumerate(outputs):
        left = left_seq[:, t]
        temporal = photometric_error(left, out.reconstruction, out.valid_mask, weights)
        bottom = temporal
        temporal_total = temporal_total + temporal
        if right_seq is not None:
            right = right_seq[:, t]
            stereo, lr = _stereo_terms(out, left, right, intrinsics, baseline, weights)
            bottom = bottom + weights.stereo_weight * stereo
            stereo_total = stereo_total + stereo
            consistency = consistency + lr
        layer_sum = layer_weights[0] * bottom
        for layer in range(1, num_layers + 1):
            if weights.detach_layer_targets:
                layer_error = error_unit(out.targets[layer].detach(), out.predictions[layer])
            else:
                layer_error = out.errors[layer]
            layer_sum = layer_sum + layer_weights[layer] * layer_error.mean()
        error = error + time_weights[t] * layer_sum
        if weights.smoothness_weight > 0:
            views = [(out.disparities, left)]
            if right_seq is not None and out.right_disparities is not None:
                views.append((out.right_disparities, right_seq[:, t]))
            for disparities, image in views:
                for scale, disparity in enumerate(disparities):
                    smooth = smooth + smoothness(disparity, image) / 2**scale / len(views)

    depth_distillation, pose_distillation = zero, zero
    if distillation is not None:
        depth_distillation, pose_distillation = distillation_terms(outputs, distillation, weights)

    total = (
        weights.alpha * adversarial
        + weights.beta * error
        + weights.gamma * consistency
        + weights.smoothness_weight * smooth
        + weights.depth_distillation_weight * depth_distillation
        + weights.pose_distillation_weight * pose_distillation
    )
    return {
        "total": total,
        "adversarial": adversarial,
        "error": error,
        "consistency": consistency,
        "smoothness": smooth,
        "depth_distillation": depth_distillation,
        "pose_distillation": pose_distillation,
        "temporal": temporal_total,
        "stereo": stereo_total,
    }
