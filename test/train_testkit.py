"""Tiny synthetic bags and a tiny training config, for the trainer's tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import yaml

from sganvo_ros.data.kitti2bag import convert
from sganvo_ros.data.synth import synthesize

WIDTH, HEIGHT = 96, 32
REPO = Path(__file__).resolve().parents[1]


def make_drives(root: Path) -> dict[str, Path]:
    """Render a 16-frame training drive and a 12-frame validation drive; bag both."""
    kitti = root / "kitti"
    synthesize(kitti, "00", frames=16, size=(WIDTH, HEIGHT), seed=1)
    synthesize(kitti, "01", frames=12, size=(WIDTH, HEIGHT), seed=2)
    convert(kitti, "00", root / "train_bag")
    convert(kitti, "01", root / "val_bag")
    return {"kitti": kitti, "train_bag": root / "train_bag", "val_bag": root / "val_bag"}


def tiny_config(drives: dict[str, Path], out: Path, **sections: dict[str, Any]) -> dict:
    """Return a config dict for a network of a few thousand weights; sections merge in."""
    config: dict[str, Any] = {
        "model": {
            "preset": "lite",
            "overrides": {
                "height": HEIGHT,
                "width": WIDTH,
                "r0_channels": 4,
                "r0_scale": 2,
                "a_channels_base": 4,
                "r_channels_base": 4,
                "depth_encoder_channels": [8, 16, 16],
                "depth_decoder_channels": [8, 8],
                "subpixel_channels": [8, 8],
                "pose_channels": [8, 16, 16],
                "pose_fc_channels": [16],
            },
        },
        "data": {
            "bags": [str(drives["train_bag"])],
            "val_bags": [str(drives["val_bag"])],
            "batch_size": 2,
            "shuffle_buffer": 4,
        },
        "optim": {"epochs": 2, "critic_steps": 1},
        "checkpoint": {"interval": 2},
        "logging": {"scalar_interval": 1, "image_interval": 3, "progress_bar": False},
        "cpu_threads": 1,
        "device": "cpu",
        "out": str(out),
    }
    for name, values in sections.items():
        if isinstance(config.get(name), dict):
            config[name].update(values)
        else:
            config[name] = values
    return config


def write_config(path: Path, config: dict) -> Path:
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def subprocess_env() -> dict[str, str]:
    """Environment for a child ``python -m sganvo_ros.train``: one thread, repo importable."""
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


PYTHON = sys.executable
