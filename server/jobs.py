"""Training jobs: one worker thread that trains queued runs beside the live robot.

The database is the queue: :meth:`JobRunner.submit` only wakes the worker, which claims the
oldest ``queued`` run with a conditional update (a request may cancel it first) and trains
it with one torch thread, so the simulation thread keeps its pace. Every epoch's measures
are committed in their own short transaction and pushed to the run's subscribers (the SSE
route); at the end the checkpoint bytes, the validation confusion matrix and, for a
completed run, a model row are stored. A run that raises is marked ``failed`` with its
error and the worker goes on with the next one.

Event payloads (JSON objects): ``{"type": "epoch", "run_id", "epoch", "train_loss",
"train_total_error", "train_accuracy", "val_loss", "val_accuracy"}`` and ``{"type":
"status", "run_id", "status", "error", "epochs_run", "best_val_accuracy", "model_id"}``.
"""

from __future__ import annotations

import asyncio
import io
import logging
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import torch
from fastapi import Depends, FastAPI, Request
from sqlalchemy.orm import Session, sessionmaker
from torch import Tensor, nn

from core.labels import FEATURES
from core.learn import (
    EpochMetrics,
    TrainConfig,
    Trainer,
    TrainStatus,
    model_from_checkpoint,
    predict_features,
    predict_trashcan,
    quadrants_from_grid,
)
from core.learn.hsi import camera_to_input
from core.learn.networks import TRASHCAN_INPUTS
from core.learn.tasks import MODEL_TASKS
from storage.db import transaction
from storage.models import CAMERA_LABELS, FINISHED_STATUSES, TrainingRun
from storage.repositories import (
    add_trained_model,
    add_training_epoch,
    add_training_run,
    claim_next_training_run,
    finish_training_run,
    get_training_run,
    labelled_example_ids,
    load_camera_dataset,
    load_grid_dataset,
    promoted_model,
    runs_with_status,
)

log = logging.getLogger(__name__)

KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "features": {"model": "shared_quadrant", "val_fraction": 0.2},
    "trashcan": {"model": "trashcan", "hidden": 16, "val_fraction": 0.2},
}
"""TrainConfig fields a job of each kind gets unless its request sets them."""

MIN_EXAMPLES = 2
"""A run needs at least one training and one validation example."""
HOW_TO_LABEL: dict[str, str] = {
    "features": "label some first (the scene's 'Label this grid' folder, or "
    "`pavlov collect --n 200 --labeller oracle`)",
    "trashcan": "collect some first with `pavlov collect --kind camera --n 200 --labeller "
    "oracle` (the scene labels sonar grids only)",
}
"""What a refused job says to do, by kind: where its labelled examples come from."""

IDLE_POLL_S = 2.0
"""How often an idle worker looks for queued runs it was not told about."""

INTERRUPTED_ERROR = "the server stopped while the run was training"
"""The error of a run found ``running`` at start-up (the process died mid-run)."""

EPOCH_COMMIT_S = 0.1
"""The longest a finished epoch waits to be stored."""

Event = dict[str, Any]


def job_config(kind: str, fields: dict[str, Any]) -> TrainConfig:
    """The TrainConfig of a ``kind`` job: ``fields`` over :data:`KIND_DEFAULTS`.

    Raises ``ValueError`` naming the bad field (``config.model: ...``) or TrainConfig's own
    complaint.
    """
    if kind not in KIND_DEFAULTS:
        raise ValueError(f"kind: unknown job kind {kind!r}; expected one of {list(KIND_DEFAULTS)}")
    config = TrainConfig.from_dict({**KIND_DEFAULTS[kind], **fields})
    if MODEL_TASKS[config.model] != kind:
        allowed = [name for name, task in MODEL_TASKS.items() if task == kind]
        raise ValueError(
            f"config.model: {config.model!r} is not a {kind} model; choose one of {allowed}"
        )
    return config


# ---------------------------------------------------------------- detectors


def load_detector(checkpoint: bytes) -> nn.Module:
    """The trained net (best epoch's weights, eval mode) from a stored checkpoint."""
    return model_from_checkpoint(io.BytesIO(checkpoint))  # type: ignore[arg-type]  # torch.load reads files too


