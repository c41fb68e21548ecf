"""``sganvo-eval``: score trajectories and depth maps with the metrics published tables use.

Each subcommand prints a table to stdout and writes the same numbers as JSON (``--json
PATH``, ``-`` for stdout instead of the table, and ``DIR/<subcommand>.json`` with
``--out DIR``). Subcommands come from ``SUBCOMMANDS``: one line there adds one.

No summary hides a failure: ``odometry`` and ``snippets`` count non-finite result poses
(left out, never averaged) in a ``non-finite`` column, ``depth`` counts the images without
ground truth in ``no gt`` and refuses non-finite predictions, ``run`` counts the frames
the odometer failed on in ``failed``. A result with nothing finite to score is an error:
one ``error:`` line naming the file or source, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sganvo_ros.arguments import int_in_range, positive_float
from sganvo_ros.evaluate import run
from sganvo_ros.evaluate.alignment import ALIGNMENTS
from sganvo_ros.evaluate.depth import METRICS, DepthEvalConfig, DepthMaps, evaluate_depth
from sganvo_ros.evaluate.plots import plot_segment_errors, plot_top_view
from sganvo_ros.evaluate.snippets import SNIPPET_LENGTH, SnippetEvaluation, snippet_ate
from sganvo_ros.evaluate.table import format_table
from sganvo_ros.evaluate.trajectory import (
    OdometryEvalConfig,
    evaluate_sequence,
    pair_sequence_files,
    pooled_metrics,
)


@dataclass(frozen=True)
class Subcommand:
    """One ``sganvo-eval`` subcommand: its arguments and what it runs (exit status)."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _add_output_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, help="folder for the JSON report and PNG plots")
    parser.add_argument("--json", help="also write the JSON report here ('-': stdout, no table)")


def _emit(args: argparse.Namespace, report: dict, table: str, subcommand: str) -> None:
    """Write the JSON files first: a path that cannot be written fails before any table."""
    text = json.dumps(report, indent=2, allow_nan=False)
    if args.json and args.json != "-":
        Path(args.json).write_text(text + "\n")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"{subcommand}.json").write_text(text + "\n")
    print(text if args.json == "-" else table)


def _add_trajectory_inputs(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--gt", required=True, type=Path, help="ground-truth pose file or folder of NN.txt"
    )
    parser.add_argument(
        "--result", required=True, type=Path, help="estimated pose file or folder of NN.txt"
    )
    parser.add_argument("--seqs", nargs="+", help="sequences to evaluate (default: all)")


_ODOMETRY_COLUMNS = {
    "frames": "gt_frames",
    "missing": "missing_frames",
    "non-finite": "nan_poses",
    "segments": "segments",
    "t_rel %": "t_rel_percent",
    "r_rel deg/100m": "r_rel_deg_per_100m",
    "ATE m": "ate_m",
    "RPE m": "rpe_trans_m",
    "RPE deg": "rpe_rot_deg",
}
_SNIPPET_COLUMNS = {
    "snippets": "snippets",
    "skipped": "snippets_skipped_missing",
    "non-finite": "nan_poses",
    "ATE mean m": "ate_mean_m",
    "ATE std m": "ate_std_m",
}


def add_odometry_arguments(parser: argparse.ArgumentParser) -> None:
    _add_trajectory_inputs(parser)
    parser.add_argument(
        "--align", choices=ALIGNMENTS, default="none", help="alignment before scoring"
    )
    _add_output_arguments(parser)


def run_odometry(args: argparse.Namespace) -> int:
    config = OdometryEvalConfig(alignment=args.align)
    pairs = pair_sequence_files(args.gt, args.result, args.seqs)
    evaluations = [evaluate_sequence(gt, res, config, name) for name, gt, res in pairs]
    sequences = {e.name: e.to_dict() for e in evaluations}
    pooled = pooled_metrics(evaluations)
    report = {
        "config": config.to_dict(),
        "gt": str(args.gt),
        "result": str(args.result),
        "sequences": sequences,
        "pooled": pooled,
    }
    rows = [
        [
            name,
            *(s.get(key) for key in _ODOMETRY_COLUMNS.values()),
            s.get("alignment", {}).get("scale"),
        ]
        for name, s in [*sequences.items(), ("all", pooled)]
    ]
    table = format_table(("seq", *_ODOMETRY_COLUMNS, "scale"), rows)
    _emit(args, report, f"alignment: {config.alignment}\n{table}", "odometry")
    if args.out:
        for e in evaluations:
            plot_top_view(
                args.out / f"{e.name}_top_view.png",
                e.gt_positions,
                e.est_positions,
                f"sequence {e.name} (alignment: {config.alignment})",
            )
            plot_segment_errors(
                args.out / f"{e.name}_segment_errors.png",
                sequences[e.name]["per_length"],
                f"sequence {e.name}",
            )
        plot_segment_errors(args.out / "all_segment_errors.png", pooled["per_length"], "pooled")
    return 0


