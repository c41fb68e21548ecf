"""The ego-motion estimator: VGG-style 3x3 convolutions, then decoupled FC heads."""

from __future__ import annotations

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros.model.config import SGANVOConfig
from sganvo_ros.model.layers import conv


def _head(in_channels: int, hidden: tuple[int, ...], scale: float) -> nn.Sequential:
    widths = (in_channels, *hidden)
    layers: list[nn.Module] = []
    for a, b in pairwise(widths):
        layers += [nn.Linear(a, b), nn.ReLU(inplace=True)]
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


class PoseNet(nn.Module):
    """``[I_{t-1}, I_t, R^0_t] -> [tx, ty, tz, rx, ry, rz]``, the pose vector of ``T_prev_cur``.

    Translation and rotation come from two separate groups of fully connected layers after
    the last convolution (the paper's decoupling); both read the globally averaged features,
    which keeps the heads independent of the image size.
    """

    def __init__(self, config: SGANVOConfig) -> None:
        super().__init__()
        widths = (6 + config.r0_channels, *config.pose_channels)
        self.convs = nn.ModuleList(conv(a, b, stride=2) for a, b in pairwise(widths))
        self.translation = _head(
            widths[-1], config.pose_fc_channels, config.pose_translation_scale
        )
        self.rotation = _head(widths[-1], config.pose_fc_channels, config.pose_rotation_scale)

    def forward(
        self, previous: torch.Tensor, current: torch.Tensor, r0: torch.Tensor
    ) -> torch.Tensor:
        x = torch.cat([previous, current, r0], dim=1)
        for layer in self.convs:
            x = F.relu(layer(x))
        features = x.mean(dim=(2, 3))
        return torch.cat([self.translation(features), self.rotation(features)], dim=1)