def detector_state_name(kind: str) -> str:
    """The ``app.state`` attribute holding the live ``(model_id, net)`` of ``kind``."""
    return "live_detector" if kind == "features" else "live_trashcan_detector"


def current_detector(app: FastAPI, kind: str = "features") -> tuple[int, nn.Module] | None:
    """The promoted ``(model id, net)`` of ``kind`` the server runs now, or None."""
    return getattr(app.state, detector_state_name(kind), None)


def restore_promoted_detectors(app: FastAPI, sessions: sessionmaker[Session]) -> None:
    """Load the promoted model of each kind from the database into ``app.state``."""
    for kind in KIND_DEFAULTS:
        setattr(app.state, detector_state_name(kind), None)
        with transaction(sessions) as session:
            row = promoted_model(session=session, kind=kind)
            blob = row.run.checkpoint if row is not None else None
            model_id = row.id if row is not None else None
        if model_id is None or blob is None:
            continue
        try:
            setattr(app.state, detector_state_name(kind), (model_id, load_detector(blob)))
        except Exception:  # a broken checkpoint must not keep the server from starting
            log.exception("could not load promoted %s model %d", kind, model_id)


# ---------------------------------------------------------------- training one run


@dataclass(frozen=True)
class Split:
    """Model inputs and targets, cut into a training and a (possibly empty) validation part."""

    train_inputs: Tensor
    train_targets: Tensor
    val_inputs: Tensor | None
    val_targets: Tensor | None


def load_examples(
    session: Session, kind: str, model: str, ids: Sequence[int]
) -> tuple[Tensor, Tensor]:
    """Model inputs and targets of the stored examples ``ids``.

    features: ``(N, 4, 16, 32)`` quadrants (``shared_quadrant``) or ``(N, 32, 32)`` grids,
    and ``(N, 4) int64`` labels; trashcan: ``(N, 400) float32`` thresholded pixels and
    ``(N, 6) float32`` labels.
    """
    if kind == "features":
        grids, labels, _ = load_grid_dataset(session=session, ids=list(ids))
        inputs = torch.from_numpy(grids)
        inputs = quadrants_from_grid(inputs) if model == "shared_quadrant" else inputs
        return inputs, torch.from_numpy(labels)
    images, camera_labels, _ = load_camera_dataset(session=session, ids=list(ids))
    pixels = np.zeros((len(images), TRASHCAN_INPUTS), dtype=np.float32)
    for n, image in enumerate(images):
        pixels[n] = camera_to_input(image)
    return torch.from_numpy(pixels), torch.from_numpy(camera_labels)


def split_examples(inputs: Tensor, targets: Tensor, val_fraction: float, seed: int) -> Split:
    """Hold out ``round(val_fraction * N)`` (at least one when the fraction is > 0) examples,
    drawn with ``seed``."""
    n = len(inputs)
    if n < MIN_EXAMPLES:
        raise ValueError(f"a run needs at least {MIN_EXAMPLES} labelled examples, got {n}")
    if val_fraction <= 0.0:
        return Split(inputs, targets, None, None)
    order = torch.randperm(n, generator=torch.Generator().manual_seed(seed))
    n_val = min(n - 1, max(1, round(val_fraction * n)))
    val, train = order[:n_val], order[n_val:]
    return Split(inputs[train], targets[train], inputs[val], targets[val])


def confusion_matrix(kind: str, model: nn.Module, inputs: Tensor, targets: Tensor) -> list[Any]:
    """features: 4 x 4 counts ``[percept][true]``; trashcan: six 2 x 2 ``[predicted][true]``."""
    if kind == "features":
        predicted, _ = predict_features(model, inputs)
        counts = np.zeros((len(FEATURES), len(FEATURES)), dtype=np.int64)
        np.add.at(counts, (predicted.ravel(), targets.numpy().ravel()), 1)
        return counts.tolist()
    on, _ = predict_trashcan(model, inputs)
    truth = targets.numpy() > 0.5
    matrices = []
    for k in range(len(CAMERA_LABELS)):
        counts = np.zeros((2, 2), dtype=np.int64)
        np.add.at(counts, (on[:, k].astype(np.int64), truth[:, k].astype(np.int64)), 1)
        matrices.append(counts.tolist())
    return matrices


