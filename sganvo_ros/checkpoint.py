"""One-file checkpoints: a format tag and version, the config as a plain dict, the weights.

Loading always uses ``torch.load(weights_only=True)``, so a checkpoint can never run code;
every way a file can be wrong ends in one :class:`CheckpointError` line that names the file.
The device to load onto is checked first, so a device this machine lacks is reported as
such (:class:`DeviceError`), never as a broken file.
"""

from __future__ import annotations

import importlib.resources
import os
import pickle
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from sganvo_ros.model import SGANVO, SGANVOConfig
from sganvo_ros.model.config import VERSION_1_FIELDS

FORMAT = "sganvo_ros.checkpoint"
VERSION = 2  # 2 added the config fields of VERSION_1_FIELDS; version 1 files still load
READABLE_VERSIONS = (1, 2)
# Package data of sganvo_ros, by the name a user passes: the default, KITTI-shaped model, and
# the one fine-tuned through low, narrow robot stereo cameras (models/ROBOT_MODEL_CARD.md).
SHIPPED_MODELS = {"lite": "models/sganvo_lite.pt", "robot": "models/sganvo_robot.pt"}

_PLAIN = (bool, int, float, str, type(None))


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used, with the reason in one line."""


class DeviceError(ValueError):
    """A torch device that is not a device name, or that this machine does not have."""


@dataclass
class Checkpoint:
    config: SGANVOConfig
    model_state: dict[str, torch.Tensor]
    critic_state: dict[str, torch.Tensor] | None
    training: dict[str, Any] | None


def _check_plain(value: Any, where: str) -> None:
    """Refuse at save time what ``weights_only`` loading would refuse later."""
    if isinstance(value, (torch.Tensor, *_PLAIN)):
        return
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, _PLAIN):
                raise ValueError(f"checkpoint {where} has a key of type {type(key).__name__}")
            _check_plain(item, f"{where}[{key!r}]")
        return
    if isinstance(value, list | tuple):
        for index, item in enumerate(value):
            _check_plain(item, f"{where}[{index}]")
        return
    raise ValueError(
        f"checkpoint {where} is a {type(value).__name__}; only tensors and plain python "
        "values (numbers, strings, lists, dicts) can be stored"
    )


def save_checkpoint(
    path: str | os.PathLike,
    config: SGANVOConfig,
    model_state: dict[str, torch.Tensor],
    critic_state: dict[str, torch.Tensor] | None = None,
    training: dict[str, Any] | None = None,
) -> None:
    """Write atomically (temporary file, then ``os.replace``): a crash never leaves half a file."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": config.to_dict(),
        "model_state": model_state,
        "critic_state": critic_state,
        "training": training,
    }
    _check_plain(payload, "content")
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            torch.save(payload, stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp_name, path)
    except BaseException:
        Path(temp_name).unlink(missing_ok=True)
        raise


def _first_line(error: BaseException, marker: str | None = None) -> str:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    if marker is not None:
        lines = [line for line in lines if marker in line] or lines
    if not lines:
        return type(error).__name__
    return lines[0].split(". ")[0].rstrip(".")  # torch's first sentence says what failed


