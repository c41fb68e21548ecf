"""``sganvo-train``: train SGANVO from stereo ROS 2 bags, as a YAML config describes.

Exit status: 0 finished; 3 stopped by ``--stop-at`` or ``--time-limit`` (``--resume``
continues); 128 + signal number after SIGINT (130) or SIGTERM (143), checkpoint saved;
2 bad input (config, bags, checkpoint) or an abort on non-finite losses.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import signal
import sys

from tqdm.contrib.logging import logging_redirect_tqdm

from sganvo_ros.arguments import int_in_range, positive_float
from sganvo_ros.train.config import (
    KittiFolder,
    TrainConfig,
    apply_overrides,
    load_config,
)
from sganvo_ros.train.distributed import init_distributed, shutdown_distributed
from sganvo_ros.train.trainer import Trainer

LOGGER = logging.getLogger("sganvo_ros.train")
EXIT_STOPPED_EARLY = 3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sganvo-train",
        description="Train SGANVO (WGAN-GP over windows of stereo frames) from ROS 2 bags.",
    )
    parser.add_argument("--config", help="YAML training config (default: built-in paper set-up)")
    parser.add_argument("--bags", nargs="+", metavar="BAG", help="training bags (replace YAML)")
    parser.add_argument("--val-bags", nargs="+", metavar="BAG", help="held-out bags")
    parser.add_argument(
        "--val-kitti",
        nargs="+",
        metavar="DIR[:SEQ]",
        help="KITTI odometry folders (with depth_2) for validation, e.g. data/kitti:09",
    )
    parser.add_argument("--out", help="run folder for checkpoints and logs (e.g. runs/NAME)")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    parser.add_argument(
        "--overwrite", action="store_true", help="delete the run already in OUT and start over"
    )
    parser.add_argument(
        "--init",
        metavar="CHECKPOINT",
        help="fine-tune: start from these weights (e.g. the shipped model), fresh optimisers",
    )
    parser.add_argument("--device", help="auto, cpu, cuda or cuda:K")
    parser.add_argument("--epochs", type=int_in_range(1), help="optim.epochs")
    parser.add_argument("--max-iterations", type=int_in_range(1), help="optim.max_iterations")
    parser.add_argument("--batch-size", type=int_in_range(1), help="data.batch_size")
    parser.add_argument("--seed", type=int_in_range(0), help="seed")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config key, e.g. --set optim.lr=2e-4 (repeatable)",
    )
    parser.add_argument(
        "--stop-at", type=int_in_range(1), metavar="ITER", help="save and stop at this iteration"
    )
    parser.add_argument(
        "--time-limit",
        type=positive_float,
        metavar="MIN",
        help="save and stop after this many minutes",
    )
    parser.add_argument("--print-config", action="store_true", help="print the config and exit")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    return parser


def _kitti_folder(spec: str) -> KittiFolder:
    path, sep, sequence = spec.rpartition(":")
    if not sep or not sequence or "/" in sequence:
        return KittiFolder(path=spec)
    return KittiFolder(path=path, sequence=sequence)


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Return the YAML config (or the defaults) with the command-line flags applied."""
    config = load_config(args.config) if args.config else TrainConfig()
    config = apply_overrides(config, args.set)
    flags = {
        ("data", "bags"): args.bags,
        ("data", "val_bags"): args.val_bags,
        ("optim", "epochs"): args.epochs,
        ("optim", "max_iterations"): args.max_iterations,
        ("data", "batch_size"): args.batch_size,
    }
    data = config.to_dict()
    for (section, key), value in flags.items():
        if value is not None:
            data[section][key] = value
    if args.val_kitti is not None:
        data["data"]["val_kitti"] = [dataclasses.asdict(_kitti_folder(s)) for s in args.val_kitti]
    for key in ("out", "device", "seed", "init"):
        if getattr(args, key) is not None:
            data[key] = getattr(args, key)
    return TrainConfig.from_dict(data)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    rank = int(os.environ.get("RANK", "0"))
    level = logging.DEBUG if args.verbose else logging.INFO if rank == 0 else logging.WARNING
    logging.basicConfig(level=level, format=f"%(levelname)s [rank {rank}] %(message)s")
    try:
        config = config_from_args(args)
        if args.print_config:
            import yaml

            print(yaml.safe_dump(config.to_dict(), sort_keys=False), end="")
            return 0
        context = init_distributed(config.device)
        trainer = Trainer(config, resume=args.resume, overwrite=args.overwrite, context=context)
        with logging_redirect_tqdm():
            result = trainer.run(
                stop_at_iteration=args.stop_at,
                time_limit_s=None if args.time_limit is None else args.time_limit * 60.0,
            )
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    finally:
        shutdown_distributed()
    if result.status == "finished":
        return 0
    for signum in (signal.SIGINT, signal.SIGTERM):
        if signum.name in result.reason:
            return 128 + signum
    return EXIT_STOPPED_EARLY
