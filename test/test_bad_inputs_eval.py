"""``sganvo-eval``, every subcommand, fed damaged files: one error line, exit 2, no result.

Each row builds its damaged input in a fresh folder; the shared contract is checked by
:func:`bad_input_testkit.assert_refused`. Pose files, depth maps, checkpoints and bags are
tiny, so the table runs in seconds.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import torch
from bad_input_testkit import BadInput, assert_refused, cases
from vo_testkit import TINY_CONFIG, damaged_bag, make_checkpoint, tiny_model, write_texture_bag

from sganvo_ros.checkpoint import save_checkpoint
from sganvo_ros.evaluate.cli import main
from sganvo_ros.pose_file import write_poses

IDENTITY = "1 0 0 0 0 1 0 0 0 0 1 0"


def _drive(frames: int) -> np.ndarray:
    poses = np.tile(np.eye(4), (frames, 1, 1))
    poses[:, 2, 3] = np.arange(frames) * 1.3
    return poses


def _write(path: Path, text: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


# --- odometry and snippets: pose files --------------------------------------------------


def _trajectory_case(
    subcommand: str, result_text: str | bytes | None, gt_text: str | bytes | None = None
):
    """Argv for ``subcommand`` on a good 30-frame ground truth and the given result text."""

    def build(tmp: Path) -> list[str]:
        gt = tmp / "gt.txt"
        if gt_text is None:
            write_poses(gt, _drive(30))
        else:
            _write(gt, gt_text)
        result = tmp / "result.txt"
        if result_text is None:
            write_poses(result, _drive(30))
        else:
            _write(result, result_text)
        return [subcommand, "--gt", str(gt), "--result", str(result), "--out", str(tmp / "out")]

    return build


def _trajectory_with(subcommand: str, *extra: str):
    """Argv for ``subcommand`` on good pose files, with ``extra`` arguments."""
    return lambda tmp: [*_trajectory_case(subcommand, None)(tmp), *extra]


def _missing(subcommand: str, which: str):
    def build(tmp: Path) -> list[str]:
        argv = _trajectory_case(subcommand, None)(tmp)
        (tmp / f"{which}.txt").unlink()
        return argv

    return build


POSE_INPUTS = [
    # (id, result text, ground-truth text, what the error names)
    ("non-utf8-result", f"{IDENTITY}\n".encode() + b"\xff\xfe\n", None, "result.txt:2"),
    ("non-utf8-gt", None, b"\x89PNG\r\n\x1a\n", "gt.txt:1"),
    ("all-nan-result", "nan " * 12 + "\n", None, "result.txt"),
    ("inf-gt", None, "inf " * 12 + "\n", "gt.txt"),
    ("1e308-position", f"{IDENTITY}\n1 0 0 1e308 0 1 0 0 0 0 1 0\n", None, "result.txt:2"),
    ("1e308-rotation", "1e308 0 0 0 0 1 0 0 0 0 1 0\n", None, "result.txt:1"),
    ("zero-rotation", "0 " * 12 + "\n", None, "result.txt:1"),
    ("eleven-columns", "0 " * 11 + "\n", None, "result.txt:1"),
    ("fourteen-columns", "0 " * 14 + "\n", None, "result.txt:1"),
    ("empty-result", "", None, "result.txt"),
    ("empty-gt", None, "", "gt.txt"),
    ("not-a-number", IDENTITY.replace("0", "x", 1) + "\n", None, "result.txt:1"),
    ("huge-frame-index", f"1e300 {IDENTITY}\n", None, "result.txt:1"),
    ("longer-than-gt", "".join(f"{IDENTITY}\n" for _ in range(31)), None, "result.txt"),
]

TRAJECTORY_TABLE = (
    [
        BadInput(f"{subcommand}-{name}", _trajectory_case(subcommand, result, gt), names)
        for subcommand in ("odometry", "snippets")
        for name, result, gt, names in POSE_INPUTS
    ]
    + [
        BadInput(f"{sub}-missing-{which}", _missing(sub, which), f"{which}.txt")
        for sub in ("odometry", "snippets")
        for which in ("gt", "result")
    ]
    + [
        BadInput("odometry-bad-align", _trajectory_with("odometry", "--align", "4dof"), "--align"),
        BadInput(
            "odometry-json-into-missing-folder",
            lambda tmp: [
                *_trajectory_case("odometry", None)(tmp),
                *("--json", str(tmp / "no" / "r.json")),
            ],
            "r.json",
        ),
        BadInput("snippets-length-1", _trajectory_with("snippets", "--length", "1"), "--length"),
        BadInput(
            "snippets-length-nan", _trajectory_with("snippets", "--length", "nan"), "--length"
        ),
    ]
)


@cases(TRAJECTORY_TABLE)
def test_trajectory_subcommands_refuse(case, tmp_path, capsys):
    assert_refused(main, case, tmp_path, capsys)


# --- depth: depth maps ------------------------------------------------------------------

GOOD_MAP = np.full((8, 12), 5.0, np.float32)


def _depth_case(gt_file: str, gt_write, pred_file: str = "pred.npz", pred_write=None):
    """Argv for ``depth`` on files that ``gt_write``/``pred_write`` write (None: a good one)."""

    def good(path: Path) -> None:
        np.savez(path, a=GOOD_MAP)

    def build(tmp: Path) -> list[str]:
        (gt_write or good)(tmp / gt_file)
        (pred_write or good)(tmp / pred_file)
        return [
            "depth",
            *("--gt", str(tmp / gt_file), "--pred", str(tmp / pred_file)),
            *("--no-garg-crop", "--out", str(tmp / "out")),
        ]

    return build


def _depth_with(*extra: str):
    return lambda tmp: [*_depth_case("gt.npz", None)(tmp), *extra]


def _bytes(data: bytes):
    return lambda path: _write(path, data)


def _truncated_npz(path: Path) -> None:
    np.savez(path, a=GOOD_MAP)
    path.write_bytes(path.read_bytes()[:-40])


def _truncated_npy(path: Path) -> None:
    np.save(path, np.stack([GOOD_MAP, GOOD_MAP]))
    path.write_bytes(path.read_bytes()[:150])


def _object_npz(path: Path) -> None:
    ragged = np.empty(2, dtype=object)
    ragged[0], ragged[1] = np.ones((2, 2)), np.ones((3, 3))
    np.savez(path, data=ragged)


def _text_member_npz(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("a.txt", "not an array")


def _nan_npz(path: Path) -> None:
    bad = GOOD_MAP.copy()
    bad[2, 3] = np.nan
    np.savez(path, a=bad)


def _arrays(**arrays):
    return lambda path: np.savez(path, **arrays)


def _folder_with(name: str, data: bytes):
    def write(folder: Path) -> None:
        _write(folder / name, data)

    return write


DEPTH_TABLE = [
    BadInput("corrupt-gt-npz", _depth_case("gt.npz", _bytes(b"PK\x03\x04garbage")), "gt.npz"),
    BadInput(
        "corrupt-pred-npz",
        _depth_case("gt.npz", None, "pred.npz", _bytes(b"PK\x03\x04" + bytes(60))),
        "pred.npz",
    ),
    BadInput("truncated-npz", _depth_case("gt.npz", _truncated_npz), "gt.npz"),
    BadInput("random-npz", _depth_case("gt.npz", _bytes(b"\x00\x01" * 40)), "gt.npz"),
    BadInput("empty-npz", _depth_case("gt.npz", _bytes(b"")), "gt.npz"),
    BadInput("truncated-npy", _depth_case("gt.npy", _truncated_npy), "gt.npy"),
    BadInput("garbage-npy", _depth_case("gt.npy", _bytes(b"garbage")), "gt.npy"),
    BadInput("pickled-npz", _depth_case("gt.npz", _object_npz), "gt.npz"),
    BadInput("text-member-npz", _depth_case("gt.npz", _text_member_npz), "gt.npz"),
    BadInput("nan-prediction", _depth_case("gt.npz", None, "pred.npz", _nan_npz), "pred.npz"),
    BadInput(
        "inf-prediction",
        _depth_case("gt.npz", None, "pred.npz", _arrays(a=np.full((8, 12), np.inf))),
        "pred.npz",
    ),
    BadInput(
        "1e308-prediction",  # finite in float64, infinite once read as float32 metres
        _depth_case("gt.npz", None, "pred.npz", _arrays(a=np.full((8, 12), 1e308))),
        "pred.npz",
    ),
    BadInput("4d-map", _depth_case("gt.npz", _arrays(a=np.ones((1, 1, 8, 12)))), "gt.npz"),
    BadInput("empty-map", _depth_case("gt.npz", _arrays(a=np.ones((0, 12)))), "gt.npz"),
    BadInput("bool-map", _depth_case("gt.npz", _arrays(a=np.ones((8, 12), bool))), "gt.npz"),
    BadInput(
        "corrupt-png-in-folder",
        _depth_case("gt", _folder_with("a.png", b"\x89PNG\r\n\x1a\n" + bytes(30))),
        "a.png",
    ),
    BadInput(
        "corrupt-npy-in-folder",
        _depth_case("pred", _folder_with("a.npy", b"\x93NUMPY" + bytes(30))),
        "a.npy",
    ),
    BadInput("min-depth-nan", _depth_with("--min-depth", "nan"), "--min-depth"),
    BadInput("max-depth-negative", _depth_with("--max-depth", "-1"), "--max-depth"),
    BadInput("missing-gt", _depth_case("gt.npz", lambda path: None), "gt.npz"),
]


@cases(DEPTH_TABLE)
def test_depth_refuses(case, tmp_path, capsys):
    assert_refused(main, case, tmp_path, capsys)


# --- run: checkpoints, devices, bags ----------------------------------------------------


def _overflowing_checkpoint(path: Path) -> Path:
    """Finite weights so large that every frame's motion and depth overflow to NaN."""
    state = {
        key: value * 1e30 if value.is_floating_point() and key.endswith("weight") else value
        for key, value in tiny_model().state_dict().items()
    }
    save_checkpoint(path, TINY_CONFIG, state)
    return path


