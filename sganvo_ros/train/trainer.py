"""The SGANVO training loop: WGAN-GP alternation over windows of N stereo frames.

Each iteration takes a batch of windows, runs the generators over the N frames from zero states
(the paper resets the states after every window), then

1. updates the critics ``optim.critic_steps`` times on the detached real/generated pairs of
   every layer (WGAN-GP loss with gradient penalty, layer-weighted and summed), and
2. updates the generators once with the paper's final G loss
   ``alpha * L_D + beta * L_N + gamma * L_d`` over all layers and time steps.

A non-finite loss or gradient skips the update (every rank together) with a warning; too many
in a row abort with :class:`NonFiniteLossError`. ``last.pt`` is written every
``checkpoint.interval`` iterations and whenever the run stops; ``best.pt`` after each
validation that improves ``validation.best_metric``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from sganvo_ros.losses import LossWeights, critic_loss, generator_loss
from sganvo_ros.model import SGANVO, SGANVOCritics, StepOutput
from sganvo_ros.stop_signals import StopSignals
from sganvo_ros.train.checkpointing import ResumeError, RunCheckpoints, load_initial_weights
from sganvo_ros.train.config import ConfigError, TrainConfig, save_config
from sganvo_ros.train.distributed import DistributedContext, init_distributed
from sganvo_ros.train.logging_sinks import RunLog, depth_colormap
from sganvo_ros.train.rng import capture_rng_state, restore_rng_state, seed_everything
from sganvo_ros.train.teacher import OdometerTeacher
from sganvo_ros.train.train_data import TrainingWindows
from sganvo_ros.train.validation import Validator
from sganvo_ros.vo.odometer import OdometerConfig

LOGGER = logging.getLogger(__name__)


class NonFiniteLossError(ValueError):
    """Too many iterations in a row had a non-finite loss or gradient; the run aborts."""


@dataclass
class RunResult:
    """How :meth:`Trainer.run` ended: ``finished`` or ``stopped`` (signal, limit)."""

    status: str
    iteration: int
    epoch: int
    reason: str
    last_checkpoint: Path | None
    best_checkpoint: Path | None
    metrics: dict[str, float]


class _CriticObjective(nn.Module):
    """The critics with ``forward`` = their WGAN-GP loss, so DDP can wrap and sync them."""

    def __init__(self, critics: SGANVOCritics, weights: LossWeights) -> None:
        super().__init__()
        self.critics = critics
        self.weights = weights

    def forward(self, outputs: list[StepOutput]) -> dict[str, torch.Tensor]:
        return critic_loss(outputs, self.critics, self.weights)


def detach_outputs(outputs: list[StepOutput]) -> list[StepOutput]:
    """Cut the generators out of the critics' graph (the critics train on fixed fakes)."""

    def cut(value: Any) -> Any:
        if isinstance(value, torch.Tensor):
            return value.detach()
        if isinstance(value, list):
            return [cut(v) for v in value]
        return value

    return [
        dataclasses.replace(o, **{f.name: cut(getattr(o, f.name)) for f in dataclasses.fields(o)})
        for o in outputs
    ]


def trainable_parameters(model: SGANVO, frozen: list[str]) -> list[nn.Parameter]:
    """Stop the gradient of the ``frozen`` parts of ``model``; the parameters left to train."""
    for part in frozen:
        getattr(model, part).requires_grad_(False)
    if frozen:
        LOGGER.info("optim.frozen: %s keep their weights", ", ".join(frozen))
    return [parameter for parameter in model.parameters() if parameter.requires_grad]


