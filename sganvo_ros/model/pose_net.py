"""The ego-motion estimator: VGG-style 3x3 convolutions, then decoupled FC heads."""

from __future__ import annotations

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros.model.config import SGANVOConfig
from sganvo_ros.model.layers import conv

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU}


def _head(
    in_channels: int, hidden: tuple[int, ...], scale: float, activation: str
) -> nn.Sequential:
    widths = (in_channels, *hidden)
    layers: list[nn.Module] = []
    for a, b in pairwise(widths):
        layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
    out = nn.Linear(widths[-1], 3)
    with torch.no_grad():
        # Near-zero first estimates: early reconstructions are then close to I_{t-1}, whose
        # error is small and smooth, instead of a random jump.
        out.weight.normal_(0.0, 1e-3)
        out.bias.zero_()
    return nn.Sequential(*layers, out, _Scale(scale))


class _Scale(nn.Module):
    """Multiply by a constant, so the head's raw outputs live near unit size."""

    def __init__(self, scale: float) -> None:
        super().__init__()
        self.scale = scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale


_GROUP_CHANNELS = 8  # channels per GroupNorm group


def _norm(channels: int, kind: str) -> nn.Module:
    if kind == "none":
        return nn.Identity()
    return nn.GroupNorm(max(1, channels // _GROUP_CHANNELS), channels)


class PoseNet(nn.Module):
    """``[I_{t-1}, I_t, R^0_t] -> [tx, ty, tz, rx, ry, rz]``, the pose vector of ``T_prev_cur``.

    Translation and rotation come from two separate groups of fully connected layers after
    the last convolution (the paper's decoupling). Both read the last feature map averaged
    over a ``pose_pool_size`` grid of cells: at 416x128 the map is 1x4 and the 1x4 grid is
    the paper's flattening, so the heads know where in the image a feature lies (a turn
    shifts every column alike, a forward motion pushes the left and right ones apart), while
    other image sizes still give the heads their fixed input. A single cell (the global
    mean, version 1 checkpoints) throws that away and learns turns several times slower.

    With ``pose_norm: group`` each convolution is followed by a GroupNorm. Without it the
    averaged features of unnormalised ReLU convolutions barely depend on the input (0.4 %
    across frames at initialisation) and the heads' ReLUs die one by one until the output
    is a constant (``docs/model.md``, "The pose collapse").
    """

    def __init__(self, config: SGANVOConfig) -> None:
        super().__init__()
        widths = (6 + config.r0_channels, *config.pose_channels)
        self.convs = nn.ModuleList(conv(a, b, stride=2) for a, b in pairwise(widths))
        self.norms = nn.ModuleList(_norm(b, config.pose_norm) for b in config.pose_channels)
        self.pool_size = tuple(config.pose_pool_size)
        pooled = widths[-1] * self.pool_size[0] * self.pool_size[1]
        self.translation = _head(
            pooled,
            config.pose_fc_channels,
            config.pose_translation_scale,
            config.pose_activation,
        )
        self.rotation = _head(
            pooled, config.pose_fc_channels, config.pose_rotation_scale, config.pose_activation
        )

    def forward(
        self, previous: torch.Tensor, current: torch.Tensor, r0: torch.Tensor
    ) -> torch.Tensor:
        features = self.features(previous, current, r0)
        return torch.cat([self.translation(features), self.rotation(features)], dim=1)

    def features(
        self, previous: torch.Tensor, current: torch.Tensor, r0: torch.Tensor
    ) -> torch.Tensor:
        """Return the pooled features both heads read, ``[B, C]`` (the collapse tests watch)."""
        x = torch.cat([previous, current, r0], dim=1)
        for layer, norm in zip(self.convs, self.norms, strict=True):
            x = F.relu(norm(layer(x)))
        return F.adaptive_avg_pool2d(x, self.pool_size).flatten(1)