def _nan_checkpoint(path: Path) -> Path:
    state = tiny_model().state_dict()
    next(v for v in state.values() if v.is_floating_point()).fill_(float("nan"))
    save_checkpoint(path, TINY_CONFIG, state)
    return path


def _run_case(checkpoint=make_checkpoint, bag=None, extra: tuple[str, ...] = ()):
    """Argv for ``run`` with the checkpoint and bag these functions write into ``tmp``."""

    def build(tmp: Path) -> list[str]:
        weights = checkpoint(tmp / "model.pt")
        source = (bag or (lambda p: write_texture_bag(p, 3)))(tmp / "drive")
        return [
            "run",
            *("--checkpoint", str(weights), "--bag", str(source)),
            *("--out", str(tmp / "out"), *extra),
        ]

    return build


def _truncated_checkpoint(path: Path) -> Path:
    make_checkpoint(path)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    return path


def _not_a_bag(path: Path) -> Path:
    path.mkdir()
    _write(path / "metadata.yaml", "rosbag2_bagfile_information: [")
    return path


RUN_TABLE = [
    BadInput("missing-checkpoint", _run_case(lambda p: p), "model.pt"),
    BadInput("one-byte-checkpoint", _run_case(_bytes(b"\x80")), "model.pt"),
    BadInput("random-checkpoint", _run_case(_bytes(bytes(range(256)))), "model.pt"),
    BadInput("empty-checkpoint", _run_case(_bytes(b"")), "model.pt"),
    BadInput("truncated-checkpoint", _run_case(_truncated_checkpoint), "model.pt"),
    BadInput("nan-weights", _run_case(_nan_checkpoint), "model.pt"),
    BadInput("all-frames-fail", _run_case(_overflowing_checkpoint), "drive"),
    BadInput("device-banana", _run_case(extra=("--device", "banana")), "banana"),
    BadInput("device-meta", _run_case(extra=("--device", "meta")), "meta"),
    BadInput("missing-bag", _run_case(bag=lambda p: p), "drive"),
    BadInput("not-a-bag", _run_case(bag=_not_a_bag), "drive"),
    BadInput("bag-damaged-mid-way", _run_case(bag=damaged_bag), "drive"),
    BadInput("depth-every-0", _run_case(extra=("--depth-every", "0")), "--depth-every"),
    BadInput("reset-every-minus-5", _run_case(extra=("--reset-every", "-5")), "--reset-every"),
    BadInput(
        "refine-iterations-nan",
        _run_case(extra=("--refine-iterations", "nan")),
        "--refine-iterations",
    ),
]
if torch.cuda.device_count() < 8:
    RUN_TABLE.append(BadInput("device-cuda-7", _run_case(extra=("--device", "cuda:7")), "cuda:7"))


@cases(RUN_TABLE)
def test_run_refuses(case, tmp_path, capsys):
    assert_refused(main, case, tmp_path, capsys)
