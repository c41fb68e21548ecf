"""The SGANVO stack: recurrent representations, bottom-layer generator and higher layers.

One time step follows the paper's eq. (1) and Section II: first a top-down pass updates
``R^L ... R^0`` from ``E^l_{t-1}``, ``R^l_{t-1}`` and the up-sampled ``R^{l+1}_t``; then the
bottom layer estimates depth and motion from ``R^0_t`` and reconstructs ``I_t`` from
``I_{t-1}``, and a bottom-up pass computes ``E^0_t, A^1_t, A_hat^1_t, E^1_t, ...``.
The state is passed in and out explicitly, so the node and the trainer own it. The three
passes are methods of their own: a frame's depth and motion need only the middle one, once
the top-down pass is done, and inference runs the other two between frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from sganvo_ros import geometry
from sganvo_ros.model.config import SGANVOConfig
from sganvo_ros.model.depth_net import DepthNet
from sganvo_ros.model.layers import AHatUnit, AUnit, ConvLSTMCell, error_unit
from sganvo_ros.model.pose_net import PoseNet

# The generator's parts, by attribute name: what ``sganvo-train``'s ``optim.frozen`` may name.
GENERATOR_PARTS = ("cells", "a_units", "a_hat_units", "depth_net", "pose_net")
Hidden = list[tuple[torch.Tensor, torch.Tensor]]  # (h, c) of each R^l, bottom first


@dataclass
class SGANVOState:
    """Recurrent state between steps: ``(h, c)`` of each ``R^l``, ``E^l_{t-1}``, ``I_{t-1}``."""

    hidden: Hidden
    errors: list[torch.Tensor]
    previous_image: torch.Tensor | None

    def detach(self) -> SGANVOState:
        """Return a copy cut from the autograd graph (truncated BPTT, inference)."""
        return SGANVOState(
            hidden=[(h.detach(), c.detach()) for h, c in self.hidden],
            errors=[e.detach() for e in self.errors],
            previous_image=None if self.previous_image is None else self.previous_image.detach(),
        )


@dataclass
class GeneratedFrame:
    """What the bottom layer's generators give for one frame: all inference reads of a step.

    ``previous``: the image the motion starts from (the frame itself on the first step).
    """

    disparities: list[torch.Tensor]
    right_disparities: list[torch.Tensor] | None
    depth: torch.Tensor
    pose_vec: torch.Tensor
    t_prev_cur: torch.Tensor
    previous: torch.Tensor


@dataclass
class StepOutput(GeneratedFrame):
    """Everything one step estimates: the generators' frame and what the bottom-up pass made.

    The losses read the lists; inference reads the generated frame alone.
    """

    reconstruction: torch.Tensor
    valid_mask: torch.Tensor
    targets: list[torch.Tensor]
    predictions: list[torch.Tensor]
    errors: list[torch.Tensor]


class SGANVO(nn.Module):
    """The generators of every layer: ConvLSTMs, error units, DepthNet, PoseNet."""

    def __init__(self, config: SGANVOConfig) -> None:
        super().__init__()
        self.config = config
        layers = config.num_layers
        cells = []
        for layer in range(layers + 1):
            above = config.r_channels(layer + 1) if layer < layers else 0
            error_channels = 2 * config.a_channels(layer)
            cells.append(
                ConvLSTMCell(error_channels + above, config.r_channels(layer)),
            )
        self.cells = nn.ModuleList(cells)
        self.a_units = nn.ModuleList(
            AUnit(2 * config.a_channels(layer - 1), config.a_channels(layer))
            for layer in range(1, layers + 1)
        )
        self.a_hat_units = nn.ModuleList(
            AHatUnit(config.r_channels(layer), config.a_channels(layer))
            for layer in range(1, layers + 1)
        )
        self.depth_net = DepthNet(config)
        self.pose_net = PoseNet(config)

    def initial_state(
        self,
        batch: int,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> SGANVOState:
        """Zero hidden states and errors (the paper's ``S^l = 0``) and no previous image."""
        cfg = self.config
        hidden = []
        errors = []
        for layer in range(cfg.num_layers + 1):
            shape = (batch, cfg.r_channels(layer), *cfg.r_size(layer))
            hidden.append(
                (
                    torch.zeros(shape, device=device, dtype=dtype),
                    torch.zeros(shape, device=device, dtype=dtype),
                )
            )
            error_shape = (batch, 2 * cfg.a_channels(layer), *cfg.a_size(layer))
            errors.append(torch.zeros(error_shape, device=device, dtype=dtype))
        return SGANVOState(hidden=hidden, errors=errors, previous_image=None)

    def reset_hidden(self, state: SGANVOState) -> SGANVOState:
        """Zero the hidden states and errors but keep ``I_{t-1}``, so motion stays measurable."""
        ref = state.errors[0]
        fresh = self.initial_state(ref.shape[0], device=ref.device, dtype=ref.dtype)
        fresh.previous_image = state.previous_image
        return fresh

    def step(
        self,
        left: torch.Tensor,
        state: SGANVOState,
        intrinsics: torch.Tensor,
        baseline: torch.Tensor,
        right: torch.Tensor | None = None,
        finest_only: bool = False,
    ) -> tuple[StepOutput, SGANVOState]:
        """Run one time step on ``left`` (and ``right`` for the stereo losses).

        ``finest_only``: ``disparities`` holds the finest scale alone, which is all inference
        reads (the multi-scale losses need the others); nothing else changes. The step is
        :meth:`top_down`, :meth:`generate` and :meth:`bottom_up` in turn.
        """
        baseline = self._check_inputs(left, state, intrinsics, baseline, right)
        hidden = self.top_down(state)
        generated = self.generate(
            left, hidden, state.previous_image, intrinsics, baseline, right, finest_only
        )
        return self.bottom_up(left, generated, intrinsics, hidden)

    def top_down(self, state: SGANVOState) -> Hidden:
        """Eq. (1): ``R^l_t = ConvLSTM(E^l_{t-1}, R^l_{t-1}, UpSample(R^{l+1}_t))``, top first.

        It reads the state after ``t-1`` alone, no image of frame ``t``, so inference may
        run it before that frame arrives (:mod:`sganvo_ros.vo.network_pass`).
        """
        cfg = self.config
        top_down: Hidden = []  # top first here, turned bottom first below
        for layer in reversed(range(cfg.num_layers + 1)):
            h_prev, c_prev = state.hidden[layer]
            error = state.errors[layer]
            if layer == 0 and cfg.r0_scale > 1:
                error = F.avg_pool2d(error, cfg.r0_scale)
            inputs = [error]
            if top_down:
                above = top_down[-1][0]
                inputs.append(F.interpolate(above, size=h_prev.shape[-2:], mode="nearest"))
            top_down.append(self.cells[layer](torch.cat(inputs, dim=1), (h_prev, c_prev)))
        return top_down[::-1]

    def generate(
        self,
        left: torch.Tensor,
        hidden: Hidden,
        previous_image: torch.Tensor | None,
        intrinsics: torch.Tensor,
        baseline: torch.Tensor,
        right: torch.Tensor | None = None,
        finest_only: bool = False,
    ) -> GeneratedFrame:
        """Run the bottom layer's generators on frame ``t``: its depth and motion from ``t-1``.

        ``hidden``: :meth:`top_down`'s states for this frame; ``baseline``: ``[B]`` metres.
        """
        batch, _, height, width = left.shape
        r0 = hidden[0][0]
        if self.config.r0_scale > 1:
            r0 = F.interpolate(r0, size=(height, width), mode="bilinear", align_corners=False)
        disparities = self.depth_net(left, r0, finest_only)
        right_disparities = None if right is None else self.depth_net(right, r0, finest_only)
        fx = intrinsics[:, 0, 0].reshape(batch, 1, 1, 1)
        depth = geometry.disparity_to_depth(
            disparities[0] * width, fx, baseline.reshape(batch, 1, 1, 1)
        )
        if previous_image is None:
            # The first frame is its own previous frame: the motion is the identity.
            previous = left
            pose_vec = left.new_zeros(batch, 6)
        else:
            previous = previous_image
            pose_vec = self.pose_net(previous, left, r0)
        return GeneratedFrame(
            disparities=disparities,
            right_disparities=right_disparities,
            depth=depth,
            pose_vec=pose_vec,
            t_prev_cur=geometry.pose_vec_to_mat(pose_vec),
            previous=previous,
        )

    def bottom_up(
        self,
        left: torch.Tensor,
        generated: GeneratedFrame,
        intrinsics: torch.Tensor,
        hidden: Hidden,
    ) -> tuple[StepOutput, SGANVOState]:
        """Reconstruct ``I_t`` and compute ``E^0_t, A^1_t, A_hat^1_t, E^1_t, ...``.

        Only the next step reads the errors it makes, never this frame's depth or motion.
        """
        reconstruction, valid = geometry.inverse_warp(
            generated.previous, generated.depth, generated.t_prev_cur, intrinsics
        )
        targets = [left]
        predictions = [reconstruction]
        errors = [error_unit(left, reconstruction)]
        for layer in range(1, self.config.num_layers + 1):
            targets.append(self.a_units[layer - 1](errors[-1]))
            predictions.append(self.a_hat_units[layer - 1](hidden[layer][0]))
            errors.append(error_unit(targets[-1], predictions[-1]))

        output = StepOutput(
            **vars(generated),
            reconstruction=reconstruction,
            valid_mask=valid,
            targets=targets,
            predictions=predictions,
            errors=errors,
        )
        return output, SGANVOState(hidden=hidden, errors=errors, previous_image=left)

    def forward_window(
        self,
        left_seq: torch.Tensor,
        intrinsics: torch.Tensor,
        baseline: torch.Tensor,
        right_seq: torch.Tensor | None = None,
        state: SGANVOState | None = None,
    ) -> tuple[list[StepOutput], SGANVOState]:
        """Run :meth:`step` over ``[B, N, 3, H, W]`` frames, from zero states by default."""
        if left_seq.dim() != 5:
            raise ValueError(
                f"left_seq must be [B, N, 3, H, W], got shape {tuple(left_seq.shape)}"
            )
        if right_seq is not None and right_seq.shape != left_seq.shape:
            raise ValueError(
                f"right_seq shape {tuple(right_seq.shape)} differs from left_seq shape "
                f"{tuple(left_seq.shape)}"
            )
        if state is None:
            state = self.initial_state(
                left_seq.shape[0], device=left_seq.device, dtype=left_seq.dtype
            )
        outputs = []
        for t in range(left_seq.shape[1]):
            right = None if right_seq is None else right_seq[:, t]
            output, state = self.step(left_seq[:, t], state, intrinsics, baseline, right)
            outputs.append(output)
        return outputs, state

    def forward(self, *args, **kwargs) -> tuple[list[StepOutput], SGANVOState]:
        """Alias of :meth:`forward_window`, so hooks and ``model(...)`` work."""
        return self.forward_window(*args, **kwargs)

    def _check_inputs(
        self,
        left: torch.Tensor,
        state: SGANVOState,
        intrinsics: torch.Tensor,
        baseline: torch.Tensor,
        right: torch.Tensor | None,
    ) -> torch.Tensor:
        cfg = self.config
        accepted = f"[B, 3, {cfg.height}, {cfg.width}] (the config's height x width)"
        for name, image in (("left", left), ("right", right)):
            if image is None:
                continue
            if (
                image.dim() != 4
                or image.shape[1] != 3
                or image.shape[-2:]
                != (
                    cfg.height,
                    cfg.width,
                )
            ):
                raise ValueError(
                    f"{name} image has shape {tuple(image.shape)}; this network takes {accepted}"
                )
        batch = left.shape[0]
        if right is not None and right.shape != left.shape:
            raise ValueError(
                f"right image shape {tuple(right.shape)} differs from left {tuple(left.shape)}"
            )
        if state.errors[0].shape[0] != batch:
            raise ValueError(
                f"state holds batch {state.errors[0].shape[0]} but the image has batch {batch}"
            )
        if state.previous_image is not None and state.previous_image.shape != left.shape:
            raise ValueError(
                f"state's previous image has shape {tuple(state.previous_image.shape)}, "
                f"the current one {tuple(left.shape)}"
            )
        if intrinsics.shape != (batch, 3, 3):
            raise ValueError(f"intrinsics must be [{batch}, 3, 3], got {tuple(intrinsics.shape)}")
        baseline = torch.as_tensor(baseline, dtype=left.dtype, device=left.device)
        if baseline.numel() == 1:
            baseline = baseline.reshape(1).expand(batch)
        if baseline.shape != (batch,):
            raise ValueError(f"baseline must be [{batch}] metres, got {tuple(baseline.shape)}")
        for name, value in (
            ("left image", left),
            ("right image", right),
            ("intrinsics", intrinsics),
            ("baseline", baseline),
        ):
            if value is not None and not bool(torch.isfinite(value).all()):
                raise ValueError(f"{name} contains NaN or infinite values")
        if not bool((baseline > 0).all()):
            raise ValueError("baseline must be > 0 metres")
        return baseline
