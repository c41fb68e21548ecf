"""Building blocks the paper names: ConvLSTM, error units, A-units and A_hat-units."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def conv(in_channels: int, out_channels: int, kernel: int = 3, stride: int = 1) -> nn.Conv2d:
    """Return a 'same'-padded convolution, so stride 2 halves even sizes exactly."""
    return nn.Conv2d(in_channels, out_channels, kernel, stride=stride, padding=kernel // 2)


def error_unit(target: torch.Tensor, prediction: torch.Tensor) -> torch.Tensor:
    """Compute ``E = [ReLU(A - A_hat); ReLU(A_hat - A)]`` (paper eqs. 3-4), split by sign."""
    return torch.cat([F.relu(target - prediction), F.relu(prediction - target)], dim=1)


class ConvLSTMCell(nn.Module):
    """Convolutional LSTM: all four gates from one 3x3 convolution over ``[x, h]``."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel: int = 3) -> None:
        super().__init__()
        self.hidden_channels = hidden_channels
        self.gates = conv(in_channels + hidden_channels, 4 * hidden_channels, kernel)
        with torch.no_grad():
            # Forget gate bias 1: the memory is kept by default early in training.
            self.gates.bias.zero_()
            self.gates.bias[hidden_channels : 2 * hidden_channels].fill_(1.0)

    def forward(
        self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor]:
        hidden, cell = state
        i, f, o, g = self.gates(torch.cat([x, hidden], dim=1)).chunk(4, dim=1)
        cell = torch.sigmoid(f) * cell + torch.sigmoid(i) * torch.tanh(g)
        hidden = torch.sigmoid(o) * torch.tanh(cell)
        return hidden, cell


def max_pool_2x2(x: torch.Tensor) -> torch.Tensor:
    """``F.max_pool2d(x, 2)``, the same values, as three element-wise maxima of strided views.

    On one CPU thread PyTorch's pooling kernel takes about 2 ms for the bottom layer's
    ``[1, 8, 128, 416]`` map; these maxima take a tenth of that.
    """
    height, width = x.shape[-2] // 2 * 2, x.shape[-1] // 2 * 2
    x = x[..., :height, :width]
    top = torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2])
    return torch.maximum(top, torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))


class AUnit(nn.Module):
    """``A^l = MaxPool(ReLU(Conv(E^{l-1})))`` (paper eq. 5): the next layer's target."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = conv(in_channels, out_channels)

    def forward(self, error: torch.Tensor) -> torch.Tensor:
        return max_pool_2x2(F.relu(self.conv(error)))


class AHatUnit(nn.Module):
    """``A_hat^l = ReLU(Conv(R^l))`` (paper eq. 6): the higher layers' generator."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.conv = conv(in_channels, out_channels)

    def forward(self, hidden: torch.Tensor) -> torch.Tensor:
        return F.relu(self.conv(hidden))