def check_device(device: str | torch.device) -> torch.device:
    """Return ``device`` parsed, or :class:`DeviceError` saying what is wrong with it."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError):
        raise DeviceError(
            f"device {device!r} is not a torch device name such as cpu, cuda or cuda:1"
        ) from None
    if parsed.type == "cpu":
        return parsed
    if parsed.type == "cuda":
        if not torch.cuda.is_available():
            raise DeviceError(f"device {device!r}: this machine has no usable CUDA GPU")
        count = torch.cuda.device_count()
        if parsed.index is not None and parsed.index >= count:
            raise DeviceError(
                f"device {device!r}: this machine has {count} CUDA GPU(s), "
                f"cuda:0 to cuda:{count - 1}"
            )
        return parsed
    try:  # other backends (mps, xpu, meta, ...): a tensor must get there and back
        torch.zeros(1, device=parsed).cpu()
    except Exception as error:  # each backend fails in its own way (Assertion, NotImplemented)
        raise DeviceError(
            f"device {device!r} cannot hold tensors here ({_first_line(error)})"
        ) from None
    return parsed


def load_checkpoint(
    path: str | os.PathLike, map_location: str | torch.device = "cpu"
) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint`; :class:`CheckpointError` if not.

    ``map_location`` is the device the tensors load onto (:class:`DeviceError` if unusable).
    """
    path = Path(path)
    device = check_device(map_location)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as error:
        if "GLOBAL" in str(error):  # weights_only met a callable: the file would run code
            raise CheckpointError(
                f"checkpoint {path} was refused because loading it would run code "
                f"({_first_line(error, 'GLOBAL')})"
            ) from None
        raise CheckpointError(f"checkpoint {path} is truncated or not a torch file") from None
    except Exception as error:  # damaged bytes surface as IndexError, struct.error, EOFError...
        raise CheckpointError(
            f"checkpoint {path} is truncated or not a torch file ({_first_line(error)})"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        tag = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"checkpoint {path} is not an sganvo_ros checkpoint (format {tag!r}, "
            f"expected {FORMAT!r})"
        )
    version = payload.get("version")
    if version not in READABLE_VERSIONS:
        raise CheckpointError(
            f"checkpoint {path} has format version {version!r}; this sganvo_ros reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))}"
        )
    missing = sorted({"config", "model_state"} - set(payload))
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    config_dict = payload["config"]
    if version == 1 and isinstance(config_dict, dict):
        config_dict = {**VERSION_1_FIELDS, **config_dict}
    try:
        config = SGANVOConfig.from_dict(config_dict)
    except (TypeError, ValueError) as error:
        raise CheckpointError(
            f"checkpoint {path} holds an invalid config: {_first_line(error)}"
        ) from None
    return Checkpoint(
        config=config,
        model_state=payload["model_state"],
        critic_state=payload.get("critic_state"),
        training=payload.get("training"),
    )


def non_finite_tensors(state: dict[str, Any]) -> list[str]:
    """Names of the tensors of a state dict that hold a NaN or an infinity."""
    return [
        name
        for name, value in state.items()
        if isinstance(value, torch.Tensor)
        and value.is_floating_point()
        and not bool(torch.isfinite(value).all())
    ]


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu") -> SGANVO:
    """Build the network a checkpoint describes, load its weights, in ``eval()`` mode.

    Weights with a NaN or an infinity are refused: such a network computes nothing but NaN,
    which downstream would pass for a trajectory that never moved.
    """
    checkpoint = load_checkpoint(path, map_location=device)
    bad = non_finite_tensors(checkpoint.model_state)
    if bad:
        shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise CheckpointError(f"checkpoint {path} has non-finite weights in {shown}")
    model = SGANVO(checkpoint.config)
    try:
        model.load_state_dict(checkpoint.model_state)
    except (RuntimeError, TypeError, AttributeError) as error:
        raise CheckpointError(
            f"checkpoint {path}: weights do not fit its config ({_first_line(error)})"
        ) from None
    return model.to(device).eval()


def shipped_checkpoint(name: str = "lite") -> Path:
    """Path of a model shipped as package data, by its name (it may not be installed)."""
    return Path(str(importlib.resources.files("sganvo_ros") / SHIPPED_MODELS[name]))


def _names_shipped(name: str) -> bool:
    return not name or name in SHIPPED_MODELS


def checkpoint_path(name: str) -> Path:
    """Return the file a user's checkpoint argument names.

    ``""`` and ``lite`` are the shipped default, ``robot`` the shipped robot-camera model
    (wherever the package is installed), anything else a path.
    """
    if _names_shipped(name):
        return shipped_checkpoint(name or "lite")
    return Path(name).expanduser()


def resolve_checkpoint(name: str) -> Path:
    """:func:`checkpoint_path`, or FileNotFoundError (one line saying what to do) if absent."""
    path = checkpoint_path(name)
    if not path.is_file():
        what = f"shipped model {path}" if _names_shipped(name) else f"checkpoint {path}"
        raise FileNotFoundError(f"{what} not found; pass -p checkpoint:=FILE.pt")
    return path
