"""The network's shape as one plain-dict-serialisable dataclass, with the named presets.

The paper states only a few widths (the sub-pixel branch's 64/32/4 channels and the critic of
Table I); every other width here is our choice, made so that the ``paper`` preset runs at
KITTI's 10 frames/s on two CPU cores (``docs/model.md`` gives the reasoning and figures).
The ablations of the paper's Table V are values of ``num_layers`` and ``window``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

from sganvo_ros.plain_dict import from_plain_dict, to_plain_dict

_TUPLE_FIELDS = (
    "depth_encoder_channels",
    "depth_decoder_channels",
    "subpixel_channels",
    "pose_channels",
    "pose_fc_channels",
    "pose_pool_size",
)


def _typed(name: str, annotation: str, value: Any) -> Any:
    """Check one field's type (YAML gives strings easily); ints may stand for floats."""
    if annotation.startswith("tuple"):
        if isinstance(value, list | tuple) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            return tuple(value)
        raise ValueError(f"config {name} must be a list of integers, got {value!r}")
    if annotation == "int" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if annotation == "float" and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if annotation == "str" and isinstance(value, str):
        return value
    raise ValueError(f"config {name} must be {annotation}, got {value!r}")


@dataclass(frozen=True)
class SGANVOConfig:
    """Every size of the SGANVO generator stack; the critics follow from it.

    Layer ``l >= 1`` works at ``1 / 2**l`` of the input size (each A-unit max-pools by 2);
    ``A^l`` has ``a_channels_base * 2**(l-1)`` channels and ``R^l`` has
    ``r_channels_base * 2**(l-1)``, so ``num_layers`` alone sets the depth of the stack.
    ``R^0`` has ``r0_channels`` channels and runs at ``1 / r0_scale`` of the input size.
    """

    height: int = 128
    width: int = 416
    window: int = 3
    num_layers: int = 2
    r0_channels: int = 16
    r0_scale: int = 2
    a_channels_base: int = 16
    r_channels_base: int = 16
    depth_encoder_channels: tuple[int, ...] = (32, 64, 128, 256, 256)
    depth_decoder_channels: tuple[int, ...] = (16, 32, 64, 128)
    subpixel_channels: tuple[int, ...] = (64, 32)
    min_disparity: float = 0.001
    max_disparity: float = 0.3
    initial_disparity: float = 0.03
    pose_channels: tuple[int, ...] = (16, 32, 64, 128, 256, 256, 256)
    pose_fc_channels: tuple[int, ...] = (512, 512)
    pose_translation_scale: float = 1.0
    pose_rotation_scale: float = 0.1
    pose_norm: str = "group"
    pose_activation: str = "elu"
    pose_pool_size: tuple[int, ...] = (1, 4)
    decoder_upsampling: str = "subpixel"

    def __post_init__(self) -> None:
        for field in fields(self):
            object.__setattr__(
                self, field.name, _typed(field.name, field.type, getattr(self, field.name))
            )
        positive = {
            "window": self.window,
            "num_layers": self.num_layers,
            "r0_channels": self.r0_channels,
            "r0_scale": self.r0_scale,
            "a_channels_base": self.a_channels_base,
            "r_channels_base": self.r_channels_base,
        }
        for name, value in positive.items():
            if value < 1:
                raise ValueError(f"config {name} must be >= 1, got {value}")
        for name in _TUPLE_FIELDS:
            values = getattr(self, name)
            if not values or min(values) < 1:
                raise ValueError(f"config {name} must be a non-empty list of widths >= 1")
        if self.r0_scale & (self.r0_scale - 1):
            raise ValueError(f"config r0_scale must be a power of two, got {self.r0_scale}")
        if len(self.depth_decoder_channels) != len(self.depth_encoder_channels) - 1:
            raise ValueError(
                "config depth_decoder_channels needs one width per encoder level but the "
                f"coarsest: {len(self.depth_encoder_channels) - 1}, "
                f"got {len(self.depth_decoder_channels)}"
            )
        if not 0.0 < self.min_disparity < self.initial_disparity < self.max_disparity:
            raise ValueError(
                "config needs 0 < min_disparity < initial_disparity < max_disparity, got "
                f"{self.min_disparity}, {self.initial_disparity}, {self.max_disparity}"
            )
        if self.pose_translation_scale <= 0 or self.pose_rotation_scale <= 0:
            raise ValueError("config pose output scales must be > 0")
        for name, allowed in CHOICES.items():
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(
                    f"config {name} must be one of {', '.join(allowed)}, got {value!r}"
                )
        if len(self.pose_pool_size) != 2:
            raise ValueError(
                f"config pose_pool_size must be [rows, columns], got {list(self.pose_pool_size)}"
            )
        multiple = self.size_multiple
        for name, size in (("height", self.height), ("width", self.width)):
            if size < multiple or size % multiple:
                below = max(multiple, size // multiple * multiple)
                raise ValueError(
                    f"config {name} {size} is not a positive multiple of {multiple} (set by "
                    f"the depth encoder, the layers and r0_scale); take e.g. {below} or "
                    f"{below + multiple}"
                )

    @property
    def size_multiple(self) -> int:
        """Image sides must be multiples of this: the coarsest map must tile the image."""
        levels = max(
            len(self.depth_encoder_channels), self.num_layers, int(math.log2(self.r0_scale))
        )
        return 2**levels

    @property
    def num_scales(self) -> int:
        """Count the disparity outputs: one per decoder level."""
        return len(self.depth_decoder_channels)

    def a_channels(self, layer: int) -> int:
        """Channels of ``A^l`` (``A^0`` is the RGB image)."""
        return 3 if layer == 0 else self.a_channels_base * 2 ** (layer - 1)

    def r_channels(self, layer: int) -> int:
        """Channels of the hidden state ``R^l``."""
        return self.r0_channels if layer == 0 else self.r_channels_base * 2 ** (layer - 1)

    def r_size(self, layer: int) -> tuple[int, int]:
        """``(height, width)`` of ``R^l``; layer ``l >= 1`` matches ``A^l``."""
        factor = self.r0_scale if layer == 0 else 2**layer
        return self.height // factor, self.width // factor

    def a_size(self, layer: int) -> tuple[int, int]:
        """``(height, width)`` of ``A^l``, ``A_hat^l`` and ``E^l``."""
        return self.height // 2**layer, self.width // 2**layer

    def to_dict(self) -> dict[str, Any]:
        """Plain python values only (lists, not tuples), so YAML and checkpoints take it."""
        return to_plain_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SGANVOConfig:
        """Build from :meth:`to_dict` output; unknown keys are an error that names them."""
        return from_plain_dict(cls, data)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SGANVOConfig:
        """Return a named preset (``paper`` or ``lite``), with fields optionally overridden."""
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}")
        base = dataclasses.asdict(PRESETS[name])
        unknown = sorted(set(overrides) - set(base))
        if unknown:
            raise ValueError(f"unknown SGANVOConfig keys: {', '.join(unknown)}")
        base.update(overrides)
        return cls(**base)


