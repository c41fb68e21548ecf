"""A run's two checkpoints, ``last.pt`` (to resume) and ``best.pt`` (to ship), in its folder.

Both go through :func:`sganvo_ros.checkpoint.save_checkpoint`, which writes a temporary file
and renames it, so a crash or SIGKILL mid-write leaves the previous checkpoint intact. The
``training`` part of ``last.pt`` holds everything an exact resume needs: optimiser and
scheduler states, the iteration counters, where in the epoch's window order the run stood,
and every rank's random-generator states (see :mod:`sganvo_ros.train.rng`).
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Any

from sganvo_ros.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from sganvo_ros.model import SGANVOConfig

LOGGER = logging.getLogger(__name__)
LAST = "last.pt"
BEST = "best.pt"


class ResumeError(ValueError):
    """``--resume`` cannot continue this run (no checkpoint, or a different network)."""


class RunCheckpoints:
    """Writes and finds the checkpoints of the run in ``out_dir``."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.last_path = out_dir / LAST
        self.best_path = out_dir / BEST

    def save(
        self,
        which: str,
        model_config: SGANVOConfig,
        model_state: dict[str, Any],
        critic_state: dict[str, Any],
        training: dict[str, Any],
    ) -> Path:
        """Atomically write ``last`` or ``best``; return its path."""
        path = self.last_path if which == "last" else self.best_path
        save_checkpoint(path, model_config, model_state, critic_state, training)
        LOGGER.debug("wrote %s at iteration %d", path, training.get("iteration", -1))
        return path

    def previous_run(self) -> list[Path]:
        """Return what a run already left in the folder: checkpoints, logs, saved config."""
        names = (LAST, BEST, "scalars.csv", "train_config.yaml", "tensorboard")
        return [self.out_dir / name for name in names if (self.out_dir / name).exists()]

    def clear_previous_run(self) -> None:
        """Delete :meth:`previous_run` (``--overwrite``): two runs never share one log."""
        for path in self.previous_run():
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()

    def load_for_resume(self, model_config: SGANVOConfig) -> Checkpoint:
        """Return ``last.pt``, checking it was written for the same network."""
        if not self.last_path.exists():
            raise ResumeError(f"{self.last_path}: no checkpoint to resume from")
        checkpoint = load_checkpoint(self.last_path)
        if not checkpoint.training or "iteration" not in checkpoint.training:
            raise ResumeError(f"{self.last_path}: holds no training state (an exported model?)")
        changed = changed_fields(checkpoint.config, model_config)
        if changed:
            raise ResumeError(
                f"{self.last_path}: written for a different network (changed: "
                f"{', '.join(changed)}); resume with the run's own config"
            )
        return checkpoint


def changed_fields(saved: SGANVOConfig, wanted: SGANVOConfig) -> list[str]:
    """Names of the network fields where two configurations differ."""
    saved_fields = saved.to_dict()
    return sorted(k for k, v in wanted.to_dict().items() if saved_fields.get(k) != v)


def load_initial_weights(path: str | Path, model_config: SGANVOConfig) -> Checkpoint:
    """Return the checkpoint ``--init`` starts from, refused unless it is this network.

    Any checkpoint will do (an exported model such as the shipped one, or a run's
    ``best.pt``/``last.pt``); only its weights are used, and the critics' where it has them.
    """
    checkpoint = load_checkpoint(path)
    changed = changed_fields(checkpoint.config, model_config)
    if changed:
        raise ResumeError(
            f"--init {path}: its network differs from the config's in {', '.join(changed)}; "
            "set model.preset and model.overrides to match it"
        )
    return checkpoint


def export_model(source: str | Path, target: str | Path) -> Path:
    """Write ``source``'s generators alone (no critics, no training state) to ``target``.

    What inference needs is a fraction of a training checkpoint: critics and Adam moments
    triple its size. The result loads with :func:`sganvo_ros.checkpoint.load_model`.
    """
    checkpoint = load_checkpoint(source)
    target = Path(target)
    save_checkpoint(target, checkpoint.config, checkpoint.model_state)
    return target
