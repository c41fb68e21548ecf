"""The trainer: exact resume, signals, SIGKILL, non-finite losses, bad bags, logs."""

import logging
import math
import signal
import subprocess
import time

import numpy as np
import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from train_testkit import PYTHON, make_drives, subprocess_env, tiny_config, write_config

from sganvo_ros.checkpoint import load_checkpoint, load_model
from sganvo_ros.data.errors import DataError
from sganvo_ros.data.kitti import KittiSequence
from sganvo_ros.data.kitti2bag import write_stereo_bag
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.train import trainer as trainer_module
from sganvo_ros.train.checkpointing import ResumeError, export_model
from sganvo_ros.train.cli import main
from sganvo_ros.train.config import TrainConfig
from sganvo_ros.train.distributed import init_distributed
from sganvo_ros.train.logging_sinks import read_scalars
from sganvo_ros.train.train_data import TrainingWindows
from sganvo_ros.train.trainer import NonFiniteLossError, Trainer

# 13 windows of 4 frames (the network's 3 and the one before) in the training bag: 3
# batches of 4 per epoch.
BATCH = {"batch_size": 4}


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    return make_drives(tmp_path_factory.mktemp("drives"))


def _config(drives, out, **sections):
    data = {**BATCH, **sections.pop("data", {})}
    return TrainConfig.from_dict(tiny_config(drives, out, data=data, **sections))


def _train_series(out):
    series = read_scalars(out / "scalars.csv")
    return {
        tag: values
        for tag, values in series.items()
        if tag.startswith(("train/", "val/")) and tag != "train/windows_per_s"
    }


def test_resume_repeats_the_uninterrupted_run_exactly(drives, tmp_path):
    kitti = {"val_kitti": [{"path": str(drives["kitti"]), "sequence": "01"}]}
    whole = _config(drives, tmp_path / "whole", data=kitti, optim={"epochs": 2})
    result = Trainer(whole).run()
    assert result.status == "finished" and result.iteration == 6

    split = _config(drives, tmp_path / "split", data=kitti, optim={"epochs": 2})
    first = Trainer(split).run(stop_at_iteration=4)  # stops inside the second epoch
    assert (first.status, first.iteration, first.epoch) == ("stopped", 4, 1)
    again = Trainer(split, resume=True).run(stop_at_iteration=4)  # already there
    assert (again.status, again.iteration) == ("stopped", 4)
    second = Trainer(split, resume=True).run()
    assert (second.status, second.iteration) == ("finished", 6)

    expected, got = _train_series(tmp_path / "whole"), _train_series(tmp_path / "split")
    assert [step for step, _ in got["train/g_total"]] == [1, 2, 3, 4, 5, 6]
    assert got == expected
    for path in ("network", "odometer"):
        names = ("ate", "snippet_ate", "abs_rel", "delta_1.25")
        assert {f"val/{path}/{name}" for name in names} <= set(got)
    end_whole = load_checkpoint(tmp_path / "whole" / "last.pt")
    end_split = load_checkpoint(tmp_path / "split" / "last.pt")
    for name, tensor in end_whole.model_state.items():
        assert torch.equal(tensor, end_split.model_state[name]), name

    best = load_model(tmp_path / "whole" / "best.pt")
    assert best.config.width == 96
    exported = export_model(tmp_path / "whole" / "best.pt", tmp_path / "model.pt")
    assert load_checkpoint(exported).training is None
    assert exported.stat().st_size < (tmp_path / "whole" / "best.pt").stat().st_size / 2
    assert load_model(exported).config == best.config
    events = EventAccumulator(str(tmp_path / "whole" / "tensorboard"))
    events.Reload()
    tags = events.Tags()
    assert {"images/input", "images/reconstruction", "images/error", "images/depth"} <= set(
        tags["images"]
    )
    assert "train/g_total" in tags["scalars"] and "val/network/ate" in tags["scalars"]

    narrower = tiny_config(drives, tmp_path / "split", data=BATCH)
    narrower["model"]["overrides"]["width"] = 64
    with pytest.raises(ResumeError, match="different network.*width"):
        Trainer(TrainConfig.from_dict(narrower), resume=True)


