"""Depth metrics of the Eigen protocol (the paper's Table II), as published numbers use them.

Per image, as in SfMLearner's ``kitti_eval/eval_depth.py`` and Monodepth2's
``evaluate_depth.py``: the prediction is resized to the ground-truth size (bilinear in
depth, as SfMLearner, whose split and 416x128 input the paper follows; Monodepth2 resizes
disparity, which differs only at depth edges); pixels count where the ground truth lies
strictly between ``min_depth_m`` (1e-3) and ``max_depth_m`` (80), optionally inside the
Garg crop; with median scaling (for monocular-trained models; off by default, as SGANVO
is stereo-trained) the prediction is multiplied by ``median(gt) / median(pred)`` over
those pixels; the prediction is then clamped to ``[min_depth_m, max_depth_m]``. Abs Rel,
Sq Rel, RMSE, RMSE log and the ``delta < 1.25^k`` ratios are computed per image and
averaged over images.

Depth maps come from a folder of files named by image (``NAME.png``: KITTI 16-bit depth,
metres x 256, 0 = no depth; ``NAME.npy``: float metres), from one ``.npz`` (one 2-D array
per key, or a single key ``data`` holding ``[N, H, W]``) or from one ``.npy`` of
``[N, H, W]`` (SfMLearner's prediction file); stacked arrays name their images ``0..N-1``.
Pickled object arrays (Monodepth2's ``gt_depths.npz``) are refused, because loading one
runs code; re-save them as one key per image.

Bad input ends in one :class:`DepthEvalError` that names the file (and the image of a
stacked file): a damaged ``.npz``, ``.npy`` or PNG, an array that is not a 2-D map. A
prediction with a NaN or an infinity is refused, never scored on its finite pixels, so a
network that fails on part of an image cannot score well; a non-finite ground-truth pixel
is "no depth", like 0. Images without any valid ground-truth pixel are left out of the
means and counted (``images_without_gt``).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from sganvo_ros.data.depth_png import read_depth_png

LOG = logging.getLogger(__name__)

GARG_CROP_FRACTIONS = (0.40810811, 0.99189189, 0.03594771, 0.96405229)
NUMPY_MAGICS = (b"\x93NUMPY", b"PK\x03\x04", b"PK\x05\x06")  # .npy, .npz (a zip, or empty)
METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


class DepthEvalError(ValueError):
    """Depth maps that cannot be evaluated; the message names the file or image."""


@dataclass
class DepthEvalConfig:
    """The Eigen protocol's settings; the defaults are those of the published tables."""

    min_depth_m: float = 1e-3
    max_depth_m: float = 80.0
    garg_crop: bool = True
    median_scaling: bool = False

    def __post_init__(self) -> None:
        if not 0 < self.min_depth_m < self.max_depth_m:
            raise DepthEvalError(
                f"need 0 < min_depth_m < max_depth_m, got {self.min_depth_m}, {self.max_depth_m}"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> DepthEvalConfig:
        unknown = sorted(set(values) - set(cls.__dataclass_fields__))
        if unknown:
            raise DepthEvalError(f"unknown depth evaluation keys: {', '.join(unknown)}")
        return cls(**values)


def garg_crop_mask(height: int, width: int) -> np.ndarray:
    """Return the Garg et al. (ECCV 2016) evaluation crop as a boolean ``[H, W]`` mask."""
    top, bottom, left, right = (
        int(f * n)
        for f, n in zip(GARG_CROP_FRACTIONS, (height, height, width, width), strict=True)
    )
    mask = np.zeros((height, width), dtype=bool)
    mask[top:bottom, left:right] = True
    return mask


def depth_errors(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """Return the seven metrics over matching 1-D arrays of valid depths (metres)."""
    gt = gt.astype(np.float64)
    pred = pred.astype(np.float64)
    ratio = np.maximum(gt / pred, pred / gt)
    return {
        "abs_rel": float(np.mean(np.abs(gt - pred) / gt)),
        "sq_rel": float(np.mean((gt - pred) ** 2 / gt)),
        "rmse": float(np.sqrt(np.mean((gt - pred) ** 2))),
        "rmse_log": float(np.sqrt(np.mean((np.log(gt) - np.log(pred)) ** 2))),
        "a1": float(np.mean(ratio < 1.25)),
        "a2": float(np.mean(ratio < 1.25**2)),
        "a3": float(np.mean(ratio < 1.25**3)),
    }


@dataclass
class ImageResult:
    name: str
    pixels: int
    metrics: dict[str, float]
    ratio: float | None


def evaluate_depth_map(
    gt: np.ndarray,
    pred: np.ndarray,
    config: DepthEvalConfig,
    name: str = "image",
    where: str | None = None,
) -> ImageResult | None:
    """Score one prediction; ``None`` when the ground truth has no valid pixel.

    ``where`` names the prediction in errors (its file), ``name`` in the result.
    """
    where = where or f"prediction {name}"
    if not np.isfinite(pred).all():
        bad = int((~np.isfinite(pred)).sum())
        raise DepthEvalError(f"{where}: {bad} non-finite depths")
    height, width = gt.shape
    if pred.shape != gt.shape:
        pred = cv2.resize(pred.astype(np.float32), (width, height), interpolation=cv2.INTER_LINEAR)
    mask = (gt > config.min_depth_m) & (gt < config.max_depth_m)
    if config.garg_crop:
        mask &= garg_crop_mask(height, width)
    if not mask.any():
        return None
    gt_valid = gt[mask].astype(np.float64)
    pred_valid = pred[mask].astype(np.float64)
    ratio = None
    if config.median_scaling:
        median = float(np.median(pred_valid))
        if median <= 0:
            raise DepthEvalError(f"{where}: median depth {median} is not positive")
        ratio = float(np.median(gt_valid)) / median
        pred_valid *= ratio
    pred_valid = np.clip(pred_valid, config.min_depth_m, config.max_depth_m)
    return ImageResult(name, int(mask.sum()), depth_errors(gt_valid, pred_valid), ratio)


class DepthMaps:
    """Depth maps by name from a folder, an ``.npz`` or an ``.npy``, read one at a time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._files: dict[str, Path] = {}
        self._arrays: dict[str, np.ndarray] | None = None
        if self.path.is_dir():
            for file in sorted(self.path.iterdir()):
                if file.suffix not in (".png", ".npy"):
                    continue
                if file.stem in self._files:
                    raise DepthEvalError(f"{self.path}: both .png and .npy for {file.stem}")
                self._files[file.stem] = file
            self.names = list(self._files)
        elif self.path.suffix in (".npz", ".npy") and self.path.is_file():
            self._arrays = self._load_arrays()
            self.names = list(self._arrays)
        else:
            raise DepthEvalError(
                f"{self.path}: expected a folder of .png/.npy depth maps, an .npz or an .npy"
            )
        if not self.names:
            raise DepthEvalError(f"{self.path}: no depth maps")

    def _load_arrays(self) -> dict[str, np.ndarray]:
        arrays = load_numpy(self.path)
        if isinstance(arrays, np.ndarray):
            arrays = {self.path.stem: arrays} if arrays.ndim == 2 else {"data": arrays}
        if list(arrays) == ["data"] and arrays["data"].ndim == 3:
            return {str(i): image for i, image in enumerate(arrays["data"])}
        return arrays

    def where(self, name: str) -> str:
        """Return the file (and key) that holds image ``name``, for messages."""
        return str(self._files[name]) if self._arrays is None else f"{self.path}[{name}]"

    def read(self, name: str) -> np.ndarray:
        """Return image ``name`` as float32 metres ``[H, W]``."""
        if self._arrays is not None:
            depth = self._arrays[name]
        else:
            file = self._files[name]
            depth = read_depth_png(file) if file.suffix == ".png" else load_numpy(file)
        if not _is_depth_map(depth):
            found = f"{depth.dtype} {depth.shape}" if isinstance(depth, np.ndarray) else "an .npz"
            raise DepthEvalError(
                f"{self.where(name)}: expected a 2-D numeric depth map, got {found}"
            )
        with np.errstate(over="ignore"):  # beyond float32: infinite, refused in a prediction
            return depth.astype(np.float32)


def _is_depth_map(value: object) -> bool:
    return (
        isinstance(value, np.ndarray)
        and value.ndim == 2
        and 0 not in value.shape
        and (np.issubdtype(value.dtype, np.integer) or np.issubdtype(value.dtype, np.floating))
    )


def load_numpy(path: Path) -> np.ndarray | dict[str, np.ndarray]:
    """Read an ``.npy`` (one array) or an ``.npz`` (arrays by key) without pickle.

    Every failure is a :class:`DepthEvalError` naming the file: numpy raises BadZipFile,
    zlib.error, EOFError or ValueError for a damaged file, and tries pickle on a foreign one.
    """
    try:
        with path.open("rb") as stream:
            magic = stream.read(6)
    except OSError as err:
        raise DepthEvalError(f"{path}: cannot read ({err.strerror})") from None
    if not magic.startswith(NUMPY_MAGICS):
        raise DepthEvalError(f"{path}: not an .npy or .npz file")
    try:
        loaded = np.load(path, allow_pickle=False)
        if isinstance(loaded, np.ndarray):
            return loaded
        with loaded:
            arrays = {key: loaded[key] for key in loaded.files}
    except ValueError as err:
        if "pickle" in str(err):
            raise DepthEvalError(
                f"{path}: cannot load without pickle ({err}); save one array per key"
            ) from None
        raise DepthEvalError(f"{path}: damaged ({err})") from None
    except Exception as err:  # a damaged zip or stream; MemoryError for a lying header
        raise DepthEvalError(f"{path}: damaged ({type(err).__name__}: {err})") from None
    not_arrays = [key for key, value in arrays.items() if not isinstance(value, np.ndarray)]
    if not_arrays:
        raise DepthEvalError(f"{path}: {not_arrays[0]!r} is not a numpy array")
    return arrays


@dataclass
class DepthEvaluation:
    """Mean metrics over images, with what was left out and each image's own numbers."""

    config: DepthEvalConfig
    images: list[ImageResult] = field(default_factory=list)
    without_gt: list[str] = field(default_factory=list)

    def metrics(self) -> dict[str, float | None]:
        if not self.images:
            return dict.fromkeys(METRICS)
        return {m: float(np.mean([i.metrics[m] for i in self.images])) for m in METRICS}

    def to_dict(self) -> dict:
        result = {
            "config": self.config.to_dict(),
            "images": len(self.images),
            "images_without_gt": self.without_gt,
            **self.metrics(),
            "per_image": [{"name": i.name, "pixels": i.pixels, **i.metrics} for i in self.images],
        }
        if self.config.median_scaling and self.images:
            ratios = np.array([i.ratio for i in self.images])
            median = float(np.median(ratios))
            result["median_scaling"] = {
                "ratio_median": median,
                "ratio_std_over_median": float(np.std(ratios / median)),
            }
        return result


def evaluate_depth(
    gt: DepthMaps, pred: DepthMaps, config: DepthEvalConfig | None = None
) -> DepthEvaluation:
    """Score every ground-truth map against the prediction of the same name."""
    config = config or DepthEvalConfig()
    predicted = set(pred.names)
    missing = [n for n in gt.names if n not in predicted]
    if missing:
        raise DepthEvalError(
            f"{len(missing)} ground-truth maps in {gt.path} have no prediction in "
            f"{pred.path}: {', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
        )
    extra = len(predicted - set(gt.names))
    if extra:
        LOG.info("%d predictions in %s have no ground truth, not evaluated", extra, pred.path)
    evaluation = DepthEvaluation(config)
    for name in tqdm(gt.names, desc="depth", unit="image", disable=None):
        result = evaluate_depth_map(gt.read(name), pred.read(name), config, name, pred.where(name))
        if result is None:
            evaluation.without_gt.append(name)
        else:
            evaluation.images.append(result)
    if evaluation.without_gt:
        LOG.warning("%d images have no valid ground truth pixel", len(evaluation.without_gt))
    if not evaluation.images:
        raise DepthEvalError(f"{gt.path}: no image has a valid ground-truth pixel")
    return evaluation
