"""Per-frame time and peak memory of one inference ``step`` on the CPU, per preset.

A step is what the node runs per stereo frame: all layer updates, depth on the left image
and the pose, under ``torch.no_grad`` at batch 1. Each preset runs in its own subprocess so
its peak resident memory (``getrusage``'s ``ru_maxrss``, which sees torch's native
allocations, unlike ``tracemalloc``) is its own. Prints a markdown table.

    .venv/bin/python bench/inference_speed.py [--presets paper lite] [--steps 50]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kilobytes


def measure(preset: str, steps: int, warmup: int, threads: int | None) -> dict:
    """Time ``steps`` inference steps after ``warmup`` ones; run in a fresh process."""
    import torch

    from sganvo_ros.checkpoint import save_checkpoint
    from sganvo_ros.model import SGANVO, SGANVOConfig

    if threads:
        torch.set_num_threads(threads)
    rss_after_import = _peak_rss_mb()
    torch.manual_seed(0)
    cfg = SGANVOConfig.preset(preset)
    model = SGANVO(cfg).eval()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "model.pt"
        save_checkpoint(path, cfg, model.state_dict())
        checkpoint_mb = path.stat().st_size / 1e6
    intrinsics = torch.tensor(
        [[0.58 * cfg.width, 0.0, cfg.width / 2], [0.0, 1.92 * cfg.height, cfg.height / 2]]
        + [[0.0, 0.0, 1.0]]
    )[None]
    baseline = torch.tensor([0.54])
    frames = torch.rand(8, 1, 3, cfg.height, cfg.width)
    state = model.initial_state(1)
    times = []
    with torch.no_grad():
        for index in range(warmup + steps):
            start = time.perf_counter()
            _, state = model.step(
                frames[index % len(frames)], state, intrinsics, baseline, finest_only=True
            )
            if index >= warmup:
                times.append(time.perf_counter() - start)
    times.sort()
    median = statistics.median(times)
    return {
        "preset": preset,
        "size": f"{cfg.width}x{cfg.height}",
        "params": sum(p.numel() for p in model.parameters()),
        "checkpoint_mb": checkpoint_mb,
        "median_ms": median * 1e3,
        "p95_ms": times[min(len(times) - 1, round(0.95 * (len(times) - 1)))] * 1e3,
        "fps": 1.0 / median,
        "peak_rss_mb": _peak_rss_mb(),
        "rss_above_import_mb": _peak_rss_mb() - rss_after_import,
        "threads": torch.get_num_threads(),
    }


def _table(rows: list[dict]) -> str:
    lines = [
        "| preset | input | parameters | checkpoint MB | median ms | p95 ms | frames/s "
        "| peak RSS MB | RSS above `import torch` MB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['preset']} | {row['size']} | {row['params']:,} | "
            f"{row['checkpoint_mb']:.1f} | {row['median_ms']:.1f} | {row['p95_ms']:.1f} | "
            f"{row['fps']:.1f} | {row['peak_rss_mb']:.0f} | {row['rss_above_import_mb']:.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["paper", "lite"])
    parser.add_argument("--steps", type=int, default=50, help="timed steps per preset")
    parser.add_argument("--warmup", type=int, default=10, help="untimed steps first")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: all)")
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.steps < 1 or args.warmup < 0:
        print("error: --steps must be >= 1 and --warmup >= 0", file=sys.stderr)
        return 2
    if args.child is not None:
        print(json.dumps(measure(args.child, args.steps, args.warmup, args.threads)))
        return 0
    rows = []
    for preset in args.presets:
        command = [sys.executable, str(Path(__file__).resolve()), "--child", preset]
        command += ["--steps", str(args.steps), "--warmup", str(args.warmup)]
        if args.threads:
            command += ["--threads", str(args.threads)]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            message = (result.stderr.strip().splitlines() or ["failed"])[-1]
            print(f"error: preset {preset}: {message}", file=sys.stderr)
            return 2
        rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
    print(
        f"SGANVO inference step, batch 1, torch.no_grad, {args.steps} timed steps after "
        f"{args.warmup} warm-up; {cpu_name()}, {os.cpu_count()} logical CPUs, "
        f"{rows[0]['threads']} torch threads\n"
    )
    print(_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
