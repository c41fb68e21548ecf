"""Resident memory while streaming training windows out of a 4,000-frame stereo bag.

Writes a bag of ``--frames`` stereo frames at 416x128 (40 rendered synthetic frames, cycled
with fresh stamps, so writing takes seconds rather than minutes; the reader cannot tell),
then reads every window with ``StereoWindowDataset`` in a fresh process and samples its
resident set size (``/proc/self/statm``) as it goes. Streaming shows as a flat line far
below the bag's size. Prints a markdown table.

    .venv/bin/python bench/bag_memory.py [--frames 4000] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DISTINCT = 40


def _rss_mb() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def write_bag(folder: Path, frames: int) -> Path:
    from sganvo_ros.data.frame import StereoFrame
    from sganvo_ros.data.kitti import KittiSequence
    from sganvo_ros.data.kitti2bag import write_stereo_bag
    from sganvo_ros.data.synth import synthesize
    from sganvo_ros.data.synth_drive import random_drive

    synthesize(folder / "kitti", "00", DISTINCT, (416, 128), seed=0)
    sequence = KittiSequence(folder / "kitti", "00")
    distinct = [sequence.frame(i) for i in range(DISTINCT)]
    poses = random_drive(frames, seed=0).poses

    def cycled():
        for i in range(frames):
            source = distinct[i % DISTINCT]
            yield StereoFrame(
                source.left,
                source.right,
                source.intrinsics,
                source.baseline,
                i * 100_000_000,
                poses[i],
                i,
            )

    bag = folder / "long_bag"
    write_stereo_bag(bag, cycled(), sequence.calibration.right_projection, total=frames)
    return bag


def read_bag(bag: Path) -> dict:
    from sganvo_ros.data.bag_dataset import StereoWindowDataset, WindowConfig

    dataset = StereoWindowDataset(bag, WindowConfig(window=3, width=416, height=128))
    samples = [(0, _rss_mb())]
    start = time.perf_counter()
    count = 0
    for _ in dataset:
        count += 1
        if count in (10, 100, 500, 1000, 2000, 3000) or count % 1000 == 0:
            samples.append((count, _rss_mb()))
    samples.append((count, _rss_mb()))
    return {
        "windows": count,
        "seconds": time.perf_counter() - start,
        "samples": samples,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=4000)
    parser.add_argument("--keep", type=Path, default=None, help="write the bag here, keep it")
    parser.add_argument("--read", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.read:
        print(json.dumps(read_bag(args.read)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        bag = write_bag(folder, args.frames)
        size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 2**20
        result = subprocess.run(
            [sys.executable, __file__, "--read", str(bag)],
            check=True,
            capture_output=True,
            text=True,
        )
        report = json.loads(result.stdout.strip().splitlines()[-1])
    print(
        f"streaming {report['windows']} windows (3 frames, 416x128) from a {args.frames}-frame "
        f"bag of {size_mb:.0f} MiB in {report['seconds']:.1f} s"
    )
    print()
    print("| windows read | resident MiB |")
    print("|---|---|")
    for count, rss in report["samples"]:
        print(f"| {count} | {rss:.0f} |")
    print(f"| peak (ru_maxrss) | {report['peak_mb']:.0f} |")


if __name__ == "__main__":
    main()