# The values of the string fields. ``pose_norm``: GroupNorm after every PoseNet convolution
# (``group``) or none, as before version 2 of the checkpoints; ``pose_activation``: of the
# pose heads' hidden layers, ELU (a unit can never go silent for every input) or ReLU;
# ``decoder_upsampling``: how
# each depth decoder level brings the coarser features up, a sub-pixel convolution as the
# paper says (``subpixel``) or nearest-neighbour up-sampling and a convolution (``nearest``).
CHOICES: dict[str, tuple[str, ...]] = {
    "pose_norm": ("group", "none"),
    "pose_activation": ("elu", "relu"),
    "decoder_upsampling": ("subpixel", "nearest"),
}

# What checkpoints of format version 1 were, before these fields existed.
VERSION_1_FIELDS: dict[str, Any] = {
    "pose_norm": "none",
    "pose_activation": "relu",
    "pose_pool_size": [1, 1],
    "decoder_upsampling": "nearest",
}

PRESETS: dict[str, SGANVOConfig] = {
    # The paper's set-up (416x128, N=3, L=2, sub-pixel branch 64/32/4); widths it does not
    # state are ours, sized for 10 frames/s on two CPU cores.
    "paper": SGANVOConfig(),
    # About a quarter of the paper preset's compute: for CPU training and slow robots.
    "lite": SGANVOConfig(
        r0_channels=8,
        r0_scale=4,
        a_channels_base=8,
        r_channels_base=8,
        depth_encoder_channels=(16, 32, 64, 128, 128),
        depth_decoder_channels=(16, 16, 32, 64),
        subpixel_channels=(32, 16),
        pose_channels=(16, 32, 64, 64, 128, 128, 128),
        pose_fc_channels=(128,),
    ),
}