def _start(config_path, out):
    return subprocess.Popen(
        [PYTHON, "-m", "sganvo_ros.train", "--config", str(config_path)],
        env=subprocess_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_step(process, csv_path, step, timeout_s=120.0):
    """Return the last training step logged once it reaches ``step``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, process.communicate()
        if csv_path.exists():
            steps = [
                int(line.split(",")[0])
                for line in csv_path.read_text().splitlines()[1:]
                if ",train/g_total," in line
            ]
            if steps and steps[-1] >= step:
                return steps[-1]
        time.sleep(0.05)
    process.kill()
    raise AssertionError(f"no step {step} within {timeout_s} s")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signals_save_and_exit_cleanly(drives, tmp_path, signum):
    out = tmp_path / "run"
    config = tiny_config(drives, out, data={**BATCH, "val_bags": []}, optim={"epochs": 50})
    process = _start(write_config(tmp_path / "c.yaml", config), out)
    _wait_for_step(process, out / "scalars.csv", 2)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum, stderr
    assert "Traceback" not in stderr and signum.name in stderr
    logged = max(s for s, _ in read_scalars(out / "scalars.csv")["train/g_total"])
    assert load_checkpoint(out / "last.pt").training["iteration"] == logged


def test_sigkill_loses_at_most_one_interval(drives, tmp_path):
    out = tmp_path / "run"
    interval = 2
    sections = {
        "data": {**BATCH, "val_bags": []},
        "optim": {"epochs": 50, "max_iterations": 9},
        "checkpoint": {"interval": interval},
    }
    config = tiny_config(drives, out, **sections)
    process = _start(write_config(tmp_path / "c.yaml", config), out)
    logged = _wait_for_step(process, out / "scalars.csv", 5)
    process.kill()
    process.communicate(timeout=60)
    saved = load_checkpoint(out / "last.pt").training["iteration"]
    assert logged - interval <= saved <= logged + 1

    result = Trainer(TrainConfig.from_dict(config), resume=True).run()
    assert (result.status, result.iteration) == ("finished", 9)
    steps = [s for s, _ in read_scalars(out / "scalars.csv")["train/g_total"]]
    assert steps == list(range(1, 10))


def _nan_on_calls(calls):
    real = trainer_module.generator_loss
    count = {"n": 0}

    def patched(*args, **kwargs):
        count["n"] += 1
        losses = real(*args, **kwargs)
        if count["n"] in calls:
            losses = {**losses, "total": losses["total"] * math.nan}
        return losses

    return patched


def test_nonfinite_loss_skips_the_update(drives, tmp_path, monkeypatch, caplog):
    config = _config(drives, tmp_path / "run", data={"val_bags": []})
    trainer = Trainer(config)
    batch = next(trainer.windows.epoch(0))
    monkeypatch.setattr(trainer_module, "generator_loss", _nan_on_calls({1}))
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    with caplog.at_level(logging.WARNING):
        scalars = trainer.train_iteration(batch)
    assert scalars["train/skipped"] == 1.0
    assert "non-finite generator loss" in caplog.text
    for name, tensor in trainer.model.state_dict().items():
        assert torch.equal(tensor, before[name]), name
    scalars = trainer.train_iteration(batch)
    assert scalars["train/skipped"] == 0.0 and trainer.nonfinite_in_a_row == 0


def test_nonfinite_losses_in_a_row_abort(drives, tmp_path, monkeypatch, capsys):
    sections = {"data": {**BATCH, "val_bags": []}, "optim": {"max_nonfinite_steps": 3}}
    config_path = write_config(
        tmp_path / "c.yaml", tiny_config(drives, tmp_path / "r", **sections)
    )
    monkeypatch.setattr(trainer_module, "generator_loss", _nan_on_calls(set(range(1, 100))))
    with pytest.raises(NonFiniteLossError, match="3 iterations in a row"):
        Trainer(TrainConfig.from_dict(tiny_config(drives, tmp_path / "r", **sections))).run()
    assert main(["--config", str(config_path), "--out", str(tmp_path / "r2")]) == 2
    last_line = capsys.readouterr().err.splitlines()[-1]
    assert last_line.startswith("error: training aborted at iteration 3")


def test_bags_without_stereo_topics_give_the_datasets_error(drives, tmp_path, capsys):
    sequence = KittiSequence(drives["kitti"], "00")
    other = StereoTopics(left_image="/cam/left/image", right_image="/cam/right/image")
    bag = tmp_path / "other_bag"
    write_stereo_bag(bag, sequence.frames(), sequence.calibration.right_projection, topics=other)
    config = _config(drives, tmp_path / "run", data={"bags": [str(bag)]})
    with pytest.raises(DataError, match="missing topic /kitti/camera_color_left/image_rect"):
        Trainer(config)
    config_path = write_config(tmp_path / "c.yaml", config.to_dict())
    capsys.readouterr()
    assert main(["--config", str(config_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "missing topic" in err and err.count("\n") == 1


def test_epochs_interleave_the_bags_repeatably(drives, tmp_path):
    # 16 and 12 frames: 13 and 9 windows of 4 (the network's 3 and the previous frame)
    bags = [str(drives["train_bag"]), str(drives["val_bag"])]
    config = _config(drives, tmp_path / "run", data={"bags": bags, "batch_size": 2})
    windows = TrainingWindows(config, config.model.build(), init_distributed("cpu"))
    assert windows.windows_per_bag == [13, 9] and windows.batches_per_epoch == 11
    order = windows._bag_order(0)
    assert sorted(order.tolist()) == [0] * 13 + [1] * 9
    assert set(order[:11].tolist()) == {0, 1}  # both drives early in the epoch
    assert not np.array_equal(order, windows._bag_order(1))
    first = list(windows.epoch(0))
    again = list(windows.epoch(0))
    assert len(first) == 11 and first[0]["left"].shape[1] == 4
    for a, b in zip(first, again, strict=True):
        assert torch.equal(a["left"], b["left"]) and torch.equal(a["index"], b["index"])


def test_init_fine_tunes_from_weights_and_refuses_another_network(drives, tmp_path, capsys):
    source = _config(drives, tmp_path / "source", data={"val_bags": []}, optim={"epochs": 1})
    Trainer(source).run()
    exported = export_model(tmp_path / "source" / "last.pt", tmp_path / "model.pt")
    weights = load_checkpoint(exported).model_state
    tuned = _config(drives, tmp_path / "tuned", data={"val_bags": []}, init=str(exported))
    trainer = Trainer(tuned)
    assert trainer.iteration == 0
    for name, tensor in trainer.model.state_dict().items():
        assert torch.equal(tensor, weights[name]), name

    wider = tiny_config(drives, tmp_path / "wider", data=BATCH, init=str(exported))
    wider["model"]["overrides"]["r0_channels"] = 6
    with pytest.raises(ResumeError, match="--init .*differs .* in r0_channels"):
        Trainer(TrainConfig.from_dict(wider))
    config_path = write_config(tmp_path / "wider.yaml", wider)
    capsys.readouterr()
    assert main(["--config", str(config_path)]) == 2
    assert capsys.readouterr().err.startswith("error: --init")


def test_windows_start_from_a_real_previous_frame(drives, tmp_path, monkeypatch):
    """The first step meets a real previous image on zeroed states, as after a reset."""
    seen = {}
    real = trainer_module.generator_loss

    def spy(outputs, left, *args, **kwargs):
        seen["first_pose"] = outputs[0].pose_vec.detach()
        seen["steps"] = len(outputs)
        return real(outputs, left, *args, **kwargs)

    monkeypatch.setattr(trainer_module, "generator_loss", spy)
    trainer = Trainer(_config(drives, tmp_path / "run", data={"val_bags": []}))
    trainer.train_iteration(next(trainer.windows.epoch(0)))
    assert seen["steps"] == 3 and bool(seen["first_pose"].abs().sum() > 0)

    paper = Trainer(
        _config(drives, tmp_path / "paper", data={"val_bags": [], "previous_frame": False})
    )
    paper.train_iteration(next(paper.windows.epoch(0)))
    assert seen["steps"] == 3 and not seen["first_pose"].any()


def test_self_distillation_logs_the_teachers_targets(drives, tmp_path):
    losses = {"depth_distillation_weight": 0.2, "pose_distillation_weight": 0.1}
    trainer = Trainer(_config(drives, tmp_path / "run", data={"val_bags": []}, losses=losses))
    scalars = trainer.train_iteration(next(trainer.windows.epoch(0)))
    assert scalars["train/g_depth_distillation"] > 0 and scalars["train/g_pose_distillation"] > 0
    assert 0 < scalars["train/teacher_measured"] <= 1 and 0 <= scalars["train/teacher_kept"] <= 1


def test_a_fresh_run_never_overwrites_another(drives, tmp_path, capsys):
    out = tmp_path / "run"
    config = _config(drives, out, data={"val_bags": []}, optim={"epochs": 1})
    Trainer(config).run()
    before = (out / "last.pt").read_bytes()
    with pytest.raises(ResumeError, match="already holds a run .*--resume.*--overwrite"):
        Trainer(config)
    config_path = write_config(tmp_path / "c.yaml", config.to_dict())
    capsys.readouterr()
    assert main(["--config", str(config_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "--resume" in err and err.count("\n") == 1
    assert (out / "last.pt").read_bytes() == before
    assert main(["--config", str(config_path), "--resume", "--overwrite"]) == 2

    Trainer(config, overwrite=True).run()
    steps = [s for s, _ in read_scalars(out / "scalars.csv")["train/g_total"]]
    assert steps == sorted(set(steps))  # one run's log, not two appended


def test_validation_counts_failed_frames_and_never_makes_them_best(drives, tmp_path):
    trainer = Trainer(_config(drives, tmp_path / "run"))
    clean = trainer.validator.evaluate(trainer.model)
    assert clean["network/failed_frames"] == clean["odometer/failed_frames"] == 0
    with torch.no_grad():
        for parameter in trainer.model.pose_net.parameters():
            parameter.fill_(float("nan"))
    poisoned = trainer.validator.evaluate(trainer.model)
    # Every frame but the first (which has no motion to estimate) fails.
    assert poisoned["network/failed_frames"] == poisoned["odometer/failed_frames"] == 11
    assert all(math.isfinite(v) for v in poisoned.values())
    # A fresh trainer (NaN weights are not trained on) whose validation had one failure.
    trainer = Trainer(_config(drives, tmp_path / "fresh"))
    trainer.validator.evaluate = lambda model: {**clean, "network/failed_frames": 1.0}
    result = trainer.run(stop_at_iteration=2)
    assert result.best_checkpoint is None and not (tmp_path / "fresh" / "best.pt").exists()
    assert result.last_checkpoint is not None


def test_frozen_parts_keep_their_weights_and_the_rest_trains(drives, tmp_path):
    """A depth-only fine-tune: the motion parts stay bit for bit, the depth network moves."""
    motion_parts = ["cells", "a_units", "a_hat_units", "pose_net"]
    config = _config(
        drives,
        tmp_path / "run",
        data={"val_bags": []},
        optim={"epochs": 1, "frozen": motion_parts},
    )
    trainer = Trainer(config)
    before = {name: tensor.clone() for name, tensor in trainer.model.state_dict().items()}
    trainer.run()
    after = load_checkpoint(tmp_path / "run" / "last.pt").model_state
    moved = {name.split(".")[0] for name in before if not torch.equal(before[name], after[name])}
    assert moved == {"depth_net"}


def test_resume_refuses_another_frozen_set(drives, tmp_path):
    out = tmp_path / "run"
    frozen = {"epochs": 2, "frozen": ["pose_net"]}
    Trainer(_config(drives, out, data={"val_bags": []}, optim=frozen)).run(stop_at_iteration=2)
    with pytest.raises(ResumeError, match=r"kept \['pose_net'\] fixed.*keeps nothing"):
        Trainer(_config(drives, out, data={"val_bags": []}, optim={"epochs": 2}), resume=True)


def test_depth_distillation_alone_refines_no_motion(drives, tmp_path):
    """Without a pose distillation weight the teacher skips the costly motion refinement."""
    losses = {"depth_distillation_weight": 0.2, "pose_distillation_weight": 0.0}
    trainer = Trainer(_config(drives, tmp_path / "run", data={"val_bags": []}, losses=losses))
    scalars = trainer.train_iteration(next(trainer.windows.epoch(0)))
    assert scalars["train/g_depth_distillation"] > 0 and scalars["train/teacher_kept"] == 0


def test_validation_can_run_each_pair_backwards(drives, tmp_path):
    """``validation.reversal_every``: whether the network reads the motion, as a scalar."""
    kitti = {"val_bags": [], "val_kitti": [{"path": str(drives["kitti"]), "sequence": "01"}]}
    validation = {"reversal_every": 2, "best_metric": "network/appearance_share"}
    trainer = Trainer(_config(drives, tmp_path / "run", data=kitti, validation=validation))
    metrics = trainer.validator.evaluate(trainer.model)
    for name in ("reversal_corr", "motion_yaw_corr"):
        assert -1 <= metrics[f"network/{name}"] <= 1, metrics
    assert 0 <= metrics["network/appearance_share"] and "odometer/reversal_corr" not in metrics
    off = Trainer(_config(drives, tmp_path / "off", data=kitti))
    assert "network/reversal_corr" not in off.validator.evaluate(off.model)
