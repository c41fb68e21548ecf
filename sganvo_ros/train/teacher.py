"""Self-distillation targets: what the odometer's own stages make of each training window.

Beyond the paper. The odometer corrects the network's depth with stereo block matching and
refines the network's motion by direct photometric alignment under that depth
(:mod:`sganvo_ros.vo.stereo_depth`, :mod:`sganvo_ros.vo.motion_refinement`). Neither uses ground
truth, and both are far more accurate than the network is for most of its training. So on
every training window they run on the same augmented images the network saw, started from
the network's own estimates (or standing still, or those estimates backwards, whichever
explains the images best), and their results become extra targets: the matched
disparities for the depth network, the refined motions for the pose network
(``LossWeights.depth_distillation_weight`` and ``pose_distillation_weight``). As the network
improves, so do the refinement's starting points: teacher and student move together.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from sganvo_ros.geometry import disparity_to_depth, increment_to_mat, mat_to_pose_vec
from sganvo_ros.losses import DistillationTargets
from sganvo_ros.model import SGANVOConfig, StepOutput
from sganvo_ros.vo.motion_refinement import RefinementConfig, refine_motion
from sganvo_ros.vo.stereo_depth import StereoDepthFusion


def _to_uint8(image: torch.Tensor) -> np.ndarray:
    """``[3, H, W]`` in [0, 1] -> ``[H, W, 3]`` uint8, what the block matcher takes."""
    scaled = (image.detach().float().clamp(0, 1) * 255.0).round().to(torch.uint8)
    return np.ascontiguousarray(scaled.permute(1, 2, 0).cpu().numpy())


_TURN_OFFSETS_DEG = (-4.0, -2.0, 2.0, 4.0)


def _turned(degrees: float, dtype: torch.dtype) -> torch.Tensor:
    """Return a turn by ``degrees`` about the camera's vertical axis (y, down: optical frame)."""
    return increment_to_mat(torch.tensor([0.0, 0.0, 0.0, 0.0, math.radians(degrees), 0.0])).to(
        dtype
    )


def _other_starts(start: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Return the starts besides the network's motion: still, it backwards, and it turned.

    The alignment starts from whichever explains the coarsest level best, so the targets do
    not depend on the network being nearly right. A network that reads its turn and step
    from the scene gives a time-reversed window the forward motion, and from a step 2 m the
    wrong way the alignment kept a wrong target for a third of such pairs (``docs/model.md``,
    "The appearance shortcut"); with standing still and the motion backwards, for one in 60
    and none of the same pairs forwards. The turned starts cover a turn the scene does not
    show (the rotation augmentation's), a few degrees either way of the network's.
    """
    turns = (start @ _turned(offset, start.dtype) for offset in _TURN_OFFSETS_DEG)
    return (torch.eye(4, dtype=start.dtype), torch.linalg.inv(start), *turns)


class OdometerTeacher:
    """Runs the odometer's stereo matching and motion refinement over training windows."""

    def __init__(
        self, config: SGANVOConfig, refinement: RefinementConfig, refine_motions: bool = True
    ) -> None:
        """``refine_motions`` False: disparity targets only (no pose distillation to feed)."""
        self.refine_motions = refine_motions
        self.width = config.width
        self.min_disparity_px = config.min_disparity * config.width
        self.max_disparity_px = config.max_disparity * config.width
        self.fusion = StereoDepthFusion(self.max_disparity_px)
        self.refinement = refinement

    def _measure(self, left: torch.Tensor, right: torch.Tensor) -> np.ndarray:
        """SGBM disparity (px, NaN where unmatched) of one ``[3, H, W]`` pair in [0, 1]."""
        return self.fusion.measure(_to_uint8(left), _to_uint8(right))

    @torch.no_grad()
    def targets(
        self,
        outputs: list[StepOutput],
        left_seq: torch.Tensor,
        right_seq: torch.Tensor,
        intrinsics: torch.Tensor,
        baseline: torch.Tensor,
        previous: torch.Tensor | None,
    ) -> DistillationTargets:
        """Targets for ``outputs`` of ``left_seq``/``right_seq`` ``[B, N, 3, H, W]``.

        ``previous`` ``[B, 3, H, W]`` is the image before the window (None: the first step
        has no motion to refine, and its pose target is masked out). Without
        ``refine_motions`` every pose target is masked out.
        """
        batch, steps = left_seq.shape[:2]
        disparity = torch.zeros(batch, steps, 1, *left_seq.shape[-2:])
        mask = torch.zeros_like(disparity)
        pose_vec = torch.zeros(batch, steps, 6)
        pose_mask = torch.zeros(batch, steps)
        for b in range(batch):
            k = intrinsics[b].detach().float().cpu()
            for t in range(steps):
                left = left_seq[b, t].detach().float().cpu()
                measured = self._measure(left, right_seq[b, t])
                valid = np.isfinite(measured)
                disparity[b, t, 0] = torch.from_numpy(np.where(valid, measured, 0.0) / self.width)
                mask[b, t, 0] = torch.from_numpy(valid.astype(np.float32))
                if not self.refine_motions or (t == 0 and previous is None):
                    continue
                source = previous[b] if t == 0 else left_seq[b, t - 1]
                network = outputs[t].disparities[0][b, 0].detach().float().cpu().numpy()
                fused_px = self.fusion.fill(measured, network * self.width)
                fused_px = np.clip(fused_px, self.min_disparity_px, self.max_disparity_px)
                depth = disparity_to_depth(
                    torch.from_numpy(fused_px)[None, None], k[0, 0], float(baseline[b])
                )
                start = outputs[t].t_prev_cur[b].detach().float().cpu()
                refined = refine_motion(
                    source.detach().float().cpu()[None],
                    left[None],
                    depth,
                    start,
                    k,
                    self.refinement,
                    alternatives=_other_starts(start),
                )
                if refined.kept:
                    pose_vec[b, t] = mat_to_pose_vec(refined.motion[None].float())[0]
                    pose_mask[b, t] = 1.0
        device = left_seq.device
        return DistillationTargets(
            disparity.to(device), mask.to(device), pose_vec.to(device), pose_mask.to(device)
        )
