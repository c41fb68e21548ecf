"""``sganvo-train``: the WGAN-GP training loop over windows of stereo frames from ROS 2 bags.

The names below are what other code needs: a configuration, a trainer, its result and the
checkpoint export. ``cli`` is the program; ``__main__`` lets ``torchrun -m sganvo_ros.train``
start it.
"""

from sganvo_ros.train.checkpointing import export_model
from sganvo_ros.train.config import ConfigError, TrainConfig, load_config
from sganvo_ros.train.trainer import NonFiniteLossError, RunResult, Trainer

__all__ = [
    "ConfigError",
    "NonFiniteLossError",
    "RunResult",
    "TrainConfig",
    "Trainer",
    "export_model",
    "load_config",
]
