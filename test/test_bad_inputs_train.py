"""``sganvo-train`` on damaged configs, bags, checkpoints and flags.

Every row fails before the first iteration: a config error before any bag is opened, a bag or
validation drive error while the windows are counted, a checkpoint error at resume. The bags
are a few frames of random texture; the network is the trainer tests' tiny one.
"""

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bad_input_testkit import BadInput, assert_refused, cases
from train_testkit import tiny_config, write_config
from vo_testkit import write_texture_bag

from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.kitti2bag import write_stereo_bag
from sganvo_ros.data.synth import synthesize
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.train.cli import main

FRAMES = 6  # 3 windows of 4 frames: enough for a batch of 2


def _bag(path: Path, frames: int = FRAMES) -> Path:
    if not path.exists():
        write_texture_bag(path, frames)
    return path


def _config(tmp: Path, **sections: Any) -> dict:
    """Return the tiny training config on ``tmp/bag``, no validation drives, into ``tmp/out``."""
    drives = {"train_bag": tmp / "bag", "val_bag": tmp / "bag"}
    data = {"val_bags": [], **sections.pop("data", {})}
    return tiny_config(drives, tmp / "out", data=data, **sections)


def _train(*flags: str, edit: Callable[[dict], None] | None = None, **sections: Any):
    """Return a ``build`` that writes the (edited) tiny config and a bag, then trains."""

    def build(tmp: Path) -> list[str]:
        _bag(tmp / "bag")
        config = _config(tmp, **sections)
        if edit is not None:
            edit(config)
        path = write_config(tmp / "c.yaml", config)
        return ["--config", str(path), "--out", str(tmp / "out"), *flags]

    return build


def _config_text(data: bytes) -> Callable[[Path], list[str]]:
    def build(tmp: Path) -> list[str]:
        (tmp / "c.yaml").write_bytes(data)
        return ["--config", str(tmp / "c.yaml"), "--out", str(tmp / "out")]

    return build


def _set(key: str, value: Any) -> Callable[[dict], None]:
    """Return an ``edit`` that sets a dotted config key."""

    def edit(config: dict) -> None:
        *sections, name = key.split(".")
        target = config
        for section in sections:
            target = target.setdefault(section, {})
        target[name] = value

    return edit


def _with_bag(make: Callable[[Path], Path]) -> Callable[[Path], list[str]]:
    """Train on the bag ``make(tmp)`` builds (damaged, or not there)."""

    def build(tmp: Path) -> list[str]:
        bag = make(tmp)
        return _train(edit=_set("data.bags", [str(bag)]))(tmp)

    return build


