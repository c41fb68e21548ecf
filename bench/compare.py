"""SGANVO against a classical stereo VO peer on the same drives, in one run.

Each SGANVO model (the shipped ``sganvo_lite.pt``, and ``sganvo_paper.pt`` and
``sganvo_robot.pt``, the one fine-tuned through robot cameras, where they are) is scored
twice: as the node runs it (the odometer with its stereo depth fusion and motion refinement)
and as the network alone (the paper's method: no refinement, no fusion), so a good
composite cannot hide the network inside it.

Drives: synthetic ones rendered by ``sganvo-synth`` into a cache folder (seed 909, which no
training drive uses): a random drive, sharp turns, stop-and-go, highway speeds, exposure
steps with more sensor noise, a random drive at KITTI's full 1241x376, one random path
filmed through KITTI's rig and through ZED-, RealSense- and OAK-D-like stereo cameras
(``rig_*``), and a second path through the same four (``rig_*_b``, seed 5201), a still and a
slow-starting robot (``*_zed``), and drives along the real KITTI
09 and 10 trajectories from ``../shared`` (skipped when absent). ``--kitti
ROOT:SEQ`` (repeatable) compares on KITTI odometry folders of one's own instead: colour or
gray, any size; depth is scored where ``depth_2/`` has it, trajectories where
``poses/SEQ.txt`` exists, and ``-`` stands where there is nothing to score against.

Each method runs in its own child process (this script with ``--worker``), so its peak
memory is its own; frames/s is the time of the method's per-frame step alone (image decoding
excluded), on one thread (torch and OpenCV), measured in that child during this run.
Metrics come from ``sganvo_ros.evaluate`` with no alignment: both methods are stereo, so
their scale is metric.

``--variant KEY=VALUE[,...]`` (repeatable) adds a row of the odometer with those
``OdometerConfig`` settings changed, such as ``align_width=1241`` (a trade-off of accuracy
against speed, measured in the same run).

    .venv/bin/python bench/compare.py [--frames N] [--drives NAME ...] [--kitti ROOT:SEQ]
        [--variant KEY=VALUE[,...]]
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from machine import cpu_name, default_network_arithmetic
from tqdm import tqdm

from sganvo_ros.data import KittiSequence
from sganvo_ros.data.synth_sensor import SensorModel
from sganvo_ros.evaluate.depth import DepthEvalConfig, DepthEvaluation, evaluate_depth_map
from sganvo_ros.evaluate.snippets import snippet_ate_matched
from sganvo_ros.evaluate.trajectory import OdometryEvalConfig, evaluate_matched, match_trajectories
from sganvo_ros.pose_file import read_poses, write_poses
from sganvo_ros.vo.network_input import cropped

LOG = logging.getLogger("compare")
ROOT = Path(__file__).resolve().parents[1]
SHARED_POSES = ROOT.parent / "shared/data/kitti_odometry_gt_poses"
MODELS = ROOT / "sganvo_ros" / "models"
RANDOM_DRIVE_SEED = 909  # no training or validation drive uses it
SECOND_PATH_SEED = 5201  # neither: a held-out seed of bench/covariance_consistency.py
BENCH_SIZE = (416, 128)
KITTI_SIZE = (1241, 376)
STRESS_SENSOR = SensorModel(noise_sigma=0.01, exposure_step=0.3)  # tunnel exits, more noise
# 3x3 rays a pixel: pixels that integrate the light, as a real camera's do. Through one ray
# the narrow pairs' far matches are biased in a way no real camera's are
# (docs/odometer_accuracy.md, "Through pixels that integrate the light").
AREA_SENSOR = SensorModel(pixel_samples=3)


@dataclass(frozen=True)
class SynthDrive:
    """A synthetic drive of the benchmark: how ``sganvo-synth`` renders it."""

    name: str
    profile: str = "random"
    trajectory: str | None = None  # a KITTI sequence of ../shared's poses to drive along
    size: tuple[int, int] | None = BENCH_SIZE  # None: the rig's own size
    sensor: SensorModel = SensorModel()
    frames_option: str | None = None  # fewer frames: --full-size-frames or --rig-frames
    rig: str = "kitti"  # a sganvo-synth --rig preset
    seed: int = RANDOM_DRIVE_SEED  # the world's and a random path's


SYNTH_DRIVES = (
    SynthDrive("random"),
    SynthDrive("sharp_turns", profile="sharp_turns"),
    SynthDrive("stop_and_go", profile="stop_and_go"),
    SynthDrive("highway", profile="highway"),
    SynthDrive("exposure_noise", sensor=STRESS_SENSOR),
    SynthDrive("random_1241x376", size=KITTI_SIZE, frames_option="full_size_frames"),
    # One random path filmed through KITTI's rig and through robot stereo cameras of other
    # shapes (sganvo-synth --rig): the odometer should do about as well through each.
    # Their pixels integrate the light (AREA_SENSOR).
    *(
        SynthDrive(f"rig_{name}{path}", size=None if rig != "kitti" else BENCH_SIZE,
                   sensor=AREA_SENSOR, frames_option="rig_frames", rig=rig, seed=seed)
        for path, seed in (("", RANDOM_DRIVE_SEED), ("_b", SECOND_PATH_SEED))
        for name, rig in (("kitti", "kitti"), ("zed", "zed"), ("d435", "realsense_d435"),
                          ("oak_d", "oak_d"))
    ),  # fmt: skip
    # A camera that stands still, and a robot that waits, then creeps off (ZED-like rig).
    SynthDrive("still_zed", profile="still", size=None, frames_option="rig_frames", rig="zed"),
    SynthDrive(
        "slow_start_zed", profile="slow_start", size=None, frames_option="rig_frames", rig="zed"
    ),
    SynthDrive("kitti09", trajectory="09"),
    SynthDrive("kitti10", trajectory="10"),
)


@dataclass(frozen=True)
class Sequence:
    """A KITTI odometry sequence to compare on, and the drive name the table gives it."""

    name: str
    root: Path
    sequence: str = "00"


def parse_kitti(text: str) -> Sequence:
    """``ROOT:SEQ`` -> a :class:`Sequence` named ``ROOT:SEQ`` (argparse type)."""
    root, sep, sequence = text.rpartition(":")
    if not sep or not root or not sequence:
        raise argparse.ArgumentTypeError(f"{text!r} is not ROOT:SEQ, e.g. ~/kitti:09")
    if not (Path(root).expanduser() / "sequences" / sequence).is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: no folder {root}/sequences/{sequence}")
    return Sequence(text, Path(root).expanduser(), sequence)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def parse_variant(text: str) -> dict:
    """``KEY=VALUE[,KEY=VALUE...]`` of ``OdometerConfig`` fields -> their values (argparse type).

    Values are read as YAML scalars (``align_width=832``, ``refine_finest_level=0``,
    ``stereo_matcher=semi-global``); an unknown field or a bad value is a one-line error.
    """
    import yaml

    from sganvo_ros.vo.odometer import OdometerConfig

    settings = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise argparse.ArgumentTypeError(f"{item!r} is not KEY=VALUE")
        settings[key.strip()] = yaml.safe_load(value)
    try:
        OdometerConfig.from_dict(settings)
    except (TypeError, ValueError) as error:
        raise argparse.ArgumentTypeError(f"{text!r}: {error}") from None
    return settings


def run_method(method: str, sequence: Sequence, checkpoint: str | None, out: Path) -> dict:
    """Run one method over one sequence in this process; write its trajectory, return figures.

    ``method`` is ``sganvo`` (the node's odometer), ``sganvo:KEY=VALUE,...`` (the odometer
    with those settings changed, :func:`parse_variant`), ``network`` (the network alone) or
    ``peer``; depth is scored on the frames whose ground truth exists, else it is None.
    """
    kitti = KittiSequence(sequence.root, sequence.sequence)
    frames = list(tqdm(kitti.frames(), total=len(kitti), desc="reading", unit="frame"))
    step_seconds: list[float] = []
    poses = []
    depth_scores = DepthEvaluation(DepthEvalConfig())
    if method == "peer":
        if str(ROOT / "bench") not in sys.path:
            sys.path.insert(0, str(ROOT / "bench"))
        from peers.stereo_vo import StereoVO, StereoVOConfig

        vo = StereoVO(frames[0].intrinsics, frames[0].baseline, StereoVOConfig())
        for frame in tqdm(frames, desc=method, unit="frame"):
            start = time.perf_counter()
            poses.append(vo.step(frame.left, frame.right))
            step_seconds.append(time.perf_counter() - start)
    else:
        import torch

        from sganvo_ros.vo.odometer import Odometer, OdometerConfig

        if method == "network":
            config = OdometerConfig(refine_iterations=0, stereo_depth=False)
        else:
            _, _, variant = method.partition(":")
            config = OdometerConfig.from_dict(parse_variant(variant)) if variant else None
        odometer = Odometer.from_checkpoint(checkpoint, config=config)
        with torch.inference_mode():
            for position, frame in enumerate(tqdm(frames, desc=method, unit="frame")):
                start = time.perf_counter()
                estimate = odometer.step(
                    frame.left, frame.right, frame.intrinsics, frame.stamp_ns, frame.baseline
                )
                step_seconds.append(time.perf_counter() - start)
                poses.append(estimate.t_odom_cam)
                truth = kitti.depth(position)
                scored = (
                    None
                    if truth is None
                    else evaluate_depth_map(
                        cropped(truth, estimate.input_crop),
                        estimate.depth,
                        depth_scores.config,
                        str(position),
                    )
                )
                if scored is not None:
                    depth_scores.images.append(scored)
    write_poses(out, np.stack(poses), np.asarray(kitti.numbers))
    warm = step_seconds[5:] or step_seconds
    return {
        "frames_per_s": 1.0 / float(np.mean(warm)),
        "peak_rss_mb": _peak_rss_mb(),
        "depth": depth_scores.metrics() if depth_scores.images else None,
    }


def score(sequence: Sequence, trajectory: Path) -> dict:
    """Trajectory metrics of ``trajectory`` against the sequence's poses (None without them)."""
    kitti = KittiSequence(sequence.root, sequence.sequence)
    if kitti.poses is None:
        return {"odometry": None, "snippets": None}
    est_frames, est_poses = read_poses(trajectory)
    matched = match_trajectories(
        np.asarray(kitti.numbers), kitti.poses, est_frames, est_poses, name=sequence.name
    )
    evaluation = evaluate_matched(matched, OdometryEvalConfig(alignment="none"))
    snippets = snippet_ate_matched(matched)
    return {"odometry": evaluation.metrics(), "snippets": snippets.to_dict()}