def add_snippets_arguments(parser: argparse.ArgumentParser) -> None:
    _add_trajectory_inputs(parser)
    parser.add_argument(
        "--length",
        type=int_in_range(2),
        default=SNIPPET_LENGTH,
        help="frames per snippet (SfMLearner: 5)",
    )
    _add_output_arguments(parser)


def run_snippets(args: argparse.Namespace) -> int:
    pairs = pair_sequence_files(args.gt, args.result, args.seqs)
    evaluations = [snippet_ate(gt, res, args.length, name) for name, gt, res in pairs]
    sequences = {e.name: e.to_dict() for e in evaluations}
    pooled = SnippetEvaluation.pool(evaluations).to_dict()
    report = {
        "gt": str(args.gt),
        "result": str(args.result),
        "sequences": sequences,
        "pooled": pooled,
    }
    rows = [
        [name, *(s[key] for key in _SNIPPET_COLUMNS.values())]
        for name, s in [*sequences.items(), ("all", pooled)]
    ]
    table = format_table(("seq", *_SNIPPET_COLUMNS), rows)
    _emit(args, report, f"snippet length: {args.length}\n{table}", "snippets")
    return 0


def add_depth_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = DepthEvalConfig()
    parser.add_argument(
        "--gt",
        required=True,
        type=Path,
        help="folder of 16-bit PNG/.npy depth maps, an .npz or a stacked .npy",
    )
    parser.add_argument(
        "--pred",
        required=True,
        type=Path,
        help="folder of .npy/16-bit PNG depth maps, an .npz or a stacked .npy",
    )
    parser.add_argument(
        "--min-depth", type=positive_float, default=defaults.min_depth_m, help="metres"
    )
    parser.add_argument(
        "--max-depth", type=positive_float, default=defaults.max_depth_m, help="metres"
    )
    parser.add_argument(
        "--no-garg-crop", action="store_true", help="score the whole image, not the Garg crop"
    )
    parser.add_argument(
        "--median-scaling",
        action="store_true",
        help="scale each prediction by median(gt)/median(pred) (monocular models)",
    )
    _add_output_arguments(parser)


def run_depth(args: argparse.Namespace) -> int:
    config = DepthEvalConfig(
        min_depth_m=args.min_depth,
        max_depth_m=args.max_depth,
        garg_crop=not args.no_garg_crop,
        median_scaling=args.median_scaling,
    )
    evaluation = evaluate_depth(DepthMaps(args.gt), DepthMaps(args.pred), config)
    report = {"gt": str(args.gt), "pred": str(args.pred), **evaluation.to_dict()}
    names = ("Abs Rel", "Sq Rel", "RMSE", "RMSE log", "d<1.25", "d<1.25^2", "d<1.25^3")
    row = [report["images"], len(report["images_without_gt"]), *(report[m] for m in METRICS)]
    table = format_table(("images", "no gt", *names), [row])
    if "median_scaling" in report:
        ratio = report["median_scaling"]
        table += (
            f"\nmedian scaling ratio: {ratio['ratio_median']:.3f}"
            f" (std/median {ratio['ratio_std_over_median']:.3f})"
        )
    _emit(args, report, table, "depth")
    return 0


# A subcommand from another module is one more line here, e.g.
# Subcommand("run", "...", run.add_arguments, run.run) after importing that module.
SUBCOMMANDS: tuple[Subcommand, ...] = (
    Subcommand(
        "odometry", "KITTI devkit t_rel/r_rel, ATE and RPE", add_odometry_arguments, run_odometry
    ),
    Subcommand("snippets", "SfMLearner 5-frame snippet ATE", add_snippets_arguments, run_snippets),
    Subcommand("depth", "Eigen-protocol depth metrics", add_depth_arguments, run_depth),
    Subcommand("run", "odometer over a bag or KITTI sequence, scored", run.add_arguments, run.run),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sganvo-eval",
        description="Score trajectories and depth maps with the metrics published tables use.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for subcommand in SUBCOMMANDS:
        sub = commands.add_parser(subcommand.name, help=subcommand.help)
        subcommand.add_arguments(sub)
        sub.set_defaults(run=subcommand.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``sganvo-eval``; bad input prints ``error: ...`` and returns 2."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s: %(message)s")
    try:
        return args.run(args)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
