"""Checkpoints: a round trip, and one clear error line for every kind of bad file."""

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from model_testkit import BASELINE, intrinsics, random_window, tiny_config

from sganvo_ros.checkpoint import (
    FORMAT,
    SHIPPED_MODELS,
    VERSION,
    CheckpointError,
    DeviceError,
    checkpoint_path,
    load_checkpoint,
    load_model,
    resolve_checkpoint,
    save_checkpoint,
    shipped_checkpoint,
)
from sganvo_ros.model import SGANVO, SGANVOConfig, SGANVOCritics
from sganvo_ros.model.config import VERSION_1_FIELDS

LITE_LIMIT_BYTES = 25 * 1024 * 1024


class RunsCode:
    """Unpickling this calls ``os.makedirs``: what a malicious checkpoint would do."""

    def __init__(self, target: Path) -> None:
        self.target = target

    def __reduce__(self):
        return (os.makedirs, (str(self.target),))


def _saved(tmp_path: Path) -> tuple[Path, SGANVO, SGANVOCritics]:
    torch.manual_seed(0)
    cfg = tiny_config()
    model, critics = SGANVO(cfg), SGANVOCritics(cfg)
    path = tmp_path / "run" / "model.pt"
    training = {
        "step": 12,
        "lr": 1e-4,
        "name": "demo",
        "optimiser": {"state": {0: {"exp_avg": torch.ones(3)}}, "param_groups": [{"lr": 1e-4}]},
        "rng": torch.get_rng_state(),
        "history": [1.0, 0.5, None],
    }
    save_checkpoint(path, cfg, model.state_dict(), critics.state_dict(), training)
    return path, model, critics


def _error_line(path: Path) -> str:
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    return message


def test_round_trip(tmp_path: Path) -> None:
    path, model, critics = _saved(tmp_path)
    assert [p.name for p in path.parent.iterdir()] == ["model.pt"]  # no temporary file left
    loaded = load_checkpoint(path)
    assert loaded.config == model.config
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.model_state[key], value)
    for key, value in critics.state_dict().items():
        assert torch.equal(loaded.critic_state[key], value)
    assert loaded.training["step"] == 12
    assert loaded.training["history"] == [1.0, 0.5, None]
    assert torch.equal(loaded.training["optimiser"]["state"][0]["exp_avg"], torch.ones(3))

    restored = load_model(path)
    assert not restored.training
    left, _ = random_window(1, 2)
    model.eval()
    with torch.no_grad():
        expected, _ = model.forward_window(left, intrinsics(), torch.tensor([BASELINE]))
        got, _ = restored.forward_window(left, intrinsics(), torch.tensor([BASELINE]))
    assert torch.equal(expected[1].depth, got[1].depth)
    assert torch.equal(expected[1].pose_vec, got[1].pose_vec)


def test_save_refuses_what_loading_would_refuse(tmp_path: Path) -> None:
    model = SGANVO(tiny_config())
    with pytest.raises(ValueError, match=r"content\['training'\]\['rng'\] is a ndarray"):
        save_checkpoint(
            tmp_path / "x.pt", model.config, model.state_dict(), training={"rng": np.zeros(3)}
        )
    assert list(tmp_path.iterdir()) == []


def test_missing_file(tmp_path: Path) -> None:
    assert "no such file" in _error_line(tmp_path / "absent.pt")


def test_wrong_format(tmp_path: Path) -> None:
    path = tmp_path / "plain_state_dict.pt"
    torch.save(SGANVO(tiny_config()).state_dict(), path)
    assert "is not an sganvo_ros checkpoint" in _error_line(path)
    torch.save({"format": "other.tool", "version": 1}, path)
    assert "format 'other.tool'" in _error_line(path)


def test_wrong_version(tmp_path: Path) -> None:
    path = tmp_path / "future.pt"
    torch.save({"format": FORMAT, "version": VERSION + 1, "config": {}}, path)
    message = _error_line(path)
    assert f"version {VERSION + 1}" in message and f"reads versions 1, {VERSION}" in message


def test_version_1_files_load_as_the_architecture_they_were(tmp_path: Path) -> None:
    """Version 1 had no pose_norm or decoder_upsampling: no GroupNorm, nearest up-sampling."""
    legacy = dataclasses.replace(tiny_config(), **VERSION_1_FIELDS)
    model = SGANVO(legacy)
    config = {k: v for k, v in legacy.to_dict().items() if k not in VERSION_1_FIELDS}
    path = tmp_path / "v1.pt"
    torch.save(
        {"format": FORMAT, "version": 1, "config": config, "model_state": model.state_dict()},
        path,
    )
    loaded = load_model(path)
    assert loaded.config == legacy
    assert loaded.config != tiny_config()