def checkpoint_bytes(trainer: Trainer) -> bytes:
    """The bytes :meth:`Trainer.save_checkpoint` writes."""
    with tempfile.TemporaryDirectory(prefix="pavlov-job-") as folder:
        path = Path(folder) / "checkpoint.pt"
        trainer.save_checkpoint(path)
        return path.read_bytes()


def epoch_event(run_id: int, metrics: EpochMetrics) -> Event:
    """The ``epoch`` event of one epoch's measures."""
    return {
        "type": "epoch",
        "run_id": run_id,
        "epoch": metrics.epoch,
        "train_loss": metrics.train_loss,
        "train_total_error": metrics.train_total_error,
        "train_accuracy": metrics.train_accuracy,
        "val_loss": metrics.val_loss,
        "val_accuracy": metrics.val_accuracy,
    }


def status_event(run: TrainingRun) -> Event:
    """The ``status`` event of a run as stored."""
    return {
        "type": "status",
        "run_id": run.id,
        "status": run.status,
        "error": run.error,
        "epochs_run": run.epochs_run,
        "best_val_accuracy": run.best_val_accuracy,
        "model_id": run.model.id if run.model is not None else None,
    }


# ---------------------------------------------------------------- the runner


class EpochRecorder:
    """The trainer's ``on_epoch_end``: pushes each epoch's event at once and stores the
    epochs in short transactions, at most one per :data:`EPOCH_COMMIT_S` (tiny nets run
    hundreds of epochs a second; a commit each would crowd SQLite's one writer)."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        run_id: int,
        publish: Callable[[int, Event], None],
        stored: Callable[[int, int], None],
    ) -> None:
        self._sessions, self._run_id = sessions, run_id
        self._publish, self._stored = publish, stored
        self._pending: list[EpochMetrics] = []
        self._last_commit = time.monotonic()

    def __call__(self, metrics: EpochMetrics) -> None:
        self._pending.append(metrics)
        if time.monotonic() - self._last_commit >= EPOCH_COMMIT_S:
            self.flush()
        self._publish(self._run_id, epoch_event(self._run_id, metrics))

    def flush(self) -> None:
        """Store the epochs not stored yet."""
        if not self._pending:
            return
        with transaction(self._sessions) as session:
            for metrics in self._pending:
                add_training_epoch(
                    session=session, run_id=self._run_id, epoch=metrics.epoch,
                    train_loss=metrics.train_loss, train_total_error=metrics.train_total_error,
                    train_accuracy=metrics.train_accuracy, val_loss=metrics.val_loss,
                    val_accuracy=metrics.val_accuracy,
                )  # fmt: skip
        self._stored(self._run_id, self._pending[-1].epoch)
        self._pending.clear()
        self._last_commit = time.monotonic()


class JobRunner:
    """One worker thread training queued runs, one at a time, with one torch thread."""

    def __init__(self, sessions: sessionmaker[Session]) -> None:
        self._sessions = sessions
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._cancels: dict[int, threading.Event] = {}
        self._subscribers: dict[
            int, list[tuple[asyncio.AbstractEventLoop, asyncio.Queue[Event]]]
        ] = {}
        self._unstored: dict[int, list[Event]] = {}
        self._thread: threading.Thread | None = None

    # -- lifecycle

    def start(self) -> None:
        """Fail runs a previous process left ``running``; start the worker."""
        with transaction(self._sessions) as session:
            for run in runs_with_status(session=session, statuses=["running"]):
                finish_training_run(
                    session=session, id=run.id, status="failed", error=INTERRUPTED_ERROR
                )
        self._stopping.clear()
        self._thread = threading.Thread(target=self._work, name="pavlov-jobs", daemon=True)
        self._thread.start()
        self._wake.set()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Cancel the running run (it ends ``cancelled``) and join the worker; queued runs
        stay queued for the next start."""
        self._stopping.set()
        with self._lock:
            for event in self._cancels.values():
                event.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.warning("the job worker did not stop within %.1f s", timeout_s)
            self._thread = None

    @property
    def running(self) -> bool:
        """Whether the worker thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    # -- requests

    def submit(self, run_id: int) -> None:
        """Tell the worker that run ``run_id`` was queued (and committed)."""
        self._wake.set()

    def cancel(self, run_id: int) -> None:
        """Ask run ``run_id`` to stop before its next epoch."""
        self._cancel_event(run_id).set()

    def subscribe(self, run_id: int) -> tuple[asyncio.Queue[Event], list[Event]]:
        """A queue, fed on the calling event loop, of the events of run ``run_id`` from now
        on, and the epoch events published before but perhaps not stored yet. Together with
        the stored epochs, read after this call, nothing is missed."""
        events: asyncio.Queue[Event] = asyncio.Queue()
        with self._lock:
            self._subscribers.setdefault(run_id, []).append((asyncio.get_running_loop(), events))
            return events, list(self._unstored.get(run_id, []))

    def unsubscribe(self, run_id: int, events: asyncio.Queue[Event]) -> None:
        """Stop feeding ``events``."""
        with self._lock:
            kept = [item for item in self._subscribers.get(run_id, []) if item[1] is not events]
            if kept:
                self._subscribers[run_id] = kept
            else:
                self._subscribers.pop(run_id, None)

    def _publish(self, run_id: int, event: Event) -> None:
        """Push ``event`` to the run's subscribers (and remember it while it is unstored)."""
        closed = []
        with self._lock:
            if event["type"] == "epoch":
                self._unstored.setdefault(run_id, []).append(event)
            for loop, events in self._subscribers.get(run_id, []):
                try:
                    loop.call_soon_threadsafe(events.put_nowait, event)
                except RuntimeError:  # that loop is closed: its client is gone
                    closed.append(events)
        for events in closed:
            self.unsubscribe(run_id, events)

    def _stored(self, run_id: int, epoch: int) -> None:
        """Epochs up to ``epoch`` of the run are committed: forget their events."""
        with self._lock:
            kept = [e for e in self._unstored.get(run_id, []) if e["epoch"] > epoch]
            if kept:
                self._unstored[run_id] = kept
            else:
                self._unstored.pop(run_id, None)

    def _cancel_event(self, run_id: int) -> threading.Event:
        with self._lock:
            return self._cancels.setdefault(run_id, threading.Event())

    # -- the worker

    def _work(self) -> None:
        torch.set_num_threads(1)  # leave the other cores to the simulation and the server
        while not self._stopping.is_set():
            run_id = self._claim_next()
            if run_id is None:
                self._wake.wait(IDLE_POLL_S)
                self._wake.clear()
                continue
            try:
                self._train(run_id)
            except Exception as error:
                log.exception("training run %d failed", run_id)
                self._fail(run_id, error)
            finally:
                with self._lock:
                    self._cancels.pop(run_id, None)
                    self._unstored.pop(run_id, None)

    def _claim_next(self) -> int | None:
        """Move the oldest queued run to ``running``; its id, or None when none is queued."""
        try:
            with transaction(self._sessions) as session:
                return claim_next_training_run(session=session)
        except Exception:
            log.exception("could not look for queued training runs")
            return None

    def _train(self, run_id: int) -> None:
        """Train the claimed run ``run_id`` and store its outcome (raises on any failure)."""
        cancel = self._cancel_event(run_id)
        if self._stopping.is_set():
            cancel.set()
        with transaction(self._sessions) as session:
            run = get_training_run(session=session, id=run_id)
            assert run is not None, f"claimed run {run_id} vanished"
            kind, config = run.kind, job_config(run.kind, run.config)
            inputs, targets = load_examples(session, kind, config.model, run.example_ids)
            self._publish(run_id, status_event(run))
        split = split_examples(inputs, targets, config.val_fraction, config.seed)
        recorder = EpochRecorder(self._sessions, run_id, self._publish, self._stored)
        trainer = Trainer(
            config, split.train_inputs, split.train_targets,
            val_inputs=split.val_inputs, val_targets=split.val_targets,
            on_epoch_end=[recorder], cancel=cancel,
        )  # fmt: skip
        try:
            result = trainer.run()
        finally:
            recorder.flush()  # keep the epochs of a run that raised, too
        validated = split.val_inputs is not None and split.val_targets is not None
        if split.val_inputs is not None and split.val_targets is not None:
            confusion = confusion_matrix(kind, trainer.model, split.val_inputs, split.val_targets)
        else:  # no validation split asked for: the training set is all there is
            confusion = confusion_matrix(
                kind, trainer.model, split.train_inputs, split.train_targets
            )
        best_val = result.best_score[0] if result.best_score and validated else None
        status = "cancelled" if result.status == TrainStatus.CANCELLED else "completed"
        with transaction(self._sessions) as session:
            run = finish_training_run(
                session=session, id=run_id, status=status, stop_reason=str(result.status),
                error=self._cancel_reason() if status == "cancelled" else None,
                best_val_accuracy=best_val, dataset_digest=trainer.dataset_digest,
                checkpoint=checkpoint_bytes(trainer),
            )  # fmt: skip
            if status == "completed":
                add_trained_model(session=session, run_id=run_id, kind=kind,
                                  val_accuracy=best_val, confusion=confusion)  # fmt: skip
                session.refresh(run)
            event = status_event(run)
        self._publish(run_id, event)

    def _cancel_reason(self) -> str:
        return "the server shut down" if self._stopping.is_set() else "cancelled on request"

    def _fail(self, run_id: int, error: Exception) -> None:
        message = f"{type(error).__name__}: {error}"
        try:
            with transaction(self._sessions) as session:
                run = finish_training_run(session=session, id=run_id, status="failed",
                                          error=message)  # fmt: skip
                event = status_event(run)
        except Exception:
            log.exception("could not mark training run %d failed", run_id)
            event = {"type": "status", "run_id": run_id, "status": "failed", "error": message,
                     "epochs_run": None, "best_val_accuracy": None, "model_id": None}  # fmt: skip
        self._publish(run_id, event)


