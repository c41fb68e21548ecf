"""Training throughput: windows/s of the real trainer iteration (critics + generators).

Renders a short synthetic drive at the network size, builds the trainer on it and times
``--iterations`` full iterations (critic updates, generator update, and the
self-distillation teacher where the losses use it) after one warm-up:

    .venv/bin/python bench/train_throughput.py --preset lite --losses shipped --threads 2

``--losses`` is a ``LossWeights`` preset, or ``shipped`` for the losses of
``config/train_lite.yaml`` (the shipped model's, with self-distillation).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from sganvo_ros.data.kitti2bag import convert
from sganvo_ros.data.synth import synthesize
from sganvo_ros.losses import LossWeights
from sganvo_ros.model import SGANVOConfig
from sganvo_ros.train.config import TrainConfig, load_config
from sganvo_ros.train.trainer import Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--losses", default="shipped", help="LossWeights preset, or shipped")
    parser.add_argument("--size", default=None, help="WIDTHxHEIGHT (default: the preset's)")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--critic-steps", type=int, default=1)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--iterations", type=int, default=5)
    args = parser.parse_args()
    overrides = {}
    if args.size:
        width, height = (int(v) for v in args.size.lower().split("x"))
        overrides = {"width": width, "height": height}
    model = SGANVOConfig.preset(args.preset, **overrides)
    recipe = Path(__file__).resolve().parents[1] / "config" / "train_lite.yaml"
    losses = (
        load_config(recipe).losses if args.losses == "shipped" else LossWeights.preset(args.losses)
    )
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        frames = args.batch_size + model.window  # and the frame before each window
        synthesize(root / "kitti", "00", frames=frames, size=(model.width, model.height))
        convert(root / "kitti", "00", root / "bag")
        config = TrainConfig.from_dict(
            {
                "model": {"preset": args.preset, "overrides": overrides},
                "data": {"bags": [str(root / "bag")], "batch_size": args.batch_size},
                "optim": {"critic_steps": args.critic_steps},
                "losses": losses.to_dict(),
                "logging": {"progress_bar": False, "tensorboard": False, "csv": False},
                "device": "cpu",
                "cpu_threads": args.threads,
                "out": str(root / "run"),
            }
        )
        trainer = Trainer(config)
        batch = next(trainer.windows.epoch(0))
        trainer.train_iteration(batch)
        start = time.perf_counter()
        for _ in range(args.iterations):
            trainer.train_iteration(batch)
        seconds = (time.perf_counter() - start) / args.iterations
    print(
        f"{args.preset} {model.width}x{model.height} batch {args.batch_size} "
        f"critic_steps {args.critic_steps} threads {args.threads}: "
        f"{seconds:.2f} s/iteration, {args.batch_size / seconds:.2f} windows/s"
    )


if __name__ == "__main__":
    main()