def test_truncated_file(tmp_path: Path) -> None:
    path, _, _ = _saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    assert "truncated or not a torch file" in _error_line(path)
    path.write_bytes(b"")
    assert "truncated or not a torch file" in _error_line(path)
    path.write_bytes(b"not a checkpoint at all")
    assert "truncated or not a torch file" in _error_line(path)


@pytest.mark.parametrize(
    "data",
    [b"\x80", b"\x80\x02", bytes(range(256)), b"PK\x03\x04" + bytes(50), b"\x80\x02}q\x00."],
    ids=["one-byte", "protocol-only", "random", "zip-header", "tiny-pickle"],
)
def test_random_bytes_are_one_error_line(tmp_path: Path, data: bytes) -> None:
    """A single byte used to escape as IndexError, others as EOFError or struct.error."""
    path = tmp_path / "random.pt"
    path.write_bytes(data)
    assert "truncated or not a torch file" in _error_line(path)


@pytest.mark.parametrize(
    ("device", "words"),
    [
        ("banana", "is not a torch device name"),
        ("cuda:-1", "is not a torch device name"),
        ("meta", "cannot hold tensors here"),
        pytest.param(
            "cuda:7",
            "CUDA GPU",
            marks=pytest.mark.skipif(torch.cuda.device_count() > 7, reason="has 8 GPUs"),
        ),
    ],
)
def test_bad_device_is_reported_as_the_device(tmp_path: Path, device: str, words: str) -> None:
    path, _, _ = _saved(tmp_path)
    for load in (load_model, lambda p, d: load_checkpoint(p, map_location=d)):
        with pytest.raises(DeviceError) as info:
            load(path, device)
        message = str(info.value)
        assert f"device {device!r}" in message and words in message
        assert "checkpoint" not in message and "\n" not in message


def test_pickle_that_would_run_code(tmp_path: Path) -> None:
    marker = tmp_path / "code_ran"
    path = tmp_path / "evil.pt"
    torch.save({"format": FORMAT, "version": VERSION, "payload": RunsCode(marker)}, path)
    message = _error_line(path)
    assert "would run code" in message and "os.makedirs" in message
    assert not marker.exists()


def test_bad_config_and_mismatched_weights(tmp_path: Path) -> None:
    path = tmp_path / "bad_config.pt"
    payload = {"format": FORMAT, "version": VERSION, "config": {"wings": 2}, "model_state": {}}
    torch.save(payload, path)
    assert "invalid config: unknown SGANVOConfig keys: wings" in _error_line(path)
    path = tmp_path / "mismatch.pt"
    save_checkpoint(path, tiny_config(num_layers=3), SGANVO(tiny_config()).state_dict())
    with pytest.raises(CheckpointError, match="weights do not fit its config") as info:
        load_model(path)
    assert "\n" not in str(info.value)


def test_lite_checkpoint_fits_the_package_limit(tmp_path: Path) -> None:
    cfg = SGANVOConfig.preset("lite")
    path = tmp_path / "lite.pt"
    save_checkpoint(path, cfg, SGANVO(cfg).state_dict())
    assert path.stat().st_size <= LITE_LIMIT_BYTES


def test_non_finite_weights_are_refused_by_name(tmp_path: Path) -> None:
    model = SGANVO(tiny_config())
    state = model.state_dict()
    state["pose_net.rotation.0.weight"][0, 0] = float("nan")
    state["depth_net.branches.0.out.bias"][0] = float("inf")
    path = tmp_path / "nan.pt"
    save_checkpoint(path, tiny_config(), state)
    with pytest.raises(CheckpointError) as info:
        load_model(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message and "non-finite weights" in message
    assert "pose_net.rotation.0.weight" in message and "depth_net.branches.0.out.bias" in message


@pytest.mark.parametrize("name", sorted(SHIPPED_MODELS))
def test_every_shipped_model_is_there_and_loads(name: str) -> None:
    """A name in SHIPPED_MODELS is a promise to the user: the file is package data and loads."""
    path = resolve_checkpoint(name)
    assert path == shipped_checkpoint(name) and path.name == Path(SHIPPED_MODELS[name]).name
    assert load_model(path).config == SGANVOConfig.preset("lite")  # both are the lite network


def test_a_checkpoint_argument_names_a_shipped_model_or_a_file(tmp_path: Path) -> None:
    assert checkpoint_path("") == checkpoint_path("lite") == shipped_checkpoint()
    assert checkpoint_path("robot") == shipped_checkpoint("robot") != shipped_checkpoint()
    assert checkpoint_path(str(tmp_path / "mine.pt")) == tmp_path / "mine.pt"
    with pytest.raises(FileNotFoundError) as info:
        resolve_checkpoint(str(tmp_path / "mine.pt"))
    missing = tmp_path / "mine.pt"
    assert str(info.value) == f"checkpoint {missing} not found; pass -p checkpoint:=FILE.pt"