def _drive_frames(drive: SynthDrive, args: argparse.Namespace) -> int | None:
    """Frames to render: ``--frames`` (the full-size drive ``--full-size-frames``).

    Without ``--frames``, trajectory drives are whole and the random ones 600 frames.
    """
    if drive.frames_option is not None:
        return getattr(args, drive.frames_option)
    if drive.trajectory is None:
        return args.frames or 600
    return args.frames


def _synth_sequences(args: argparse.Namespace) -> list[Sequence]:
    """Render (or reuse) the asked synthetic drives; KITTI-trajectory drives need ../shared."""
    from sganvo_ros.data.camera_rig import make_rig
    from sganvo_ros.data.synth import synthesize

    sequences = []
    for drive in SYNTH_DRIVES:
        if drive.name not in args.drives:
            continue
        trajectory = None
        if drive.trajectory is not None:
            trajectory = SHARED_POSES / f"{drive.trajectory}.txt"
            if not trajectory.is_file():
                LOG.warning("%s absent: drive %s skipped", trajectory, drive.name)
                continue
        count = _drive_frames(drive, args)
        samples = drive.sensor.pixel_samples  # rendered otherwise: a folder of its own
        rays = f"_{samples}x{samples}" if samples > 1 else ""
        root = args.work / f"{drive.name}_{count or 'all'}{rays}"
        if not (root / "poses" / "00.txt").is_file():
            LOG.info("rendering drive %s into %s", drive.name, root)
            synthesize(
                root,
                "00",
                count,
                drive.size,
                drive.seed,
                trajectory,
                drive.sensor,
                profile=drive.profile,
                rig=None if drive.rig == "kitti" else make_rig(drive.rig),
            )
        sequences.append(Sequence(drive.name, root))
    return sequences