def _garbage(tmp: Path) -> Path:
    (tmp / "garbage.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(500))
    return tmp / "garbage.mcap"


def _truncated(tmp: Path) -> Path:
    bag = _bag(tmp / "truncated_bag")
    [mcap] = bag.glob("*.mcap")
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    return bag


def _damaged_middle(tmp: Path) -> Path:
    bag = _bag(tmp / "damaged_bag")
    [mcap] = bag.glob("*.mcap")
    data = bytearray(mcap.read_bytes())
    third = len(data) // 3
    data[third : 2 * third] = b"\xff" * third  # record headers with absurd lengths
    mcap.write_bytes(bytes(data))
    return bag


def _other_topics(tmp: Path) -> Path:
    synthesize(tmp / "kitti", "00", frames=3, size=(32, 16))
    sequence = KittiSequence(tmp / "kitti", "00")
    topics = StereoTopics(left_image="/cam/left/image", right_image="/cam/right/image")
    bag = tmp / "other_topics_bag"
    write_stereo_bag(bag, sequence.frames(), sequence.calibration.right_projection, topics=topics)
    return bag


def _resume_from(data: bytes | None) -> Callable[[Path], list[str]]:
    """``--resume`` from a run folder whose ``last.pt`` holds ``data`` (None: no last.pt)."""

    def build(tmp: Path) -> list[str]:
        run = tmp / "run"
        run.mkdir()
        if data is not None:
            (run / "last.pt").write_bytes(data)
        argv = _train("--resume")(tmp)
        return [*argv[:-3], "--out", str(run), "--resume"]

    return build


def _out_is_a_file(tmp: Path) -> list[str]:
    (tmp / "taken").write_text("not a run folder\n")
    argv = _train()(tmp)
    return [*argv[:-2], "--out", str(tmp / "taken")]


def _without_bags(tmp: Path) -> list[str]:
    return _train(edit=_set("data.bags", []))(tmp)


CONFIG = [
    BadInput("yaml-not-yaml", _config_text(b"optim: [1, 2\n"), "c.yaml: not valid YAML"),
    BadInput("yaml-not-utf8", _config_text(b"optim: \xff\xfe\n"), "c.yaml: not UTF-8"),
    BadInput("yaml-a-list", _config_text(b"- 1\n- 2\n"), "expected a mapping"),
    BadInput("yaml-a-number", _config_text(b"42\n"), "expected a mapping"),
    BadInput("unknown-key", _train(edit=_set("bogus", 1)), "bogus"),
    BadInput("misspelt-key", _train(edit=_set("optim.learning_rate", 1)), "optim.learning_rate"),
    BadInput("section-not-a-mapping", _train(edit=_set("model", "lite")), "model"),
    BadInput("epochs-a-word", _train(edit=_set("optim.epochs", "ten")), "optim.epochs"),
    BadInput("epochs-negative", _train(edit=_set("optim.epochs", -1)), "optim.epochs"),
    BadInput("lr-negative", _train(edit=_set("optim.lr", -1e-4)), "optim.lr"),
    BadInput("lr-nan", _train(edit=_set("optim.lr", float("nan"))), "optim.lr"),
    BadInput("lr-inf", _train(edit=_set("optim.lr", float("inf"))), "optim.lr"),
    BadInput("betas-out-of-range", _train(edit=_set("optim.betas", [2.0, -1])), "optim.betas"),
    BadInput("clip-negative", _train(edit=_set("optim.grad_clip_norm", -1.0)), "grad_clip"),
    BadInput("batch-negative", _train(edit=_set("data.batch_size", -2)), "data.batch_size"),
    BadInput("tolerance-negative", _train(edit=_set("data.tolerance_s", -1.0)), "tolerance_s"),
    BadInput("max-gap-nan", _train(edit=_set("data.max_gap_s", float("nan"))), "max_gap_s"),
    BadInput(
        "augment-probability",
        _train(edit=_set("data.augment.jitter_probability", 5)),
        "jitter_probability",
    ),
    BadInput("augment-range", _train(edit=_set("data.augment.gamma", [2, 1])), "gamma"),
    BadInput("loss-weight-nan", _train(edit=_set("losses.alpha", float("nan"))), "losses.alpha"),
    BadInput("seed-negative", _train(edit=_set("seed", -1)), "seed"),
    BadInput("preset-unknown", _train(edit=_set("model.preset", "huge")), "huge"),
    BadInput(
        "config-missing",
        lambda tmp: ["--config", str(tmp / "nothere.yaml"), "--out", str(tmp / "out")],
        "nothere.yaml",
    ),
]

DATA = [
    BadInput("bag-missing", _with_bag(lambda tmp: tmp / "missing_bag"), "missing_bag"),
    BadInput(
        "bag-flag-missing", _train("--bags", "missing_flag_bag.mcap"), "missing_flag_bag.mcap"
    ),
    BadInput("no-bags", _without_bags, "data.bags"),
    BadInput("bag-garbage", _with_bag(_garbage), "garbage.mcap"),
    BadInput("bag-truncated", _with_bag(_truncated), "truncated_bag"),
    BadInput("bag-damaged-middle", _with_bag(_damaged_middle), "damaged_bag"),
    BadInput("bag-without-the-topics", _with_bag(_other_topics), "other_topics_bag"),
    BadInput("bag-too-short", _with_bag(lambda tmp: _bag(tmp / "short_bag", 2)), "short_bag"),
    BadInput(
        "val-bag-missing",
        _train(data={"val_bags": ["missing_val_bag"]}),
        "missing_val_bag",
    ),
    BadInput(
        "val-kitti-missing",
        _train(data={"val_kitti": [{"path": "missing_kitti", "sequence": "00"}]}),
        "missing_kitti",
    ),
]

RESUME_AND_FLAGS = [
    BadInput("resume-one-byte", _resume_from(b"\x00"), "last.pt"),
    BadInput("resume-random-bytes", _resume_from(os.urandom(300)), "last.pt"),
    BadInput("resume-zip-junk", _resume_from(b"PK\x03\x04" + os.urandom(300)), "last.pt"),
    BadInput("resume-without-last-pt", _resume_from(None), "last.pt"),
    BadInput("init-missing", _train("--init", "nope.pt"), "nope.pt"),
    BadInput("out-is-a-file", _out_is_a_file, "taken"),
    BadInput("epochs-flag-negative", _train("--epochs", "-3"), "--epochs"),
    BadInput("batch-size-flag-zero", _train("--batch-size", "0"), "--batch-size"),
    BadInput("seed-flag-negative", _train("--seed", "-1"), "--seed"),
    BadInput("stop-at-negative", _train("--stop-at", "-1"), "--stop-at"),
    BadInput("time-limit-nan", _train("--time-limit", "nan"), "--time-limit"),
    BadInput("set-not-a-number", _train("--set", "optim.lr=abc"), "optim.lr"),
    BadInput("set-unknown-key", _train("--set", "optim.lrr=1"), "optim.lrr"),
]


@cases(CONFIG)
def test_train_refuses_a_bad_config(case, tmp_path, capsys):
    assert_refused(main, case, tmp_path, capsys)


@cases(DATA)
def test_train_refuses_bad_data(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative bag paths resolve in the test's folder
    assert_refused(main, case, tmp_path, capsys)


@cases(RESUME_AND_FLAGS)
def test_train_refuses_a_bad_checkpoint_or_flag(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert_refused(main, case, tmp_path, capsys)
    run = tmp_path / "run"
    if run.is_dir():  # a damaged last.pt is left as it was, and nothing is added
        assert sorted(p.name for p in run.iterdir()) == (
            ["last.pt"] if (run / "last.pt").exists() else []
        )
