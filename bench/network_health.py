"""Is every learned part of the network alive? The network alone, measured part by part.

A good figure from the whole odometer once hid a pose network whose output was a constant
and a layer stack that carried nothing. This runs a checkpoint through the ``Odometer`` with
the refinement and the stereo fusion off (the paper's method) over a synthetic drive and
reports, from hooks on the network's own modules:

- the motion: per-frame yaw correlation with the truth, yaw amplitude (1 = turns as much as
  the camera did) and forward-speed error (``sganvo_ros.evaluate.motion``);
- whether it reads the motion or the scene: each pair run forward and backward
  (``sganvo_ros.evaluate.reversal``; every ``--reversal-every``-th pair);
- PoseNet: how much its pooled features vary across frames (median over channels of
  std / mean), and the dead hidden units of each head (the same value on every frame);
- the stack: per higher layer ``l``, the share of ``A^l`` channels that are silent (their
  spread over frames and pixels under ``SILENT``, a thousandth of the images' range), the
  mean ``|E^l|`` (a stack whose targets collapsed predicts them perfectly: ``E^l -> 0``),
  and the spread of every ``R^l``.

    .venv/bin/python bench/network_health.py [--checkpoint PT ...] [--frames 150] [--rig zed]

Each checkpoint gets one column; the drive (seed 110 along the real KITTI 10, the model
card's held-out drive, or a random drive when ``../shared`` is absent) is rendered once.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from machine import cpu_name

from sganvo_ros.checkpoint import checkpoint_path, shipped_checkpoint
from sganvo_ros.data.camera_rig import RIGS, make_rig
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.synth import synthesize
from sganvo_ros.evaluate.motion import motion_agreement
from sganvo_ros.evaluate.reversal import reversal_agreement
from sganvo_ros.evaluate.trajectory import match_trajectories
from sganvo_ros.vo.odometer import Odometer, OdometerConfig

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_TRAJECTORY = ROOT.parent / "shared" / "data" / "kitti_odometry_gt_poses" / "10.txt"
NETWORK_ALONE = OdometerConfig(refine_iterations=0, stereo_depth=False)
_FLAT = 1e-6
SILENT = 1e-3


def _relative_spread(samples: torch.Tensor) -> float:
    """Median over channels of std / mean |.| across frames; ``samples`` is ``[T, C]``."""
    spread = samples.std(dim=0) / samples.abs().mean(dim=0).clamp_min(1e-12)
    return float(spread.median())


def measure(
    checkpoint: Path, frames: list, gt_poses: np.ndarray, reversal_every: int = 2
) -> dict[str, float]:
    """Run the network alone over ``frames``; return the health figures of one checkpoint."""
    odometer = Odometer.from_checkpoint(checkpoint, config=NETWORK_ALONE)
    model = odometer.model
    seen: dict[str, list[torch.Tensor]] = defaultdict(list)
    hooks = []

    def keep(name):
        def hook(_module, inputs, output):
            seen[name].append((output[0] if isinstance(output, tuple) else output).detach())
            if name == "pose":
                seen["pose_features"].append(model.pose_net.features(*inputs).detach())

        return hook

    hooks.append(model.pose_net.register_forward_hook(keep("pose")))
    for head in ("translation", "rotation"):
        hooks.append(getattr(model.pose_net, head)[1].register_forward_hook(keep(head)))
    for layer, unit in enumerate(model.a_units, start=1):
        hooks.append(unit.register_forward_hook(keep(f"A{layer}")))
    for layer, unit in enumerate(model.a_hat_units, start=1):
        hooks.append(unit.register_forward_hook(keep(f"Ahat{layer}")))
    for layer, cell in enumerate(model.cells):
        hooks.append(cell.register_forward_hook(keep(f"R{layer}")))
    poses = []
    with torch.inference_mode():
        for frame in frames:
            estimate = odometer.step(
                frame.left, None, frame.intrinsics, frame.stamp_ns, frame.baseline
            )
            poses.append(estimate.t_odom_cam)
    for hook in hooks:
        hook.remove()
    numbers = np.arange(len(frames))
    matched = match_trajectories(numbers, gt_poses, numbers, np.stack(poses))
    motion = motion_agreement(matched).to_dict()
    figures = {
        "yaw correlation": motion["yaw_correlation"],
        "yaw amplitude": motion["yaw_amplitude"],
        "forward-speed error %": motion["speed_error_percent"],
    }
    reversal = reversal_agreement(odometer, frames, gt_poses, every=reversal_every).to_dict()
    figures |= {
        "reversal correlation": reversal["reversal_correlation"],
        "motion-part yaw correlation": reversal["motion_yaw_correlation"],
        "appearance share of the yaw": reversal["appearance_share"],
        "reversed pair's forward step m": reversal["reversed_forward_m"],
        "PoseNet feature spread": _relative_spread(torch.cat(seen["pose_features"])),
    }
    for head in ("translation", "rotation"):
        hidden = torch.cat(seen[head])
        figures[f"dead {head} units %"] = 100 * float((hidden.std(dim=0) < _FLAT).float().mean())
    for layer in range(1, len(model.a_units) + 1):
        targets = torch.cat(seen[f"A{layer}"])
        predictions = torch.cat(seen[f"Ahat{layer}"])
        silent = targets.transpose(0, 1).flatten(1).std(dim=1) < SILENT
        figures[f"A^{layer} silent channels %"] = 100 * float(silent.float().mean())
        figures[f"mean |E^{layer}|"] = float((targets - predictions).abs().mean())
    for layer in range(len(model.cells)):
        figures[f"R^{layer} std"] = float(torch.cat(seen[f"R{layer}"]).std())
    return figures


def _cell(value: float | None) -> str:
    if value is None:
        return "-"
    return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--checkpoint", type=checkpoint_path, nargs="+", help="files, or lite / robot"
    )
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--seed", type=int, default=110)
    parser.add_argument("--trajectory", type=Path, default=DEFAULT_TRAJECTORY)
    parser.add_argument("--reversal-every", type=int, default=2)
    parser.add_argument(
        "--rig", choices=sorted(RIGS), default="kitti", help="the camera to film through"
    )
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    checkpoints = args.checkpoint or [shipped_checkpoint()]
    trajectory = args.trajectory if args.trajectory.is_file() else None
    with tempfile.TemporaryDirectory() as folder:
        rig = None if args.rig == "kitti" else make_rig(args.rig)
        size = (416, 128) if rig is None else None
        synthesize(
            Path(folder), "00", args.frames, size, args.seed, trajectory=trajectory, rig=rig
        )
        sequence = KittiSequence(folder, "00")
        frames = list(sequence.frames())
        gt_poses = sequence.poses
    columns = [measure(path, frames, gt_poses, args.reversal_every) for path in checkpoints]
    drive = f"{trajectory.name if trajectory else 'a random drive'}, seed {args.seed}"
    drive += "" if rig is None else f", through the {args.rig} rig"
    print(f"The network alone over {len(frames)} frames ({drive}); {cpu_name()}\n")
    print("| | " + " | ".join(f"{p.parent.name}/{p.name}" for p in checkpoints) + " |")
    print("|---" * (len(checkpoints) + 1) + "|")
    for name in columns[0]:
        print(f"| {name} | " + " | ".join(_cell(c.get(name)) for c in columns) + " |")


if __name__ == "__main__":
    main()