def _methods(args: argparse.Namespace) -> list[tuple[str, str, str | None]]:
    """(label, method, checkpoint): ``sganvo`` is the node's odometer, ``network`` the net."""
    methods = [
        ("SGANVO lite (shipped)", "sganvo", str(args.checkpoint)),
        ("SGANVO lite, network alone", "network", str(args.checkpoint)),
    ]
    for position, variant in enumerate(args.variant or [], start=1):
        text = ",".join(f"{key}={value}" for key, value in variant.items())
        row = (f"SGANVO lite, {text}", f"sganvo:{text}", str(args.checkpoint))
        methods.insert(position, row)
    for name, checkpoint in (("paper", args.paper_checkpoint), ("robot", args.robot_checkpoint)):
        if checkpoint.is_file():
            methods.append((f"SGANVO {name}", "sganvo", str(checkpoint)))
            methods.append((f"SGANVO {name}, network alone", "network", str(checkpoint)))
        else:
            LOG.warning("%s absent: the %s model is not compared", checkpoint, name)
    methods.append(("classical stereo VO (OpenCV)", "peer", None))
    return methods


def _cell(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def markdown(rows: list[dict]) -> str:
    """Return the rows as a markdown table, ``-`` where there was nothing to score against."""
    header = (
        "| drive | method | t_rel % | r_rel deg/100m | ATE m | snippet ATE m "
        "| Abs Rel | δ<1.25 | frames/s | peak MB |\n|" + "---|" * 10 + "\n"
    )
    lines = []
    for row in rows:
        odo, snip, depth = row["odometry"] or {}, row["snippets"], row["depth"] or {}
        snippet = (
            "-"
            if snip is None
            else f"{_cell(snip['ate_mean_m'], '.4f')} ± {_cell(snip['ate_std_m'], '.4f')}"
        )
        lines.append(
            f"| {row['drive']} | {row['method']} | {_cell(odo.get('t_rel_percent'), '.2f')} "
            f"| {_cell(odo.get('r_rel_deg_per_100m'), '.2f')} | {_cell(odo.get('ate_m'), '.2f')} "
            f"| {snippet} "
            f"| {_cell(depth.get('abs_rel'), '.3f')} | {_cell(depth.get('a1'), '.3f')} "
            f"| {row['frames_per_s']:.1f} | {row['peak_rss_mb']:.0f} |"
        )
    return header + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, default=MODELS / "sganvo_lite.pt")
    parser.add_argument("--paper-checkpoint", type=Path, default=MODELS / "sganvo_paper.pt")
    parser.add_argument(
        "--robot-checkpoint",
        type=Path,
        default=MODELS / "sganvo_robot.pt",
        help="the model fine-tuned through robot cameras (scripts/finetune_robot_model.sh)",
    )
    parser.add_argument("--frames", type=int, help="frames per drive (default: whole drives)")
    parser.add_argument(
        "--full-size-frames", type=int, default=100, help="frames of the 1241x376 drive"
    )
    parser.add_argument(
        "--rig-frames", type=int, default=200, help="frames of the rig_* and *_zed drives"
    )
    names = [drive.name for drive in SYNTH_DRIVES]
    parser.add_argument(
        "--drives", nargs="+", choices=names, default=names, help="synthetic drives to run"
    )
    parser.add_argument(
        "--kitti",
        type=parse_kitti,
        action="append",
        metavar="ROOT:SEQ",
        help="a KITTI odometry sequence to compare on instead of the synthetic drives",
    )
    parser.add_argument(
        "--variant",
        type=parse_variant,
        action="append",
        metavar="KEY=VALUE[,...]",
        help="also run the odometer with these OdometerConfig settings (a trade-off row)",
    )
    parser.add_argument("--work", type=Path, default=Path("/tmp/sganvo_compare"))
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    parser.add_argument("--worker", nargs=5, metavar=("METHOD", "ROOT", "SEQ", "CKPT", "OUT"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args.worker:
        import cv2
        import torch

        cv2.setNumThreads(1)
        torch.set_num_threads(1)
        method, root, sequence, checkpoint, out = args.worker
        figures = run_method(method, Sequence(root, Path(root), sequence), checkpoint, Path(out))
        sys.stdout.write(json.dumps(figures) + "\n")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    sequences = args.kitti or _synth_sequences(args)
    for index, sequence in enumerate(sequences):
        for label, method, checkpoint in _methods(args):
            stem = Path(checkpoint or "peer").stem
            tag = method.replace(":", "_").replace(",", "_").replace("=", "-")
            name = f"{index}_{sequence.root.name}_{sequence.sequence}_{tag}_{stem}.txt"
            trajectory = args.work / name
            LOG.info("%s on %s", label, sequence.name)
            child = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--worker",
                    method,
                    str(sequence.root),
                    sequence.sequence,
                    str(checkpoint),
                    str(trajectory),
                ],
                check=True,
                stdout=subprocess.PIPE,
                text=True,
            )
            figures = json.loads(child.stdout.strip().splitlines()[-1])
            rows.append(
                {"drive": sequence.name, "method": label, **figures, **score(sequence, trajectory)}
            )
    (args.out / "compare.json").write_text(json.dumps(rows, indent=2) + "\n")
    table = f"{cpu_name()}, {default_network_arithmetic()}\n\n{markdown(rows)}"
    (args.out / "compare.md").write_text(table)
    sys.stdout.write(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
