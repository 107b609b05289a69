"""What the teacher scene may ask of the app: training jobs and the live detector.

The scene adapter (:mod:`server.scene`) knows nothing of FastAPI or the database;
it is handed these plain callables. They run on viser's callback threads and
touch only the database and ``app.state``, never the live session.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI
from pydantic import ValidationError
from sqlalchemy.orm import Session, sessionmaker
from torch import nn

from server.jobs import (
    JobRunner,
    current_detector,
    detector_state_name,
    job_config,
    load_detector,
    queue_job,
)
from server.schemas import JobConfigIn
from storage.db import transaction
from storage.repositories import (
    get_training_run,
    promote_model,
)


@dataclass
class SceneServices:
    """Callables for :class:`server.scene.SceneAdapter`, bound to one app."""

    app: FastAPI
    sessions: sessionmaker[Session]
    runner: JobRunner

    def start_job(self, kind: str, fields: dict[str, Any]) -> int:
        """Queue a training run on all labelled examples; its id.

        Raises:
            ValueError: a bad kind or config field, or too few labelled examples.
        """
        try:
            checked = JobConfigIn.model_validate(fields).model_dump(exclude_unset=True)
        except ValidationError as error:
            first = error.errors()[0]
            field = ".".join(str(p) for p in first["loc"])
            raise ValueError(f"config.{field}: {first['msg']}") from None
        return queue_job(self.sessions, self.runner, kind, job_config(kind, checked))

    def job_status(self, run_id: int) -> dict[str, Any]:
        """Status, per-epoch curve, error and model id of a run."""
        with transaction(self.sessions) as session:
            run = get_training_run(session=session, id=run_id)
            if run is None:
                raise LookupError(f"no training run with id {run_id}")
            return {
                "status": run.status,
                "epochs": [
                    {
                        "epoch": e.epoch,
                        "train_total_error": e.train_total_error,
                        "val_accuracy": e.val_accuracy,
                    }
                    for e in run.epochs
                ],
                "error": run.error,
                "model_id": run.model.id if run.model is not None else None,
            }

    def promote(self, model_id: int) -> None:
        """Make a trained model the live detector of its kind."""
        with transaction(self.sessions) as session:
            row = promote_model(session=session, id=model_id)
            if row.run.checkpoint is None:
                raise ValueError(f"model {model_id} has no checkpoint")
            detector = load_detector(row.run.checkpoint)
            kind = row.kind
        setattr(self.app.state, detector_state_name(kind), (model_id, detector))

    def get_detector(self) -> nn.Module | None:
        """The live feature detector, or None."""
        current = current_detector(self.app, "features")
        return None if current is None else current[1]

    def get_detector_id(self) -> int | None:
        """The id of the live feature detector's model, or None."""
        current = current_detector(self.app, "features")
        return None if current is None else current[0]

    def scene_kwargs(self) -> dict[str, Any]:
        """The keyword arguments the scene adapter takes for these services."""
        return {
            "get_detector": self.get_detector,
            "get_detector_id": self.get_detector_id,
            "start_job": self.start_job,
            "job_status": self.job_status,
            "promote": self.promote,
        }
