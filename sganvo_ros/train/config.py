"""Training configuration: a dataclass tree that a YAML file fills and command-line flags override.

Every hyperparameter of a run lives here, so the YAML file (saved beside the checkpoints) is the
whole recipe. Unknown keys are errors that name them, at any depth, because a misspelt key
silently falling back to a default would make a run that looks configured and is not. No
setting takes a NaN or an infinity, so either is an error that names its key.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sganvo_ros.data.augment import AugmentConfig
from sganvo_ros.data.bag_dataset import WindowConfig
from sganvo_ros.data.bag_reader import DEFAULT_TOLERANCE_S
from sganvo_ros.data.topics import StereoTopics
from sganvo_ros.losses import LossWeights
from sganvo_ros.model import GENERATOR_PARTS, SGANVOConfig
from sganvo_ros.vo.network_input import INPUT_FITS
from sganvo_ros.vo.odometer import OdometerConfig

_EXPONENT_NUMBER = re.compile(r"[-+]?\d+(\.\d*)?[eE][-+]?\d+")


class ConfigError(ValueError):
    """A training configuration that cannot be used; the message names the file or key."""


@dataclass
class ModelSection:
    """Which network to train: a preset of :class:`SGANVOConfig` plus field overrides."""

    preset: str = "paper"
    overrides: dict[str, Any] = field(default_factory=dict)

    def build(self) -> SGANVOConfig:
        """Return the network configuration: the preset with ``overrides`` applied."""
        try:
            base = SGANVOConfig.preset(self.preset).to_dict()
            return SGANVOConfig.from_dict({**base, **self.overrides})
        except ValueError as err:
            raise ConfigError(f"model: {err}") from None


@dataclass
class KittiFolder:
    """A KITTI odometry folder and sequence (with ``depth_2`` ground truth) for validation."""

    path: str
    sequence: str = "00"


def _paper_augmentations() -> AugmentConfig:
    return AugmentConfig(enabled=True)


@dataclass
class DataSection:
    """Where the windows come from and how they are cut, shuffled, augmented and batched.

    The window length and the image size are the network's (``model``), never set here.
    With ``previous_frame`` each window carries the frame before it as well: the first step
    of the window then estimates its motion from that real previous image on zeroed states,
    which is what the odometer meets after every reset (``docs/training.md``). Without it
    the first frame is its own previous frame and its motion is the identity (the paper).
    With ``shuffle_buffer > 0`` every epoch interleaves the bags at random and mixes
    ``shuffle_buffer`` windows (shared out over the bags) in memory, all drawn from
    ``(seed, epoch)``: random yet repeatable, which exact resume relies on. 0 keeps bag order.
    """

    bags: list[str] = field(default_factory=list)
    val_bags: list[str] = field(default_factory=list)
    val_kitti: list[KittiFolder] = field(default_factory=list)
    batch_size: int = 4
    stride: int = 1
    shuffle_buffer: int = 256
    tolerance_s: float = DEFAULT_TOLERANCE_S
    max_gap_s: float = 0.5
    previous_frame: bool = True
    input_fit: str = "crop"  # an image of another shape: as the odometer's input_fit
    topics: StereoTopics = field(default_factory=StereoTopics)
    augment: AugmentConfig = field(default_factory=_paper_augmentations)

    @property
    def lead_frames(self) -> int:
        """Frames a window carries before its first step: 1 with ``previous_frame``."""
        return 1 if self.previous_frame else 0

    def window_config(self, model: SGANVOConfig) -> WindowConfig:
        """Return the dataset's settings for ``model``'s window length and image size."""
        return WindowConfig(
            window=model.window + self.lead_frames,
            stride=self.stride,
            width=model.width,
            height=model.height,
            tolerance_s=self.tolerance_s,
            max_gap_s=self.max_gap_s,
            shuffle_buffer=self.shuffle_buffer,
            topics=self.topics,
            augment=self.augment,
            input_fit=self.input_fit,
        )


@dataclass
class OptimSection:
    """Adam for generators and critics, with the paper's step schedule.

    ``lr`` halves (``lr_decay_factor``) every ``lr_decay_fraction`` of the total iterations
    (the paper: every 1/5). ``critic_steps`` critic updates run on each window before the
    generator update, each with a fresh gradient-penalty interpolation: WGAN-GP's n_critic,
    5 as in Gulrajani et al.'s algorithm, which the paper follows (``docs/training.md``).
    ``frozen`` names generator parts (``GENERATOR_PARTS``) that keep their weights, for a
    fine-tune of one part alone: freezing every part but ``depth_net`` keeps the motion.
    """

    lr: float = 1e-4
    critic_lr: float = 1e-4
    betas: list[float] = field(default_factory=lambda: [0.9, 0.999])
    lr_decay_factor: float = 0.5
    lr_decay_fraction: float = 0.2
    epochs: int = 30
    max_iterations: int | None = None
    critic_steps: int = 5
    grad_clip_norm: float | None = None
    max_nonfinite_steps: int = 10
    frozen: list[str] = field(default_factory=list)


# Validation's metrics, lower is better; each is scored for both inference paths, as
# ``network/NAME`` (the network alone, the paper's method) and ``odometer/NAME``. Validation
# also logs ``PATH/yaw_corr`` (higher is better, sganvo_ros.evaluate.motion) and, with
# ``reversal_every``, ``network/reversal_corr`` and ``network/motion_yaw_corr`` (higher is
# better) and ``network/appearance_share`` (sganvo_ros.evaluate.reversal).
PATH_METRICS = (
    "t_rel",
    "speed_err",
    "r_rel",
    "ate",
    "snippet_ate",
    "rpe_trans",
    "rpe_rot",
    "abs_rel",
    "sq_rel",
    "rmse",
)
LOWER_IS_BETTER = (
    *(f"{path}/{name}" for path in ("network", "odometer") for name in PATH_METRICS),
    "network/appearance_share",
    "train_loss",
)


@dataclass
class ValidationSection:
    """How often validation runs, how much of each held-out drive it uses, what "best" means.

    Every pass scores two paths: the network alone (``network/...``: its own motion and
    depth, the paper's method) and the odometer (``odometer/...``) that ``odometer``
    configures: the node's, but with ``stereo_depth`` off by default, so its depth is the
    network's too, and the network in float32, so that the figures and ``best.pt`` are the
    same on every machine. A YAML ``odometer`` mapping is a whole ``OdometerConfig``: keys it
    leaves out take the node's values, ``stereo_depth`` and ``network_precision`` (``auto``)
    included, so the shipped YAMLs set both. ``best_metric`` is one of
    :data:`LOWER_IS_BETTER`, the network alone's ``t_rel`` by default, so a refinement that
    hides a failing network cannot pick ``best.pt``; without held-out drives (or when they
    are too short for it, as ``t_rel`` needs 100 m) the epoch's mean training loss decides.
    ``reversal_every`` > 0 also runs every such pair of each drive backwards through the
    network alone (``network/reversal_corr``, ``motion_yaw_corr``, ``appearance_share``:
    whether it reads the motion or the scene); it costs two more network steps a pair.
    """

    every_epochs: int = 1
    every_iterations: int | None = None
    max_frames: int | None = None
    snippet_length: int = 5
    best_metric: str = "network/t_rel"
    reversal_every: int = 0
    odometer: OdometerConfig = field(
        default_factory=lambda: OdometerConfig(stereo_depth=False, network_precision="float32")
    )


@dataclass
class CheckpointSection:
    """When ``last.pt`` is rewritten; a SIGKILL loses at most ``interval`` iterations."""

    interval: int = 500


@dataclass
class LoggingSection:
    """What a person watching the run sees: bar, TensorBoard, CSV."""

    progress_bar: bool = True
    scalar_interval: int = 10
    image_interval: int = 500
    tensorboard: bool = True
    csv: bool = True


@dataclass
class TrainConfig:
    """A whole training run; ``out`` holds checkpoints, logs and a copy of this config."""

    model: ModelSection = field(default_factory=ModelSection)
    data: DataSection = field(default_factory=DataSection)
    optim: OptimSection = field(default_factory=OptimSection)
    losses: LossWeights = field(default_factory=LossWeights)
    validation: ValidationSection = field(default_factory=ValidationSection)
    checkpoint: CheckpointSection = field(default_factory=CheckpointSection)
    logging: LoggingSection = field(default_factory=LoggingSection)
    seed: int = 0
    device: str = "auto"
    cpu_threads: int | None = None
    amp: bool = False
    out: str = "runs/sganvo"
    init: str | None = None  # fine-tune from this checkpoint's weights (same network)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Reject values no run can use, naming the key."""
        non_finite = _non_finite_keys(self.to_dict(), "")
        if non_finite:
            raise ConfigError(f"not a finite number: {', '.join(non_finite)}")
        checks = [
            (self.device in ("auto", "cpu", "cuda") or self.device.startswith("cuda:"), "device"),
            (self.cpu_threads is None or self.cpu_threads >= 1, "cpu_threads"),
            (self.seed >= 0, "seed"),
            (self.data.batch_size >= 1, "data.batch_size"),
            (self.data.stride >= 1, "data.stride"),
            (self.data.shuffle_buffer >= 0, "data.shuffle_buffer"),
            (self.optim.lr > 0 and self.optim.critic_lr > 0, "optim.lr / optim.critic_lr"),
            (
                len(self.optim.betas) == 2 and all(0 <= b < 1 for b in self.optim.betas),
                "optim.betas (two numbers from 0 to below 1)",
            ),
            (0 < self.optim.lr_decay_fraction <= 1, "optim.lr_decay_fraction"),
            (0 < self.optim.lr_decay_factor <= 1, "optim.lr_decay_factor"),
            (self.optim.epochs >= 1, "optim.epochs"),
            (
                self.optim.max_iterations is None or self.optim.max_iterations >= 1,
                "optim.max_iterations",
            ),
            (self.optim.critic_steps >= 0, "optim.critic_steps"),
            (self.optim.max_nonfinite_steps >= 1, "optim.max_nonfinite_steps"),
            (
                set(self.optim.frozen) <= set(GENERATOR_PARTS)
                and len(set(self.optim.frozen)) < len(GENERATOR_PARTS),
                f"optim.frozen (some of {', '.join(GENERATOR_PARTS)}, not all)",
            ),
            (
                self.optim.grad_clip_norm is None or self.optim.grad_clip_norm > 0,
                "optim.grad_clip_norm",
            ),
            (self.checkpoint.interval >= 1, "checkpoint.interval"),
            (self.logging.scalar_interval >= 1, "logging.scalar_interval"),
            (self.logging.image_interval >= 1, "logging.image_interval"),
            (self.validation.every_epochs >= 1, "validation.every_epochs"),
            (self.validation.snippet_length >= 2, "validation.snippet_length"),
            (self.validation.reversal_every >= 0, "validation.reversal_every (0 = off)"),
            (
                self.validation.best_metric in LOWER_IS_BETTER,
                f"validation.best_metric (one of {', '.join(LOWER_IS_BETTER)})",
            ),
            (
                self.validation.max_frames is None or self.validation.max_frames >= 2,
                "validation.max_frames",
            ),
            (self.data.input_fit in INPUT_FITS, f"data.input_fit ({' or '.join(INPUT_FITS)})"),
            (
                self.validation.odometer.input_fit == self.data.input_fit,
                "validation.odometer.input_fit (the data's, data.input_fit: the network must "
                "be scored on the pixels it is trained on)",
            ),
        ]
        bad = [name for ok, name in checks if not ok]
        if bad:
            raise ConfigError(f"invalid value for {', '.join(bad)}")
        model = self.model.build()
        try:
            self.data.window_config(model)
        except ValueError as err:
            raise ConfigError(f"data: {err}") from None

    def to_dict(self) -> dict[str, Any]:
        """Return the configuration as plain python values (YAML- and checkpoint-safe)."""
        return _to_plain(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build a configuration; unknown keys raise :class:`ConfigError` naming them."""
        return _from_plain(cls, data, "")


def _non_finite_keys(value: Any, key: str) -> list[str]:
    """Keys of the NaN and infinite numbers in a plain config (no setting takes one)."""
    if isinstance(value, dict):
        return [k for name, v in value.items() for k in _non_finite_keys(v, _join(key, name))]
    if isinstance(value, list):
        return [k for i, v in enumerate(value) for k in _non_finite_keys(v, f"{key}[{i}]")]
    return [key] if isinstance(value, float) and not math.isfinite(value) else []


def _join(where: str, name: Any) -> str:
    return f"{where}.{name}" if where else str(name)


def _to_plain(value: Any) -> Any:
    if hasattr(value, "to_dict") and not isinstance(value, TrainConfig):
        return value.to_dict()
    if dataclasses.is_dataclass(value):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_plain(v) for k, v in value.items()}
    return value


def _from_plain(cls: type, data: Any, where: str) -> Any:
    """Build dataclass ``cls`` from a mapping, recursing into dataclass-typed fields."""
    label = where or "config"
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: expected a mapping, found {type(data).__name__}")
    if hasattr(cls, "from_dict") and cls is not TrainConfig:
        try:
            return cls.from_dict(data)
        except ValueError as err:
            raise ConfigError(f"{label}: {err}") from None
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        prefix = f"{where}." if where else ""
        raise ConfigError("unknown config key(s): " + ", ".join(prefix + str(k) for k in unknown))
    kwargs = {}
    for name, value in data.items():
        key = f"{where}.{name}" if where else name
        kwargs[name] = _convert(hints[name], value, key)
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ConfigError(f"{label}: {err}") from None


def _convert(hint: Any, value: Any, key: str) -> Any:
    """Check ``value`` against a field's type hint, building nested dataclasses."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        hint = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return _from_plain(hint, value, key)
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{key}: expected a list, found {value!r}")
        return [_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, found {value!r}")
        return dict(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, found {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, found {value!r}")
        return value
    if hint is float:
        if isinstance(value, str):  # YAML 1.1 reads "2e-4" (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, found {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, (str, int)) or isinstance(value, bool):
            raise ConfigError(f"{key}: expected a string, found {value!r}")
        return str(value)
    return value


def load_config(path: str | Path) -> TrainConfig:
    """Read a YAML training configuration; a missing file or bad YAML names the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read config ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    try:
        return TrainConfig.from_dict(data or {})
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def apply_overrides(config: TrainConfig, assignments: list[str]) -> TrainConfig:
    """Return ``config`` with ``section.key=value`` assignments (values parsed as YAML)."""
    data = config.to_dict()
    for assignment in assignments:
        key, sep, raw = assignment.partition("=")
        if not sep or not key:
            raise ConfigError(f"--set {assignment!r}: expected KEY=VALUE, e.g. optim.lr=2e-4")
        target = data
        parts = key.split(".")
        for part in parts[:-1]:
            if not isinstance(target.get(part), dict):
                raise ConfigError(f"--set {assignment!r}: unknown config key {key}")
            target = target[part]
        if parts[-1] not in target and not (len(parts) > 1 and parts[-2] == "overrides"):
            raise ConfigError(f"--set {assignment!r}: unknown config key {key}")
        value = yaml.safe_load(raw)
        if isinstance(value, str) and _EXPONENT_NUMBER.fullmatch(value):
            value = float(value)  # YAML 1.1 reads "2e-4" (no dot) as a string
        target[parts[-1]] = value
    return TrainConfig.from_dict(data)


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write the configuration as YAML, the recipe a run can be repeated from."""
    Path(path).write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
