"""The teacher's Training folder: start a job, follow its learning curve, see the live model.

The app hands in its collaborators as plain callables (see :class:`SceneAdapter`):

- ``start_job(kind, config) -> job id`` queues a training job (it only writes to the
  database; a worker trains). It runs on viser's callback thread when Start is pressed;
  a ``ValueError`` or ``LookupError`` (nothing labelled yet, a bad config) is shown in
  the panel.
- ``job_status(job id) -> dict`` with ``status``, ``epochs`` (a list of
  ``{"epoch", "train_total_error", "val_accuracy"}``), ``error`` and ``model_id``. The
  adapter's updater thread calls :meth:`TrainingPanel.poll` about once a second, which
  asks only while a job is unfinished.
- ``promote(model id)`` makes a trained model the live one (the Promote button).
- ``get_detector()`` / ``get_detector_id()`` say which feature detector is live.

Nothing here touches the live session.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import viser

log = logging.getLogger(__name__)

KINDS = ("features", "trashcan")
"""What a job trains: the sonar-grid feature detector or the camera trash-can net."""
OPTIMIZERS = ("quickprop", "adam", "rprop")
DEFAULT_EPOCHS = 200
FINISHED = frozenset({"completed", "failed", "cancelled"})
"""Job statuses that never change again (storage.models.FINISHED_STATUSES)."""

StartJob = Callable[[str, dict[str, Any]], int]
JobStatus = Callable[[int], Mapping[str, Any]]
Promote = Callable[[int], None]
GetDetector = Callable[[], Any]
GetDetectorId = Callable[[], "int | None"]


def curve_data(epochs: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The uPlot data of a learning curve: epoch, total training error, validation accuracy.

    A missing validation accuracy is NaN (uPlot leaves a gap).
    """
    rows = sorted(epochs, key=lambda e: int(e["epoch"]))
    x = np.array([float(e["epoch"]) for e in rows], dtype=np.float64)
    err = np.array([float(e.get("train_total_error", np.nan)) for e in rows], dtype=np.float64)
    acc = np.array(
        [np.nan if e.get("val_accuracy") is None else float(e["val_accuracy"]) for e in rows],
        dtype=np.float64,
    )
    return x, err, acc


