"""Render a list of synthetic drives and convert each to a bag, several at a time.

    python scripts/render_drives.py --drives config/shipped_drives.yaml --out runs/shipped_data \
        [--poses ../shared/data/kitti_odometry_gt_poses] [--jobs 2] [--only train]

The drive entries are those of :mod:`sganvo_ros.data.drive_list`.
Writes ``OUT/kitti`` (one KITTI sequence per drive, named after it) and ``OUT/bags/NAME``.
A drive already rendered and bagged is kept, so an interrupted run continues where it was.
Prints nothing but a progress bar and, at the end, one line per group with its drive count.
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing
import os
import shutil
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import torch
from tqdm import tqdm

from sganvo_ros.data.drive_list import GROUPS, read_drive_list, render_drive
from sganvo_ros.data.kitti2bag import convert

LOG = logging.getLogger("render_drives")


def render_one(drive: dict, out: Path, poses: Path) -> str:
    """Render and bag one drive unless both are already there; return its name."""
    torch.set_num_threads(1)
    logging.getLogger("sganvo_ros").setLevel(logging.WARNING)
    name = str(drive["name"])
    bag = out / "bags" / name
    render_drive(drive, out / "kitti", poses)
    if not (bag / "metadata.yaml").exists():
        shutil.rmtree(bag, ignore_errors=True)
        convert(out / "kitti", name, bag)
    return name


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drives", type=Path, required=True, help="YAML drive list")
    parser.add_argument("--out", type=Path, required=True, help="folder for kitti/ and bags/")
    parser.add_argument(
        "--poses", type=Path, default=Path("../shared/data/kitti_odometry_gt_poses")
    )
    parser.add_argument("--jobs", type=int, default=2, help="drives rendered at once")
    parser.add_argument("--only", choices=GROUPS, action="append", help="render these groups")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    groups = read_drive_list(args.drives)
    wanted = args.only or list(GROUPS)
    drives = [d for group in wanted for d in groups[group]]
    # Fresh worker processes that read TQDM_DISABLE at import: one bar, this one's.
    os.environ["TQDM_DISABLE"] = "1"
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=spawn) as pool:
        jobs = [pool.submit(render_one, d, args.out, args.poses) for d in drives]
        for job in tqdm(as_completed(jobs), total=len(jobs), desc="drives", unit="drive"):
            job.result()
    for group in wanted:
        LOG.info("%s: %d drives in %s", group, len(groups[group]), args.out / "bags")
    return 0


if __name__ == "__main__":
    sys.exit(main())
