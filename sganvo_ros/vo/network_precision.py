"""The arithmetic the network runs in at inference: bfloat16 where a CPU has it, else float32.

Why: the network is about half of a frame's work on one CPU thread, and its convolutions
are most of that. A CPU with bfloat16 instructions (AVX-512 BF16, AMX) runs oneDNN's
bfloat16 convolutions faster than float32 ones; on an AMD EPYC with AVX-512 BF16 the
shipped DepthNet took 13.3 ms against 17 to 21 ms (``docs/odometer_speed.md``). Only the
network runs in it: its generators and its recurrence go under ``torch.autocast``, and what
they return (depth, motion, states) comes back as float32, so the stereo matching, the
alignment and the covariance see the same types as ever. bfloat16 keeps about three
significant digits: the network's disparity moves by about 0.4 %, which the stereo depth
and the alignment then correct; the odometer's motion moved by at most 0.05 % of t_rel on
nine comparison drives, either way (README, "Speed and memory").

``auto`` (the default) takes bfloat16 on a CPU with those instructions and float32
elsewhere: emulated, bfloat16 is slower, and on a GPU it was not measured. ``float32`` is
the arithmetic the network was trained in, the same on every machine: training validates
in it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import torch

from sganvo_ros.model.sganvo import SGANVO, GeneratedFrame, Hidden, SGANVOState, StepOutput

AUTO_PRECISION = "auto"
NETWORK_PRECISIONS = (AUTO_PRECISION, "float32", "bfloat16")


def check_network_precision(name: str) -> None:
    """Raise a one-line ``ValueError`` unless ``name`` is one of :data:`NETWORK_PRECISIONS`."""
    if name not in NETWORK_PRECISIONS:
        raise ValueError(
            f"network_precision must be one of {', '.join(NETWORK_PRECISIONS)}, got {name!r}"
        )


def native_bfloat16(device_type: str) -> bool:
    """Whether ``device_type`` has bfloat16 arithmetic of its own, not emulated in float32.

    On a CPU that is AVX-512 BF16 or AMX; torch names them only in private helpers, so a
    torch without them counts as not having it.
    """
    if device_type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(getattr(torch.cpu, name, lambda: False)() for name in checks)


def as_float32(value: Any) -> Any:
    """Return ``value`` with each bfloat16 tensor in it (lists, tuples, dataclasses) as float32."""
    if isinstance(value, torch.Tensor):
        return value.float() if value.dtype == torch.bfloat16 else value
    if isinstance(value, list | tuple):
        return type(value)(as_float32(item) for item in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changed = {
            f.name: as_float32(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init
        }
        return dataclasses.replace(value, **changed)
    return value


def resolved_precision(precision: str, device_type: str) -> str:
    """Return ``float32`` or ``bfloat16``: ``auto`` is bfloat16 on a CPU that has it."""
    check_network_precision(precision)
    if precision != AUTO_PRECISION:
        return precision
    return "bfloat16" if device_type == "cpu" and native_bfloat16("cpu") else "float32"


class PrecisionNetwork:
    """The passes of an :class:`SGANVO` that inference runs, in ``precision``, float32 out."""

    def __init__(self, model: SGANVO, precision: str) -> None:
        self.model = model
        self._device_type = next(model.parameters()).device.type
        self.requested = precision
        self.precision = resolved_precision(precision, self._device_type)

    @property
    def emulated(self) -> bool:
        """Whether this runs bfloat16 on a device without it: slower than float32 there."""
        return self.precision == "bfloat16" and not native_bfloat16(self._device_type)

    def _run(self, network_pass: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Run one pass in this precision; float32 passes through untouched."""
        if self.precision == "float32":
            return network_pass(*args, **kwargs)
        with torch.autocast(self._device_type, dtype=torch.bfloat16):
            return as_float32(network_pass(*args, **kwargs))

    def generate(self, *args: Any, **kwargs: Any) -> GeneratedFrame:
        """:meth:`SGANVO.generate`: the frame's depth and motion."""
        return self._run(self.model.generate, *args, **kwargs)

    def bottom_up(self, *args: Any, **kwargs: Any) -> tuple[StepOutput, SGANVOState]:
        """:meth:`SGANVO.bottom_up`: the frame's error images, the next step's input."""
        return self._run(self.model.bottom_up, *args, **kwargs)

    def top_down(self, state: SGANVOState) -> Hidden:
        """:meth:`SGANVO.top_down`: the next frame's ConvLSTM states."""
        return self._run(self.model.top_down, state)

    def reset_hidden(self, state: SGANVOState) -> SGANVOState:
        """:meth:`SGANVO.reset_hidden`: the state with its ConvLSTM states zeroed."""
        return self.model.reset_hidden(state)