def lr_multiplier(
    iteration: int, *, total_iterations: int, fraction: float, factor: float
) -> float:
    """Return the paper's schedule: times ``factor`` every ``fraction`` of the iterations."""
    every = max(1, round(total_iterations * fraction))
    return factor ** (iteration // every)


def _finite(value: torch.Tensor) -> bool:
    return bool(torch.isfinite(value).all().item())


def _announce_stop(received: signal.Signals) -> None:
    LOGGER.warning(
        "%s received: stopping after this iteration and saving a checkpoint "
        "(send it again to stop at once)",
        received.name,
    )


class Trainer:
    """One training run as configured; :meth:`run` trains until done or asked to stop."""

    def __init__(
        self,
        config: TrainConfig,
        *,
        resume: bool = False,
        overwrite: bool = False,
        context: DistributedContext | None = None,
    ) -> None:
        self.config = config
        self.context = context or init_distributed(config.device)
        self.device = self.context.device
        self.out_dir = Path(config.out)
        self.checkpoints = RunCheckpoints(self.out_dir)
        self._claim_out_dir(resume, overwrite)
        if config.cpu_threads is not None:
            torch.set_num_threads(config.cpu_threads)
        seed_everything(config.seed + self.context.rank)
        self.model_config = config.model.build()
        self.model = SGANVO(self.model_config).to(self.device)
        self.critics = SGANVOCritics(self.model_config).to(self.device)
        betas = tuple(config.optim.betas)
        self.optimizer_g = torch.optim.Adam(
            trainable_parameters(self.model, config.optim.frozen), config.optim.lr, betas
        )
        self.optimizer_d = torch.optim.Adam(
            self.critics.parameters(), config.optim.critic_lr, betas
        )
        self.windows = TrainingWindows(config, self.model_config, self.context)
        self.iterations_per_epoch = self.windows.batches_per_epoch
        self.total_iterations = self.iterations_per_epoch * config.optim.epochs
        if config.optim.max_iterations is not None:
            self.total_iterations = min(self.total_iterations, config.optim.max_iterations)
        self.lr_schedule = functools.partial(
            lr_multiplier,
            total_iterations=self.total_iterations,
            fraction=config.optim.lr_decay_fraction,
            factor=config.optim.lr_decay_factor,
        )
        if self.context.is_distributed:
            device_ids = [self.device.index] if self.device.type == "cuda" else None
            self.generator: nn.Module = DistributedDataParallel(self.model, device_ids=device_ids)
            self.critic_objective: nn.Module = DistributedDataParallel(
                _CriticObjective(self.critics, config.losses), device_ids=device_ids
            )
        else:
            self.generator = self.model
            self.critic_objective = _CriticObjective(self.critics, config.losses)
        self.validator = Validator(config, self.device)
        distilling = (
            config.losses.depth_distillation_weight > 0
            or config.losses.pose_distillation_weight > 0
        )
        self.teacher = (
            OdometerTeacher(
                self.model_config,
                OdometerConfig().refinement(),
                refine_motions=config.losses.pose_distillation_weight > 0,
            )
            if distilling
            else None
        )
        self.iteration = 0
        self.epoch = 0
        self.batch_in_epoch = 0
        self.nonfinite_in_a_row = 0
        self.best_value: float | None = None
        self.epoch_loss_sum = 0.0
        self.epoch_loss_count = 0
        self.last_metrics: dict[str, float] = {}
        self.validated_at: int | None = None
        self._pending_rng: list[dict[str, Any]] | None = None
        self._resumed_from: int | None = None
        if resume:
            self._load_resume_state()
        elif config.init is not None:
            self._load_initial_weights(config.init)
        if config.amp and self.device.type != "cuda":
            LOGGER.warning("amp: mixed precision runs on CUDA only; training in float32")

    # ------------------------------------------------------------------ resume

    def _claim_out_dir(self, resume: bool, overwrite: bool) -> None:
        """Refuse to start a fresh run over another one, unless told to (``--overwrite``)."""
        if resume and overwrite:
            raise ResumeError("--resume continues the run in the folder, --overwrite deletes it")
        if self.out_dir.exists() and not self.out_dir.is_dir():
            raise ConfigError(f"out {self.out_dir}: exists and is not a folder")
        previous = [] if resume else self.checkpoints.previous_run()
        self.context.barrier()  # every rank has looked before rank 0 deletes anything
        if not previous:
            return
        if not overwrite:
            raise ResumeError(
                f"{self.out_dir} already holds a run ({previous[0].name}): continue it with "
                "--resume, start over with --overwrite, or choose another --out"
            )
        if self.context.is_main:
            LOGGER.warning("--overwrite: deleting the previous run in %s", self.out_dir)
            self.checkpoints.clear_previous_run()
        self.context.barrier()

    def _load_resume_state(self) -> None:
        checkpoint = self.checkpoints.load_for_resume(self.model_config)
        training = checkpoint.training
        was_frozen = training["train_config"]["optim"].get("frozen", [])
        if sorted(was_frozen) != sorted(self.config.optim.frozen):
            raise ResumeError(
                f"{self.checkpoints.last_path}: the run kept {was_frozen or 'nothing'} fixed, "
                f"this config keeps {self.config.optim.frozen or 'nothing'} (optim.frozen); "
                "resume with the run's own value"
            )
        self.model.load_state_dict(checkpoint.model_state)
        self.critics.load_state_dict(checkpoint.critic_state)
        self.optimizer_g.load_state_dict(training["optimizer_g"])
        self.optimizer_d.load_state_dict(training["optimizer_d"])
        self.iteration = int(training["iteration"])
        self.epoch = int(training["epoch"])
        self.batch_in_epoch = int(training["batch_in_epoch"])
        self.nonfinite_in_a_row = int(training["nonfinite_in_a_row"])
        self.best_value = training["best_value"]
        self.epoch_loss_sum = float(training["epoch_loss_sum"])
        self.epoch_loss_count = int(training["epoch_loss_count"])
        self.last_metrics = dict(training["last_metrics"])
        self.validated_at = training.get("validated_at")
        rng = training["rng"]
        if len(rng) == self.context.world_size:
            self._pending_rng = rng
        else:
            LOGGER.warning(
                "resuming %d rank(s) from a run of %d: random streams restart from the seed",
                self.context.world_size,
                len(rng),
            )
        self._resumed_from = self.iteration
        LOGGER.info(
            "resuming from %s at iteration %d (epoch %d, batch %d)",
            self.checkpoints.last_path,
            self.iteration,
            self.epoch,
            self.batch_in_epoch,
        )

    def _load_initial_weights(self, path: str) -> None:
        """Fine-tune: start from ``path``'s weights with fresh optimisers and schedule."""
        checkpoint = load_initial_weights(path, self.model_config)
        self.model.load_state_dict(checkpoint.model_state)
        if checkpoint.critic_state is not None:
            self.critics.load_state_dict(checkpoint.critic_state)
        LOGGER.info(
            "starting from the weights of %s (%s)",
            path,
            "generators and critics" if checkpoint.critic_state is not None else "generators",
        )

    def _training_state(self) -> dict[str, Any]:
        # Stopped after a resume but before its first batch: the checkpoint's states still
        # wait to be restored, and they are the run's.
        rng = self._pending_rng or self.context.gather(capture_rng_state())
        return {
            "iteration": self.iteration,
            "epoch": self.epoch,
            "batch_in_epoch": self.batch_in_epoch,
            "total_iterations": self.total_iterations,
            "optimizer_g": self.optimizer_g.state_dict(),
            "optimizer_d": self.optimizer_d.state_dict(),
            "nonfinite_in_a_row": self.nonfinite_in_a_row,
            "best_value": self.best_value,
            "epoch_loss_sum": self.epoch_loss_sum,
            "epoch_loss_count": self.epoch_loss_count,
            "last_metrics": dict(self.last_metrics),
            "validated_at": self.validated_at,
            "rng": rng,
            "train_config": self.config.to_dict(),
        }

    def _save(self, which: str) -> Path | None:
        """Write a checkpoint (collective for the RNG gather; rank 0 writes)."""
        training = self._training_state()
        path = None
        if self.context.is_main:
            path = self.checkpoints.save(
                which,
                self.model_config,
                self.model.state_dict(),
                self.critics.state_dict(),
                training,
            )
        self.context.barrier()
        return path

    # ------------------------------------------------------------------ one iteration

    def _autocast(self) -> contextlib.AbstractContextManager:
        if self.config.amp and self.device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _clip_and_check(self, module: nn.Module) -> torch.Tensor:
        limit = self.config.optim.grad_clip_norm
        return torch.nn.utils.clip_grad_norm_(
            module.parameters(), limit if limit is not None else math.inf
        )

    def _set_learning_rates(self) -> None:
        multiplier = self.lr_schedule(self.iteration)
        for optimizer, lr in (
            (self.optimizer_g, self.config.optim.lr),
            (self.optimizer_d, self.config.optim.critic_lr),
        ):
            for group in optimizer.param_groups:
                group["lr"] = lr * multiplier

    def train_iteration(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """Run one critic/generator alternation; return its scalars (``skipped`` = 0 or 1)."""
        left = batch["left"].to(self.device)
        right = batch["right"].to(self.device)
        intrinsics = batch["intrinsics"].to(self.device)
        baseline = batch["baseline"].to(self.device)
        state, previous = None, None
        if self.config.data.previous_frame:
            # The lead frame is only the first step's previous image, as after a reset.
            previous = left[:, 0]
            state = self.model.initial_state(left.shape[0], device=self.device)
            state.previous_image = previous
            left, right = left[:, 1:], right[:, 1:]
        scalars: dict[str, float] = {}
        skipped_by = ""
        self._set_learning_rates()
        with self._autocast():
            outputs, _ = self.generator(left, intrinsics, baseline, right_seq=right, state=state)
        if self.config.optim.critic_steps > 0:
            fakes = detach_outputs(outputs)
            for _ in range(self.config.optim.critic_steps):
                with self._autocast():
                    d_losses = self.critic_objective(fakes)
                if self.context.any_true(not _finite(d_losses["total"])):
                    skipped_by = "critic loss"
                    break
                self.optimizer_d.zero_grad(set_to_none=True)
                d_losses["total"].backward()
                norm = self._clip_and_check(self.critics)
                if not _finite(norm):
                    skipped_by = "critic gradient"
                    break
                self.optimizer_d.step()
            scalars.update({f"train/d_{k}": float(v.detach()) for k, v in d_losses.items()})
        if not skipped_by:
            targets = None
            if self.teacher is not None:
                targets = self.teacher.targets(
                    outputs, left, right, intrinsics, baseline, previous
                )
                scalars["train/teacher_kept"] = float(targets.pose_mask.mean())
                scalars["train/teacher_measured"] = float(targets.disparity_mask.mean())
            with self._autocast():
                g_losses = generator_loss(
                    outputs,
                    left,
                    right,
                    intrinsics,
                    baseline,
                    self.critics,
                    self.config.losses,
                    targets,
                )
            scalars.update({f"train/g_{k}": float(v.detach()) for k, v in g_losses.items()})
            if self.context.any_true(not _finite(g_losses["total"])):
                skipped_by = "generator loss"
            else:
                self.optimizer_g.zero_grad(set_to_none=True)
                g_losses["total"].backward()
                norm = self._clip_and_check(self.model)
                scalars["train/g_grad_norm"] = float(norm)
                if _finite(norm):
                    self.optimizer_g.step()
                else:
                    skipped_by = "generator gradient"
        self.optimizer_g.zero_grad(set_to_none=True)
        self.optimizer_d.zero_grad(set_to_none=True)
        scalars["train/lr"] = self.optimizer_g.param_groups[0]["lr"]
        self._count_nonfinite(skipped_by, scalars)
        self._last_output = detach_outputs(outputs[-1:])[0]
        return scalars

    def _count_nonfinite(self, skipped_by: str, scalars: dict[str, float]) -> None:
        scalars["train/skipped"] = 1.0 if skipped_by else 0.0
        if not skipped_by:
            self.nonfinite_in_a_row = 0
            return
        self.nonfinite_in_a_row += 1
        limit = self.config.optim.max_nonfinite_steps
        LOGGER.warning(
            "iteration %d: non-finite %s, update skipped (%d in a row, abort at %d)",
            self.iteration + 1,
            skipped_by,
            self.nonfinite_in_a_row,
            limit,
        )
        if self.nonfinite_in_a_row >= limit:
            raise NonFiniteLossError(
                f"training aborted at iteration {self.iteration + 1}: {limit} iterations in a "
                f"row had a non-finite loss or gradient (last: {skipped_by}); lower optim.lr, "
                "set optim.grad_clip_norm or check the input bags"
            )

    def _sample_images(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """First window of the batch, last frame: what the network saw and made of it."""
        out = self._last_output
        error = out.errors[0][0]
        half = error.shape[0] // 2
        return {
            "images/input": batch["left"][0, -1],
            "images/reconstruction": out.reconstruction[0],
            "images/error": (error[:half] + error[half:]).clamp(0, 1),
            "images/depth": depth_colormap(out.depth[0]),
        }

    # ------------------------------------------------------------------ the loop

    def _epoch_batches(self) -> Iterator[dict[str, torch.Tensor]]:
        """Yield this epoch's batches from where the run stands (a resume skips those done)."""
        batches = iter(self.windows.epoch(self.epoch))
        for _ in range(self.batch_in_epoch):
            next(batches, None)
        if self._pending_rng is not None:
            # The skipped batches drew random numbers; the checkpoint's states come after them.
            restore_rng_state(self._pending_rng[self.context.rank])
            self._pending_rng = None
        return batches

    def run(
        self,
        *,
        stop_at_iteration: int | None = None,
        time_limit_s: float | None = None,
    ) -> RunResult:
        """Train until the configured end, a signal, ``stop_at_iteration`` or the time limit."""
        if self.context.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            save_config(self.config, self.out_dir / "train_config.yaml")
        log = RunLog(
            self.out_dir,
            enabled=self.context.is_main,
            tensorboard=self.config.logging.tensorboard,
            csv_file=self.config.logging.csv,
            progress_bar=self.config.logging.progress_bar,
            total=self.total_iterations,
            initial=self.iteration,
            resume_step=self._resumed_from,
        )
        start = time.monotonic()
        reason = ""
        best_path = self.checkpoints.best_path if self.checkpoints.best_path.exists() else None
        try:
            with StopSignals(_announce_stop) as signals:
                reason, best_path = self._loop(
                    log, signals, stop_at_iteration, start, time_limit_s, best_path
                )
        finally:
            log.close()
        last_path = self._save("last")
        status = "finished" if reason == "finished" else "stopped"
        if self.context.is_main:
            LOGGER.info(
                "%s at iteration %d/%d (%s); last checkpoint %s",
                status,
                self.iteration,
                self.total_iterations,
                reason,
                last_path,
            )
        return RunResult(
            status, self.iteration, self.epoch, reason, last_path, best_path, self.last_metrics
        )

    def _loop(
        self,
        log: RunLog,
        signals: StopSignals,
        stop_at_iteration: int | None,
        start: float,
        time_limit_s: float | None,
        best_path: Path | None,
    ) -> tuple[str, Path | None]:
        windows_per_iteration = self.config.data.batch_size * self.context.world_size
        rate = 0.0
        reason = self._stop_reason(signals, stop_at_iteration, start, time_limit_s)
        if reason:  # resumed at --stop-at already: not one iteration more
            return reason, best_path
        while self.iteration < self.total_iterations:
            tick = time.monotonic()
            for batch in self._epoch_batches():
                scalars = self.train_iteration(batch)
                self.iteration += 1
                self.batch_in_epoch += 1
                if scalars["train/skipped"] == 0.0:
                    self.epoch_loss_sum += scalars["train/g_total"]
                    self.epoch_loss_count += 1
                now = time.monotonic()
                seconds = max(now - tick, 1e-9)
                tick = now
                current = windows_per_iteration / seconds
                rate = current if rate == 0.0 else 0.9 * rate + 0.1 * current
                scalars["train/windows_per_s"] = rate
                if self.iteration % self.config.logging.scalar_interval == 0:
                    log.scalars(self.iteration, scalars)
                if self.iteration % self.config.logging.image_interval == 0:
                    log.images(self.iteration, self._sample_images(batch))
                log.progress(
                    {
                        "g": scalars.get("train/g_total", math.nan),
                        "d": scalars.get("train/d_total", math.nan),
                    },
                    rate,
                )
                every = self.config.validation.every_iterations
                if every and self.iteration % every == 0:
                    best_path = self._validate(log, best_path)
                if self.iteration % self.config.checkpoint.interval == 0:
                    self._save("last")
                reason = self._stop_reason(signals, stop_at_iteration, start, time_limit_s)
                if reason:
                    return reason, best_path
                if self.iteration >= self.total_iterations:
                    break
            epoch_done = self.batch_in_epoch >= self.iterations_per_epoch
            if epoch_done:
                finished_epoch = self.epoch
                self.epoch += 1
                self.batch_in_epoch = 0
                if (finished_epoch + 1) % self.config.validation.every_epochs == 0 or (
                    self.iteration >= self.total_iterations
                ):
                    best_path = self._validate(log, best_path)
                self.epoch_loss_sum = 0.0
                self.epoch_loss_count = 0
            elif self.iteration < self.total_iterations:
                raise RuntimeError(
                    f"epoch {self.epoch} gave {self.batch_in_epoch} batches, expected "
                    f"{self.iterations_per_epoch}"
                )
        if self.batch_in_epoch:
            best_path = self._validate(log, best_path)
        return "finished", best_path

    def _stop_reason(
        self,
        signals: StopSignals,
        stop_at_iteration: int | None,
        start: float,
        time_limit_s: float | None,
    ) -> str:
        reasons = []
        if signals.received is not None:
            reasons.append(signals.received.name)
        if stop_at_iteration is not None and self.iteration >= stop_at_iteration:
            reasons.append(f"stop at iteration {stop_at_iteration}")
        if time_limit_s is not None and time.monotonic() - start >= time_limit_s:
            reasons.append(f"time limit {time_limit_s:.0f} s")
        local = "; ".join(reasons)
        if self.context.any_true(bool(local)):
            return local or "another rank stopped"
        return ""

    def _validate(self, log: RunLog, best_path: Path | None) -> Path | None:
        """Score the held-out drives (rank 0), log them and keep ``best.pt`` up to date."""
        if self.validated_at == self.iteration:  # e.g. every_iterations met the run's end
            return best_path
        self.validated_at = self.iteration
        metrics: dict[str, float] = {}
        if self.context.is_main:
            self.model.eval()
            try:
                metrics = self.validator.evaluate(self.model)
            finally:
                self.model.train()
        metrics = self.context.broadcast(metrics)
        # Every rank must take the same best.pt decision (saving is collective).
        sums = self.context.gather((self.epoch_loss_sum, self.epoch_loss_count))
        count = sum(c for _, c in sums)
        if count:
            metrics["train_loss"] = sum(s for s, _ in sums) / count
        self.last_metrics = metrics
        log.scalars(self.iteration, {f"val/{k}": v for k, v in metrics.items()})
        log.flush()
        if self.context.is_main:
            summary = ", ".join(f"{k} {v:.4g}" for k, v in sorted(metrics.items()))
            LOGGER.info("validation at iteration %d: %s", self.iteration, summary or "-")
        name = self.config.validation.best_metric
        value = metrics.get(name, metrics.get("train_loss"))
        # Scores cover only the frames that succeeded: a model that failed any is never best.
        failed = sum(v for k, v in metrics.items() if k.endswith("/failed_frames"))
        if failed and self.context.is_main:
            LOGGER.warning("validation: %d frames failed (non-finite); not a best.pt", failed)
        if (
            value is not None
            and not failed
            and math.isfinite(value)
            and (self.best_value is None or value < self.best_value)
        ):
            self.best_value = value
            best_path = self._save("best") or best_path
        return best_path