class TooFewExamples(ValueError):
    """A job was asked for with fewer than :data:`MIN_EXAMPLES` labelled examples."""


def queue_job(
    sessions: sessionmaker[Session],
    runner: JobRunner,
    kind: str,
    config: TrainConfig,
    example_ids: Sequence[int] | None = None,
    summarize: Callable[[TrainingRun], Any] = lambda run: run.id,
) -> Any:
    """Store a queued run on the labelled examples (all when ``example_ids`` is None) and hand
    it to the runner; returns ``summarize(run)``, made inside the storing transaction.

    Raises:
        NotFound: an id in ``example_ids`` names no example.
        TooFewExamples: fewer than :data:`MIN_EXAMPLES` labelled examples.
    """
    # Two transactions, the reading one first: on SQLite a transaction that reads and then
    # writes fails with "database is locked" if the worker commits an epoch in between.
    with transaction(sessions) as session:
        ids = labelled_example_ids(session=session, kind=kind, ids=example_ids)
    if len(ids) < MIN_EXAMPLES:
        examples = "grid" if kind == "features" else "camera"
        raise TooFewExamples(
            f"a {kind} job needs at least {MIN_EXAMPLES} labelled {examples} examples, "
            f"{'found' if example_ids is None else 'was given'} {len(ids)}; {HOW_TO_LABEL[kind]}"
        )
    with transaction(sessions) as session:
        run = add_training_run(session=session, kind=kind, config=config.to_dict(),
                               example_ids=ids)  # fmt: skip
        run_id, summary = run.id, summarize(run)
    runner.submit(run_id)  # committed: the worker will see the row
    return summary


def is_finished(status: str) -> bool:
    """Whether a run in ``status`` will never change again."""
    return status in FINISHED_STATUSES


async def get_job_runner(request: Request) -> JobRunner:
    """The app's job runner (started by the lifespan)."""
    return request.app.state.jobs


JobRunnerDep = Annotated[JobRunner, Depends(get_job_runner)]
