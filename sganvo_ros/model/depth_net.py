"""The depth estimator: an encoder-decoder whose outputs are up-scaled by sub-pixel branches.

Each decoder level ``k`` (features at ``1 / 2**k`` of the input) ends in a sub-pixel branch,
as the paper takes from SuperDepth and ESPCN: three stride-1 convolutions (64, 32 and
``2**2 = 4`` channels in the paper preset) and a PixelShuffle that turns the 4 channels into
one disparity map at twice the resolution, so the finest output is full size while no
decoder layer runs at full size.

Between decoder levels the paper also replaces the *UpSample* of the features by a sub-pixel
convolution (``decoder_upsampling: subpixel``): a 3x3 convolution at the coarse size to four
times the channels, then a PixelShuffle. It costs the same multiply-accumulates as the
nearest-neighbour up-sampling followed by a 3x3 convolution at the fine size that it
replaces (``nearest``, the version 1 checkpoints), and learns the up-scaling instead of
copying pixels.
"""

from __future__ import annotations

import math
from itertools import pairwise

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros.model.config import SGANVOConfig
from sganvo_ros.model.layers import conv

_UPSCALE = 2


class SubPixelBranch(nn.Module):
    """Convolutions to ``UPSCALE**2`` channels and a PixelShuffle: features -> 2x disparity."""

    def __init__(self, in_channels: int, hidden: tuple[int, ...], initial_logit: float) -> None:
        super().__init__()
        widths = (in_channels, *hidden)
        self.hidden = nn.ModuleList(conv(a, b) for a, b in pairwise(widths))
        self.out = conv(widths[-1], _UPSCALE**2)
        with torch.no_grad():
            self.out.weight.mul_(0.1)
            self.out.bias.fill_(initial_logit)
        self.shuffle = nn.PixelShuffle(_UPSCALE)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        x = features
        for layer in self.hidden:
            x = F.elu(layer(x))
        return self.shuffle(self.out(x))


class DepthNet(nn.Module):
    """``[I, R^0] -> `` multi-scale disparity as a fraction of the image width, finest first."""

    def __init__(self, config: SGANVOConfig) -> None:
        super().__init__()
        self.min_disparity = config.min_disparity
        self.max_disparity = config.max_disparity
        enc = config.depth_encoder_channels
        dec = config.depth_decoder_channels
        widths = (3 + config.r0_channels, *enc)
        self.encoder = nn.ModuleList(
            nn.ModuleList([conv(widths[k], widths[k + 1], stride=2), conv(enc[k], enc[k])])
            for k in range(len(enc))
        )
        # Decoder level k (k = len(dec)-1 ... 0) sits at 1/2**(k+1) of the input; its input is
        # the level above (the encoder bottleneck for the coarsest) and the encoder skip.
        above = (*dec[1:], enc[-1])
        self.subpixel_upsampling = config.decoder_upsampling == "subpixel"
        factor = _UPSCALE**2 if self.subpixel_upsampling else 1
        self.upconvs = nn.ModuleList(conv(above[k], factor * dec[k]) for k in range(len(dec)))
        self.iconvs = nn.ModuleList(conv(dec[k] + enc[k], dec[k]) for k in range(len(dec)))
        fraction = (config.initial_disparity - self.min_disparity) / (
            self.max_disparity - self.min_disparity
        )
        logit = math.log(fraction / (1.0 - fraction))
        self.branches = nn.ModuleList(
            SubPixelBranch(dec[k], config.subpixel_channels, logit) for k in range(len(dec))
        )

    def forward(
        self, image: torch.Tensor, r0: torch.Tensor, finest_only: bool = False
    ) -> list[torch.Tensor]:
        """Disparities at every decoder level, finest first; ``finest_only`` for inference.

        The coarser outputs exist for the multi-scale training losses; inference reads the
        finest alone, and skipping the other branches leaves it unchanged (they only read
        the decoder's features, never feed them).
        """
        x = torch.cat([image, r0], dim=1)
        skips = []
        for down, same in self.encoder:
            x = F.elu(same(F.elu(down(x))))
            skips.append(x)
        disparities = []
        for k in reversed(range(len(self.upconvs))):
            if self.subpixel_upsampling:
                x = F.pixel_shuffle(self.upconvs[k](x), _UPSCALE)
            else:
                x = self.upconvs[k](F.interpolate(x, size=skips[k].shape[-2:], mode="nearest"))
            x = F.elu(x)
            x = F.elu(self.iconvs[k](torch.cat([x, skips[k]], dim=1)))
            if finest_only and k > 0:
                continue
            logits = self.branches[k](x)
            span = self.max_disparity - self.min_disparity
            disparities.append(self.min_disparity + span * torch.sigmoid(logits))
        return disparities[::-1]
