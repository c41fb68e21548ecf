"""Tiny networks and a synthetic stereo drive past a textured plane, for the model tests."""

import math

import torch

from sganvo_ros.model import SGANVOConfig

HEIGHT, WIDTH = 32, 96
FX, BASELINE, PLANE_DEPTH = 100.0, 0.5, 5.0


def tiny_config(num_layers: int = 2, window: int = 3) -> SGANVOConfig:
    return SGANVOConfig(
        height=HEIGHT,
        width=WIDTH,
        window=window,
        num_layers=num_layers,
        r0_channels=4,
        a_channels_base=4,
        r_channels_base=4,
        depth_encoder_channels=(8, 16, 16),
        depth_decoder_channels=(8, 8),
        subpixel_channels=(8, 8),
        pose_channels=(8, 16, 16),
        pose_fc_channels=(16,),
    )


def intrinsics(batch: int = 1) -> torch.Tensor:
    k = torch.tensor([[FX, 0.0, (WIDTH - 1) / 2], [0.0, FX, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    return k.expand(batch, 3, 3).clone()


def plane_view(camera_x: float, camera_z: float) -> torch.Tensor:
    """Render a fronto-parallel textured plane at ``PLANE_DEPTH`` seen from a shifted camera.

    Wavelengths of 15-60 pixels: fine enough to constrain the warp, coarse enough that the
    photometric error is smooth from the initial disparity to the true one.
    """
    v, u = torch.meshgrid(
        torch.arange(HEIGHT, dtype=torch.float32),
        torch.arange(WIDTH, dtype=torch.float32),
        indexing="ij",
    )
    distance = PLANE_DEPTH - camera_z
    x = camera_x + distance * (u - (WIDTH - 1) / 2) / FX
    y = distance * (v - (HEIGHT - 1) / 2) / FX
    gen = torch.Generator().manual_seed(1)
    channels = []
    for _ in range(3):
        value = torch.full_like(x, 0.5)
        for _ in range(4):
            kx, ky = (torch.rand(2, generator=gen) * 2 - 1) * 5
            phase = torch.rand(1, generator=gen) * 2 * math.pi
            value = value + 0.1 * torch.sin(kx * x + ky * y + phase)
        channels.append(value)
    return torch.stack(channels).clamp(0, 1)


def plane_window(
    frames: int, step_x: float = 0.05, step_z: float = 0.3
) -> tuple[torch.Tensor, torch.Tensor]:
    """Stereo frames ``[1, N, 3, H, W]`` of a camera moving by ``(step_x, 0, step_z)``."""
    left = torch.stack([plane_view(k * step_x, k * step_z) for k in range(frames)])
    right = torch.stack([plane_view(k * step_x + BASELINE, k * step_z) for k in range(frames)])
    return left[None], right[None]


def random_window(batch: int, frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(3)
    left = torch.rand(batch, frames, 3, HEIGHT, WIDTH, generator=gen)
    right = torch.rand(batch, frames, 3, HEIGHT, WIDTH, generator=gen)
    return left, right
