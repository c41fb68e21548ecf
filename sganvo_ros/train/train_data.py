"""This rank's training batches, epoch by epoch, in an order a resumed run can repeat.

The bag window dataset streams one bag after the other, and its shuffle buffer mixes only
neighbouring windows; with drives longer than the buffer, batches would come from one drive at
a time. So each bag gets its own :class:`~sganvo_ros.data.StereoWindowDataset` (with a share
of ``data.shuffle_buffer``) and the epoch draws windows from the bags in a random
interleaving: a permutation of "bag b, as many times as b has windows", seeded by
``(seed, epoch, rank)``. The datasets draw their shuffles and augmentations from
``(seed, epoch, window number)``, never from the global generators, so an epoch's batches are
a function of the config: a resume rebuilds them and skips the batches already done.

Windows are counted once up front (for the LR schedule's total iterations and for the
interleaving) with stripped-down copies of the datasets: same bags, windows and sharding,
tiny images, no augmentation.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import default_collate

from sganvo_ros.data.augment import AugmentConfig
from sganvo_ros.data.bag_dataset import StereoWindowDataset
from sganvo_ros.model import SGANVOConfig
from sganvo_ros.train.config import TrainConfig
from sganvo_ros.train.distributed import DistributedContext

LOGGER = logging.getLogger(__name__)
_COUNTING_SIZE = 8  # the dataset's smallest image side: counting windows needs no pixels
_BAG_SEED_STRIDE = 10_007  # decorrelates the augmentations of window k of different bags


class TrainingWindows:
    """The batches of one rank: :meth:`epoch` yields ``batches_per_epoch`` dicts of tensors."""

    def __init__(
        self, config: TrainConfig, model_config: SGANVOConfig, context: DistributedContext
    ) -> None:
        bags = config.data.bags
        if not bags:
            raise ValueError("no training bags: set data.bags in the config or pass --bags")
        self.seed = config.seed
        self.rank = context.rank
        self.batch_size = config.data.batch_size
        self.interleave = config.data.shuffle_buffer > 0
        share = math.ceil(config.data.shuffle_buffer / len(bags))
        window_config = dataclasses.replace(
            config.data.window_config(model_config), shuffle_buffer=share
        )
        counting = dataclasses.replace(
            window_config,
            width=_COUNTING_SIZE,
            height=_COUNTING_SIZE,
            shuffle_buffer=0,
            augment=AugmentConfig(enabled=False),
        )
        shard = {"rank": context.rank, "world_size": context.world_size}
        self.datasets = []
        self.windows_per_bag = []
        for number, bag in enumerate(bags):
            seed = config.seed + _BAG_SEED_STRIDE * number
            self.datasets.append(StereoWindowDataset([bag], window_config, seed=seed, **shard))
            counter = StereoWindowDataset([bag], counting, **shard)
            self.windows_per_bag.append(sum(1 for _ in counter))
        self.windows_per_epoch = sum(self.windows_per_bag)
        # Every rank must run the same number of iterations, or DDP waits forever.
        fewest = min(context.gather(self.windows_per_epoch))
        self.batches_per_epoch = fewest // self.batch_size
        if self.batches_per_epoch == 0:
            raise ValueError(
                f"bags {', '.join(bags)} hold {fewest} windows of {window_config.window} frames "
                f"per process, fewer than data.batch_size {self.batch_size}"
            )
        LOGGER.info(
            "%d windows of %d frames per process (%s per bag), %d batches of %d per epoch",
            self.windows_per_epoch,
            window_config.window,
            ", ".join(str(n) for n in self.windows_per_bag),
            self.batches_per_epoch,
            self.batch_size,
        )

    def _bag_order(self, epoch: int) -> np.ndarray:
        """Which bag each window of the epoch comes from."""
        labels = np.repeat(np.arange(len(self.datasets)), self.windows_per_bag)
        if not self.interleave:
            return labels
        return np.random.default_rng([self.seed, epoch, self.rank]).permutation(labels)

    def epoch(self, epoch: int) -> Iterator[dict[str, torch.Tensor]]:
        """Yield epoch ``epoch``'s batches (``[B, N, 3, H, W]`` images and the rest)."""
        streams = []
        for dataset in self.datasets:
            dataset.set_epoch(epoch)
            streams.append(iter(dataset))
        pending: list[dict[str, torch.Tensor]] = []
        batches = 0
        for bag in self._bag_order(epoch):
            sample = next(streams[bag], None)
            if sample is None:
                continue
            pending.append(sample)
            if len(pending) == self.batch_size:
                yield default_collate(pending)
                pending = []
                batches += 1
                if batches == self.batches_per_epoch:
                    return
