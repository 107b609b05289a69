"""A training loop you can read in one sitting, with callbacks, cancellation and checkpoints.

Usage::

    config = TrainConfig(model="shared_quadrant", optimizer="quickprop")
    trainer = Trainer(config, quadrants, labels, val_inputs=vq, val_targets=vl,
                      on_epoch_end=[report], cancel=stop_event)
    result = trainer.run()          # result.status is a TrainStatus
    trainer.save_checkpoint(path)

Reproducibility: one :class:`torch.Generator`, seeded from ``config.seed``, makes every draw
(weight initialisation, validation split, mini-batch order); the library never touches the
global torch seed or thread count. A checkpoint holds the weights, the optimizer state, the
config, the epoch, the best validation score, the generator state and the dataset's digest, so
training resumed from it continues exactly as if it had not stopped.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from core.learn.networks import MODELS, build_model
from core.learn.quickprop import Quickprop
from core.learn.tasks import MODEL_TASKS, TASKS, Evaluation, Task, evaluate_batched

CHECKPOINT_FORMAT: int = 1
"""Version of the checkpoint dictionary written by :meth:`Trainer.save_checkpoint`."""

OPTIMIZERS: tuple[str, ...] = ("quickprop", "adam", "rprop")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run. Saved, as a dict, with every checkpoint."""

    model: str = "shared_quadrant"  # shared_quadrant | whole_grid | trashcan | single_output
    optimizer: str = "quickprop"  # quickprop (the paper's) | adam | rprop
    lr: float = 0.05  # quickprop epsilon / adam lr / rprop initial step size
    epochs: int = 300  # at most this many passes over the training set
    hidden: int = 32  # hidden units (the trash-can nets are usually given 16)
    patience: int = 30  # stop after this many epochs without a better score; 0 = never
    seed: int = 0  # seeds the one generator behind init, validation split and shuffling
    batch_size: int | None = None  # None = full batch (Quickprop needs full batch)
    weight_decay: float = 0.0  # L2 coefficient, applied by the optimizer
    val_fraction: float = 0.0  # held out from the inputs when no validation set is given
    target_total_error: float | None = None  # stop once train total error is below (paper: 1)
    quickprop_mu: float = 1.75  # Quickprop's maximum growth factor
    restore_best: bool = True  # at the end of run(), load the weights of the best epoch

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"unknown model {self.model!r}; choose one of {sorted(MODELS)}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"unknown optimizer {self.optimizer!r}; choose one of {OPTIMIZERS}")
        if self.optimizer == "rprop" and self.weight_decay:
            raise ValueError("torch's Rprop has no weight decay; use quickprop or adam")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")

    @property
    def task(self) -> str:
        """``"features"`` or ``"trashcan"``, decided by the model."""
        return MODEL_TASKS[self.model]

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (what a checkpoint stores)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, fields: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``."""
        return cls(**fields)


class TrainStatus(StrEnum):
    """How :meth:`Trainer.run` ended."""

    COMPLETED = "completed"  # ran config.epochs epochs
    EARLY_STOPPED = "early_stopped"  # no better score for config.patience epochs
    TARGET_REACHED = "target_reached"  # train total error fell below config.target_total_error
    CANCELLED = "cancelled"  # the cancel check said stop (checked before every epoch)


@dataclass(frozen=True)
class EpochMetrics:
    """What one epoch did. Train figures come from the forward passes of the epoch itself
    (full batch: the weights at the start of the epoch); validation ones from after its step.

    train_loss: mean loss; train_total_error: sum of squared output errors over all outputs
    and patterns (the paper's measure); accuracies are fractions in [0, 1] (see
    :mod:`core.learn.tasks`); val_* are None without a validation set.
    """

    epoch: int
    train_loss: float
    train_total_error: float
    train_accuracy: float
    val_loss: float | None = None
    val_accuracy: float | None = None
    val_output_accuracy: tuple[float, ...] | None = None


@dataclass(frozen=True)
class TrainResult:
    """The outcome of :meth:`Trainer.run`: ``epoch`` is the last completed epoch."""

    status: TrainStatus
    epoch: int
    best_epoch: int
    best_score: tuple[float, float] | None
    history: tuple[EpochMetrics, ...]


CancelCheck = threading.Event | Callable[[], bool]
EpochCallback = Callable[[EpochMetrics], None]


def dataset_digest(
    inputs: Tensor | np.ndarray,
    targets: Tensor | np.ndarray,
    *,
    val_inputs: Tensor | np.ndarray | None = None,
    val_targets: Tensor | np.ndarray | None = None,
) -> str:
    """sha256 (hex) of the dtypes, shapes and bytes of the inputs and targets (and, when
    given, of a separate validation set): the identity of a training set."""
    digest = hashlib.sha256()
    for array in (inputs, targets, val_inputs, val_targets):
        if array is None:
            continue
        values = array.detach().cpu().numpy() if isinstance(array, Tensor) else array
        values = np.ascontiguousarray(values)
        digest.update(f"{values.dtype.str}{values.shape};".encode())
        digest.update(values.tobytes())
    return digest.hexdigest()


def make_optimizer(config: TrainConfig, params: Sequence[nn.Parameter]) -> torch.optim.Optimizer:
    """The optimizer named by ``config.optimizer`` with its lr and weight decay."""
    if config.optimizer == "quickprop":
        return Quickprop(
            params, lr=config.lr, mu=config.quickprop_mu, weight_decay=config.weight_decay
        )
    if config.optimizer == "adam":
        return torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    return torch.optim.Rprop(params, lr=config.lr)  # no decay: TrainConfig refuses it


class Trainer:
    """Trains one model on one dataset.

    Args:
        config: the run's settings.
        inputs: (N, ...) float32 model inputs: (N, 4, 16, 32) quadrant log-odds for
            ``shared_quadrant``, (N, 32, 32) grids for ``whole_grid``, (N, 400) pixels for
            the trash-can nets.
        targets: (N, 4) int64 feature indices (features) or (N, 6) {0,1} float (trash can).
        val_inputs, val_targets: an explicit validation set; otherwise ``config.val_fraction``
            of the inputs is held out (drawn with the run's generator).
        model: a model to train; by default :func:`build_model` of the config (pass one of
            the config's model class, or :func:`model_from_checkpoint` cannot rebuild it).
        on_epoch_end: called with each epoch's :class:`EpochMetrics`, in order.
        cancel: a ``threading.Event`` or a callable; when set / true before an epoch, ``run``
            stops and returns ``TrainStatus.CANCELLED``.
    """

    def __init__(
        self,
        config: TrainConfig,
        inputs: Tensor | np.ndarray,
        targets: Tensor | np.ndarray,
        *,
        val_inputs: Tensor | np.ndarray | None = None,
        val_targets: Tensor | np.ndarray | None = None,
        model: nn.Module | None = None,
        on_epoch_end: Sequence[EpochCallback] = (),
        cancel: CancelCheck | None = None,
    ) -> None:
        inputs, targets = torch.as_tensor(inputs), torch.as_tensor(targets)
        if val_inputs is not None and val_targets is not None:
            val_inputs, val_targets = torch.as_tensor(val_inputs), torch.as_tensor(val_targets)
        self.config = config
        self.task: Task = TASKS[config.task]
        self.generator = torch.Generator().manual_seed(config.seed)
        self.model = (
            model if model is not None else build_model(config.model, config.hidden, self.generator)
        )
        self.dataset_digest = dataset_digest(
            inputs, targets, val_inputs=val_inputs, val_targets=val_targets
        )
        if val_inputs is None and config.val_fraction > 0.0:
            order = torch.randperm(len(inputs), generator=self.generator)
            n_val = max(1, round(config.val_fraction * len(inputs)))
            val_inputs, val_targets = inputs[order[:n_val]], targets[order[:n_val]]
            inputs, targets = inputs[order[n_val:]], targets[order[n_val:]]
        self.inputs, self.targets = inputs, targets
        self.val_inputs, self.val_targets = val_inputs, val_targets
        self.optimizer = make_optimizer(config, list(self.model.parameters()))
        self.callbacks = list(on_epoch_end)
        self.cancel = cancel
        self.epoch = 0  # epochs completed
        self.best_epoch = 0
        self.best_score: tuple[float, float] | None = None
        self.best_state: dict[str, Tensor] | None = None
        self.history: list[EpochMetrics] = []

    def run(self) -> TrainResult:
        """Train until ``config.epochs``, early stopping, the target error, or cancellation."""
        config, status = self.config, TrainStatus.COMPLETED
        while self.epoch < config.epochs:
            if self._cancelled():
                status = TrainStatus.CANCELLED
                break
            self.epoch += 1
            train = self._train_epoch()
            val = self._validate()
            metrics = EpochMetrics(
                epoch=self.epoch,
                train_loss=train.loss,
                train_total_error=train.total_error,
                train_accuracy=train.accuracy,
                val_loss=val.loss if val else None,
                val_accuracy=val.accuracy if val else None,
                val_output_accuracy=val.output_accuracy if val else None,
            )
            self.history.append(metrics)
            self._track_best(val if val is not None else train)
            for callback in self.callbacks:
                callback(metrics)
            target = config.target_total_error
            if target is not None and train.total_error < target:
                status = TrainStatus.TARGET_REACHED
                break
            if config.patience and self.epoch - self.best_epoch >= config.patience:
                status = TrainStatus.EARLY_STOPPED
                break
        if config.restore_best and self.best_state is not None:
            self.model.load_state_dict(self.best_state)
        return TrainResult(
            status=status,
            epoch=self.epoch,
            best_epoch=self.best_epoch,
            best_score=self.best_score,
            history=tuple(self.history),
        )

    def _cancelled(self) -> bool:
        if self.cancel is None:
            return False
        if isinstance(self.cancel, threading.Event):
            return self.cancel.is_set()
        return bool(self.cancel())

    def _train_epoch(self) -> Evaluation:
        """One pass over the training set; returns the measures of its forward passes."""
        self.model.train()
        n = len(self.inputs)
        batch = self.config.batch_size or n
        order = torch.randperm(n, generator=self.generator) if batch < n else None
        loss_sum = error_sum = correct_sum = 0.0
        for start in range(0, n, batch):
            index = order[start : start + batch] if order is not None else slice(None)
            inputs, targets = self.inputs[index], self.targets[index]
            logits = self.model(inputs)
            loss = self.task.loss(logits, targets)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            with torch.no_grad():
                measures = self.task.evaluate(logits.detach(), targets)
            size = len(inputs)
            loss_sum += measures.loss * size
            error_sum += measures.total_error
            correct_sum += measures.accuracy * size
        return Evaluation(loss=loss_sum / n, total_error=error_sum, accuracy=correct_sum / n)

    def _validate(self) -> Evaluation | None:
        if self.val_inputs is None or self.val_targets is None:
            return None
        return evaluate_batched(self.task, self.model, self.val_inputs, self.val_targets)

    def _track_best(self, measures: Evaluation) -> None:
        """Best = highest accuracy, ties broken by lower loss (validation set if any)."""
        score = (measures.accuracy, -measures.loss)
        if self.best_score is None or score > self.best_score:
            self.best_score, self.best_epoch = score, self.epoch
            self.best_state = copy.deepcopy(self.model.state_dict())

    def save_checkpoint(self, path: str | os.PathLike[str]) -> None:
        """Write the run's full state to ``path`` (atomically: a temporary file, renamed)."""
        checkpoint = {
            "format": CHECKPOINT_FORMAT,
            "config": self.config.to_dict(),
            "model_state": self.model.state_dict(),
            "best_model_state": self.best_state,
            "optimizer_state": self.optimizer.state_dict(),
            "epoch": self.epoch,
            "best_epoch": self.best_epoch,
            "best_score": list(self.best_score) if self.best_score is not None else None,
            "generator_state": self.generator.get_state(),
            "dataset_digest": self.dataset_digest,
        }
        path = Path(path)
        temporary = path.with_name(path.name + ".tmp")
        torch.save(checkpoint, temporary)
        os.replace(temporary, path)

    def load_checkpoint(self, path: str | os.PathLike[str], *, check_dataset: bool = True) -> None:
        """Restore the state saved by :meth:`save_checkpoint`, to resume with :meth:`run`.

        Raises:
            ValueError: the checkpoint's config differs from this trainer's, or (with
                ``check_dataset``) it was trained on a different dataset.
        """
        checkpoint = read_checkpoint(path)
        if checkpoint["config"] != self.config.to_dict():
            raise ValueError("checkpoint config differs from this trainer's config")
        if check_dataset and checkpoint["dataset_digest"] != self.dataset_digest:
            raise ValueError("checkpoint was trained on a different dataset")
        self.model.load_state_dict(checkpoint["model_state"])
        self.optimizer.load_state_dict(checkpoint["optimizer_state"])
        self.epoch = checkpoint["epoch"]
        self.best_epoch = checkpoint["best_epoch"]
        best = checkpoint["best_score"]
        self.best_score = (float(best[0]), float(best[1])) if best is not None else None
        self.best_state = checkpoint["best_model_state"]
        self.generator.set_state(checkpoint["generator_state"])
        self.history = []


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint dictionary (tensors and plain values only: ``weights_only``)."""
    checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    if checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"unsupported checkpoint format {checkpoint.get('format')!r}")
    return checkpoint


def model_from_checkpoint(path: str | os.PathLike[str], *, best: bool = True) -> nn.Module:
    """Rebuild the trained model (the best epoch's weights if saved and ``best``), in eval mode."""
    checkpoint = read_checkpoint(path)
    config = TrainConfig.from_dict(checkpoint["config"])
    model = build_model(config.model, config.hidden)
    state = checkpoint["best_model_state"] if best else None
    model.load_state_dict(state if state is not None else checkpoint["model_state"])
    return model.eval()
