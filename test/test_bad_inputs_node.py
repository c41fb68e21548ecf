"""``vo_node`` start-up on bad input: one ``error:`` line naming it, exit status 2.

Damaged checkpoints, parameters out of range or of the wrong type, and parameter files that
are missing or broken; the trajectory file under ``out`` must never appear.
"""

from pathlib import Path

import pytest
from bad_input_testkit import BadInput, assert_refused, cases
from vo_testkit import TINY_CONFIG, isolate_ros, make_checkpoint, tiny_model

from sganvo_ros.checkpoint import save_checkpoint
from sganvo_ros.ros.node import main

pytestmark = pytest.mark.ros
isolate_ros()


def node_args(tmp: Path, *parameters: str, checkpoint: Path | None = None) -> list[str]:
    """``--ros-args`` for a node on a good tiny checkpoint (unless given) plus ``parameters``."""
    checkpoint = checkpoint or make_checkpoint(tmp / "tiny.pt")
    args = ["--ros-args", "-p", f"checkpoint:={checkpoint}"]
    args += ["-p", f"trajectory_file:={tmp / 'out' / 'trajectory.txt'}"]
    for parameter in parameters:
        args += ["-p", parameter]
    return args


def with_file(name: str, content: bytes):
    """Build a case: write ``content`` to ``name`` and use it as the checkpoint."""

    def build(tmp: Path) -> list[str]:
        path = tmp / name
        path.write_bytes(content)
        return node_args(tmp, checkpoint=path)

    return build


def nan_weights(tmp: Path) -> list[str]:
    state = tiny_model().state_dict()
    next(v for v in state.values() if v.is_floating_point()).view(-1)[0] = float("nan")
    path = tmp / "nan_weights.pt"
    save_checkpoint(path, TINY_CONFIG, state)
    return node_args(tmp, checkpoint=path)


def with_parameter(parameter: str):
    return lambda tmp: node_args(tmp, parameter)


def with_params_file(name: str, text: str | None):
    """Build a case: ``--params-file name`` holding ``text`` (None: no such file)."""

    def build(tmp: Path) -> list[str]:
        path = tmp / name
        if text is not None:
            path.write_text(text)
        return [*node_args(tmp), "--params-file", str(path)]

    return build


TABLE = [
    BadInput(
        "checkpoint-missing", lambda tmp: node_args(tmp, checkpoint=tmp / "none.pt"), "none.pt"
    ),
    BadInput("checkpoint-text", with_file("notes.pt", b"not a checkpoint\n"), "notes.pt"),
    BadInput("checkpoint-one-byte", with_file("one_byte.pt", b"\x00"), "one_byte.pt"),
    BadInput("checkpoint-nan-weights", nan_weights, "nan_weights.pt"),
    BadInput("device-unknown", with_parameter("device:=banana"), "banana"),
    BadInput("status-period-inf", with_parameter("status_period:=.inf"), "status_period"),
    BadInput("warn-period-nan", with_parameter("warn_period:=.nan"), "warn_period"),
    BadInput(
        "pairing-tolerance-inf", with_parameter("pairing_tolerance:=.inf"), "pairing_tolerance"
    ),
    BadInput(
        "pairing-tolerance-text", with_parameter("pairing_tolerance:=fast"), "pairing_tolerance"
    ),
    BadInput(
        "topic-with-space", with_parameter("left_image_topic:=two words"), "left_image_topic"
    ),
    BadInput(
        "topic-empty", with_parameter("right_camera_info_topic:=''"), "right_camera_info_topic"
    ),
    BadInput(
        "fallback-intrinsics-negative",
        with_parameter("fallback_intrinsics:=[-1.0, 100.0, 80.0, 24.0]"),
        "fallback_intrinsics",
    ),
    BadInput(
        "fallback-intrinsics-nan",
        with_parameter("fallback_intrinsics:=[.nan, 100.0, 80.0, 24.0]"),
        "fallback_intrinsics",
    ),
    BadInput(
        "fallback-baseline-tiny",
        with_parameter("fallback_baseline:=1.0e-300"),
        "fallback_baseline",
    ),
    BadInput(
        "parameter-without-value", lambda tmp: [*node_args(tmp), "-p", "qos_depth"], "qos_depth"
    ),
    BadInput("params-file-missing", with_params_file("missing.yaml", None), "missing.yaml"),
    BadInput(
        "params-file-not-yaml",
        with_params_file("damaged.yaml", "/**: [unclosed\n"),
        "damaged.yaml",
    ),
    BadInput(
        "params-file-bad-value",
        with_params_file("inf.yaml", "/**:\n  ros__parameters:\n    status_period: .inf\n"),
        "status_period",
    ),
]


@cases(TABLE)
def test_vo_node_refuses_bad_start_up_input(case, tmp_path, capfd):
    assert_refused(main, case, tmp_path, capfd)