class TrainingPanel:
    """Builds the Training folder once; its handles are public so tests can press them."""

    def __init__(
        self,
        server: viser.ViserServer,
        *,
        start_job: StartJob | None = None,
        job_status: JobStatus | None = None,
        promote: Promote | None = None,
        get_detector: GetDetector | None = None,
        get_detector_id: GetDetectorId | None = None,
    ) -> None:
        self._start_job = start_job
        self._job_status = job_status
        self._promote = promote
        self._get_detector = get_detector
        self._get_detector_id = get_detector_id
        self._lock = threading.Lock()  # Start runs on viser's pool, poll on the updater
        self._job_id: int | None = None
        self._job_finished = True
        self._model_id: int | None = None  # the finished job's model, for Promote
        gui = server.gui
        with gui.add_folder("Training"):
            self.current_model = gui.add_markdown(self._current_model_text())
            self.kind = gui.add_dropdown(
                "Kind", KINDS, initial_value="features", hint="What to train"
            )
            self.epochs = gui.add_number("Epochs", DEFAULT_EPOCHS, min=1, max=100_000, step=1)
            self.optimizer = gui.add_dropdown("Optimizer", OPTIMIZERS, initial_value="quickprop")
            self.start = gui.add_button(
                "Start training",
                icon=viser.Icon.PLAYER_PLAY,
                disabled=start_job is None,
                hint=(
                    "Queue a job on the labelled examples"
                    if start_job is not None
                    else "Training is not available (no database)"
                ),
            )
            self.job_text = gui.add_markdown("*No job started yet.*")
            self.curve = gui.add_uplot(
                curve_data([]),
                (
                    {"label": "epoch"},
                    {"label": "total error", "stroke": "#c0392b", "width": 2, "scale": "err"},
                    {"label": "val accuracy", "stroke": "#2980b9", "width": 2, "scale": "acc"},
                ),
                title="Learning curve",
                scales={"x": {"time": False}, "acc": {"auto": False, "range": (0.0, 1.0)}},
                axes=({}, {"scale": "err", "label": "error"}, {"scale": "acc", "side": 1}),
                aspect=1.4,
                visible=False,
            )
            self.promote = gui.add_button(
                "Promote", icon=viser.Icon.ROCKET, color="green", visible=False
            )
        self.start.on_click(lambda _: self.start_training())
        self.promote.on_click(lambda _: self.promote_model())

    # ------------------------------------------------------------------ callbacks

    @property
    def job_id(self) -> int | None:
        """The job the panel follows (the last one started here)."""
        with self._lock:
            return self._job_id

    def start_training(self) -> int | None:
        """Queue a job with the chosen kind and config (viser's callback thread)."""
        if self._start_job is None:
            self.job_text.content = "*Training is not available (no database).*"
            return None
        kind = str(self.kind.value)
        config = {"epochs": int(self.epochs.value), "optimizer": str(self.optimizer.value)}
        try:
            job_id = int(self._start_job(kind, config))
        except (ValueError, LookupError) as exc:
            self.job_text.content = f"**Not started:** {_message(exc)}"
            return None
        except Exception as exc:  # the panel stays usable
            log.exception("starting a training job failed")
            self.job_text.content = f"**Not started:** {_message(exc)}"
            return None
        with self._lock:
            self._job_id, self._job_finished, self._model_id = job_id, False, None
        self.promote.visible = False
        self.curve.data = curve_data([])
        self.curve.visible = True
        self.job_text.content = f"**Job #{job_id} queued** ({kind}, {_config_text(config)})."
        return job_id

    def promote_model(self) -> int | None:
        """Make the finished job's model the live one (viser's callback thread)."""
        with self._lock:
            model_id = self._model_id
        if model_id is None or self._promote is None:
            return None
        try:
            self._promote(model_id)
        except Exception as exc:
            log.exception("promoting model %s failed", model_id)
            self.job_text.content = f"**Model #{model_id} not promoted:** {_message(exc)}"
            return None
        self.promote.visible = False
        self.job_text.content = f"**Model #{model_id} is now the live model.**"
        self.refresh_current_model()
        return model_id

    # ------------------------------------------------------------------ polling

    def poll(self) -> None:
        """Follow the running job and the live model (the updater thread, ~1 Hz)."""
        self.refresh_current_model()
        with self._lock:
            job_id, finished = self._job_id, self._job_finished
        if job_id is None or finished or self._job_status is None:
            return
        try:
            status = self._job_status(job_id)
        except Exception as exc:
            log.exception("reading training job %s failed", job_id)
            self.job_text.content = f"**Job #{job_id}** status unavailable ({_message(exc)})"
            return
        self.show_status(job_id, status)

    def show_status(self, job_id: int, status: Mapping[str, Any]) -> None:
        """Draw a job's status and learning curve."""
        state = str(status.get("status", "unknown"))
        epochs = list(status.get("epochs") or [])
        model_id = status.get("model_id")
        model_id = None if model_id is None else int(model_id)
        with self._lock:
            if job_id != self._job_id:  # a newer job was started meanwhile
                return
            self._job_finished = state in FINISHED
            self._model_id = model_id if state == "completed" else None
        text = f"**Job #{job_id} {state}**"
        if epochs:
            last = max(epochs, key=lambda e: int(e["epoch"]))
            text += f" · epoch {int(last['epoch'])}"
            if last.get("train_total_error") is not None:
                text += f" · error {float(last['train_total_error']):.3g}"
            if last.get("val_accuracy") is not None:
                text += f" · val {float(last['val_accuracy']):.0%}"
        if state == "failed" and status.get("error"):
            text += f"\n\n{status['error']}"
        elif state == "completed" and model_id is not None:
            text += (
                f"\n\nModel #{model_id} ready — promote it via "
                f"`POST /api/models/{model_id}/promote`"
            )
        self.promote.visible = (
            state == "completed" and model_id is not None and self._promote is not None
        )
        self.job_text.content = text
        if epochs:  # last: a reader that sees the new curve sees the text too
            self.curve.data = curve_data(epochs)

    def refresh_current_model(self) -> None:
        self.current_model.content = self._current_model_text()

    def _current_model_text(self) -> str:
        if self._get_detector is None and self._get_detector_id is None:
            return "**Current model:** *not available*"
        try:
            model_id = None if self._get_detector_id is None else self._get_detector_id()
            live = model_id is not None or (
                self._get_detector is not None and self._get_detector() is not None
            )
        except Exception:
            log.exception("reading the live detector failed")
            return "**Current model:** *unknown*"
        if not live:
            return "**Current model:** none — the grid shows the oracle only"
        if model_id is None:
            return "**Current model:** a feature detector is live"
        return f"**Current model:** #{int(model_id)} (feature detector)"


def _config_text(config: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in config.items())


def _message(exc: BaseException) -> str:
    # KeyError's str() wraps its message in quotes.
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    return str(exc) or type(exc).__name__
