"""The per-layer WGAN critic of the paper's Table I.

Conv1-4 are 5x5, stride 2, with 16/32/64/128 filters and a SELU after each; Conv5 is 4x4,
stride 1, to one channel. Table I gives no padding. Conv1-4 pad by 2 so each halves the map,
and Conv5 pads only a map smaller than 4x4, up to 4x4 (zeros), so the critic also scores
the small maps of the higher layers (``A^2`` of a 416x128 input is 104x32 and reaches Conv5
as 7x2). The score of a sample is the mean of Conv5's output map.
"""

from __future__ import annotations

from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros.model.config import SGANVOConfig

TABLE_I_FILTERS = (16, 32, 64, 128)
_FINAL_KERNEL = 4


class Critic(nn.Module):
    """One discriminator of Table I: image-like ``[B, C, H, W]`` -> score ``[B]``."""

    def __init__(self, in_channels: int) -> None:
        super().__init__()
        widths = (in_channels, *TABLE_I_FILTERS)
        self.convs = nn.ModuleList(
            nn.Conv2d(a, b, 5, stride=2, padding=2) for a, b in pairwise(widths)
        )
        # No bias on Conv5: a constant added to every score cancels in each WGAN term.
        self.final = nn.Conv2d(widths[-1], 1, _FINAL_KERNEL, stride=1, bias=False)
        for layer in [*self.convs, self.final]:
            # LeCun-normal initialisation keeps SELU activations self-normalising.
            nn.init.kaiming_normal_(layer.weight, nonlinearity="linear")
        for layer in self.convs:
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.convs:
            x = F.selu(layer(x))
        pad_h = max(0, _FINAL_KERNEL - x.shape[-2])
        pad_w = max(0, _FINAL_KERNEL - x.shape[-1])
        if pad_h or pad_w:
            x = F.pad(x, (pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2))
        return self.final(x).mean(dim=(1, 2, 3))


class SGANVOCritics(nn.ModuleList):
    """One critic per layer: layer 0 scores ``I_t`` against ``I_hat_t``, layer l ``A^l``."""

    def __init__(self, config: SGANVOConfig) -> None:
        super().__init__(
            Critic(config.a_channels(layer)) for layer in range(config.num_layers + 1)
        )
