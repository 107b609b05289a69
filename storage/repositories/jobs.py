"""Training runs, their per-epoch metrics and the models they produce.

Like every repository, the functions take ``*, session``, flush and never commit: the
request or the job runner owns the transaction. Status changes that two threads may race
for (the worker claiming a queued run, a request cancelling it) are single conditional
``UPDATE``\\ s, so exactly one of them wins.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import case, func, select, update
from sqlalchemy.orm import Session

from storage.blobs import IMAGE_DTYPE, IMAGE_SHAPE
from storage.errors import NotFound
from storage.models import (
    CAMERA_LABELS,
    FINISHED_STATUSES,
    TRAINING_KINDS,
    CameraExample,
    GridExample,
    TrainedModel,
    TrainingEpoch,
    TrainingRun,
    utc_now,
)
from storage.repositories._common import check_page

EXAMPLE_TABLES: dict[str, type[GridExample] | type[CameraExample]] = {
    "features": GridExample,
    "trashcan": CameraExample,
}
"""The examples each kind of run trains on."""


def _check_kind(kind: str) -> None:
    if kind not in TRAINING_KINDS:
        raise ValueError(f"unknown training kind {kind!r}; expected one of {TRAINING_KINDS}")


def count_labelled_examples(*, session: Session, kind: str) -> int:
    """How many labelled examples a ``kind`` run would train on (one count query; the ids
    themselves are :func:`labelled_example_ids`)."""
    _check_kind(kind)
    table = EXAMPLE_TABLES[kind]
    query = select(func.count()).select_from(table).where(table.labelled_at.is_not(None))
    return int(session.scalar(query) or 0)


def labelled_example_ids(
    *, session: Session, kind: str, ids: Sequence[int] | None = None
) -> list[int]:
    """The ids of the labelled examples a ``kind`` run would train on.

    Without ``ids``: every labelled example, in id order. With ``ids``: those of them that
    are labelled, in the given order (duplicates dropped); an unknown id raises
    :class:`NotFound`.
    """
    _check_kind(kind)
    table = EXAMPLE_TABLES[kind]
    query = select(table.id, table.labelled_at)
    if ids is not None:
        query = query.where(table.id.in_(list(ids)))
    labelled = {row.id: row.labelled_at is not None for row in session.execute(query)}
    if ids is None:
        return sorted(row_id for row_id, done in labelled.items() if done)
    missing = [row_id for row_id in ids if row_id not in labelled]
    if missing:
        raise NotFound(table.__tablename__, missing[0])
    return [row_id for row_id in dict.fromkeys(ids) if labelled[row_id]]


def load_camera_dataset(
    *, session: Session, ids: Sequence[int]
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32], list[int]]:
    """Labelled camera examples ``ids`` (in that order) as training arrays.

    Returns ``images (N, 100, 100, 3) uint8`` RGB, ``labels (N, 6) float32`` in {0, 1}
    (order :data:`storage.models.CAMERA_LABELS`) and the ids. Unlabelled ones are left out;
    an unknown id raises :class:`NotFound`.
    """
    label_columns = [getattr(CameraExample, f"label_{name}") for name in CAMERA_LABELS]
    query = select(CameraExample.id, CameraExample.image, *label_columns)
    found: dict[int, Any] = {
        row.id: row for row in session.execute(query.where(CameraExample.id.in_(list(ids))))
    }
    missing = [row_id for row_id in ids if row_id not in found]
    if missing:
        raise NotFound("camera_examples", missing[0])
    ordered = [found[row_id] for row_id in ids if all(v is not None for v in found[row_id][2:])]
    images = np.empty((len(ordered), *IMAGE_SHAPE), dtype=np.uint8)
    labels = np.zeros((len(ordered), len(CAMERA_LABELS)), dtype=np.float32)
    for n, row in enumerate(ordered):
        images[n] = np.frombuffer(row.image, dtype=IMAGE_DTYPE).reshape(IMAGE_SHAPE)
        labels[n] = [float(flag) for flag in row[2:]]
    return images, labels, [row.id for row in ordered]


# ---------------------------------------------------------------- runs


def add_training_run(
    *, session: Session, kind: str, config: Mapping[str, Any], example_ids: Sequence[int]
) -> TrainingRun:
    """Store a new ``queued`` run of ``kind`` with its config and example ids."""
    _check_kind(kind)
    row = TrainingRun(
        kind=kind,
        status="queued",
        config_json=json.dumps(dict(config), sort_keys=True),
        example_ids_json=json.dumps([int(row_id) for row_id in example_ids]),
        created_at=utc_now(),
        epochs_run=0,
    )
    session.add(row)
    session.flush()
    return row


def get_training_run(*, session: Session, id: int) -> TrainingRun | None:
    """The run with this id, or None."""
    return session.get(TrainingRun, id)


def list_training_runs(
    *, session: Session, status: str | None = None, offset: int = 0, limit: int = 50
) -> tuple[list[TrainingRun], int]:
    """One page of runs, newest first, and the total (optionally of one status)."""
    check_page(offset, limit)
    query = select(TrainingRun)
    if status is not None:
        query = query.where(TrainingRun.status == status)
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(TrainingRun.id.desc()).offset(offset).limit(limit))
    return list(rows), total


def runs_with_status(*, session: Session, statuses: Sequence[str]) -> list[TrainingRun]:
    """Every run in one of ``statuses``, oldest first."""
    query = select(TrainingRun).where(TrainingRun.status.in_(list(statuses)))
    return list(session.scalars(query.order_by(TrainingRun.id)))


def claim_next_training_run(*, session: Session) -> int | None:
    """Move the oldest ``queued`` run to ``running``; its id, or None when none is queued.

    One ``UPDATE ... RETURNING``: a write as the transaction's first statement, so SQLite
    takes its write lock at once (a read followed by a write can fail with "database is
    locked" when another connection committed in between).
    """
    oldest = (
        select(func.min(TrainingRun.id)).where(TrainingRun.status == "queued").scalar_subquery()
    )
    claimed = session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == oldest, TrainingRun.status == "queued")
        .values(status="running", started_at=utc_now())
        .returning(TrainingRun.id)
        .execution_options(synchronize_session=False)
    ).scalar_one_or_none()
    session.expire_all()
    return claimed


def claim_training_run(*, session: Session, id: int) -> bool:
    """Move run ``id`` from ``queued`` to ``running``; False if it was no longer queued."""
    return _move(session, id, "queued", "running", started_at=utc_now())


def cancel_queued_run(*, session: Session, id: int) -> bool:
    """Move run ``id`` from ``queued`` to ``cancelled``; False if it was not queued (or is
    unknown). A single ``UPDATE``, so call it first in a transaction (see above)."""
    return _move(
        session, id, "queued", "cancelled", finished_at=utc_now(), error="cancelled on request"
    )


def finish_training_run(
    *,
    session: Session,
    id: int,
    status: str,
    error: str | None = None,
    stop_reason: str | None = None,
    best_val_accuracy: float | None = None,
    dataset_digest: str | None = None,
    checkpoint: bytes | None = None,
) -> TrainingRun:
    """Mark run ``id`` finished (``completed``, ``failed`` or ``cancelled``) with its outcome.

    Writes before it reads (see :func:`claim_next_training_run`); :class:`NotFound` for an
    unknown id.
    """
    if status not in FINISHED_STATUSES:
        raise ValueError(f"{status!r} is not one of the finished statuses {FINISHED_STATUSES}")
    values: dict[str, Any] = {
        "status": status,
        "finished_at": utc_now(),
        "error": error,
        "stop_reason": stop_reason,
        "best_val_accuracy": best_val_accuracy,
    }
    if dataset_digest is not None:
        values["dataset_digest"] = dataset_digest
    if checkpoint is not None:
        values["checkpoint"], values["checkpoint_nbytes"] = checkpoint, len(checkpoint)
    result = session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == id)
        .values(**values)
        .execution_options(synchronize_session=False)
    )
    if not result.rowcount:
        raise NotFound("training_runs", id)
    session.expire_all()
    row = session.get(TrainingRun, id)
    assert row is not None
    return row


def _move(session: Session, id: int, source: str, target: str, **values: Any) -> bool:
    """``UPDATE`` run ``id`` from status ``source`` to ``target``; True if it was ``source``."""
    result = session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == id, TrainingRun.status == source)
        .values(status=target, **values)
        .execution_options(synchronize_session=False)
    )
    session.expire_all()
    return bool(result.rowcount)


def add_training_epoch(
    *,
    session: Session,
    run_id: int,
    epoch: int,
    train_loss: float,
    train_total_error: float,
    train_accuracy: float,
    val_loss: float | None = None,
    val_accuracy: float | None = None,
) -> TrainingEpoch:
    """Store one epoch's measures and count it in the run's ``epochs_run``."""
    row = TrainingEpoch(
        run_id=run_id,
        epoch=int(epoch),
        train_loss=float(train_loss),
        train_total_error=float(train_total_error),
        train_accuracy=float(train_accuracy),
        val_loss=None if val_loss is None else float(val_loss),
        val_accuracy=None if val_accuracy is None else float(val_accuracy),
    )
    session.add(row)
    session.execute(
        update(TrainingRun)
        .where(TrainingRun.id == run_id)
        .values(epochs_run=int(epoch))
        .execution_options(synchronize_session=False)
    )
    session.flush()
    return row


def list_training_epochs(*, session: Session, run_id: int) -> list[TrainingEpoch]:
    """The stored epochs of run ``run_id``, in order."""
    query = select(TrainingEpoch).where(TrainingEpoch.run_id == run_id)
    return list(session.scalars(query.order_by(TrainingEpoch.epoch)))


# ---------------------------------------------------------------- models


def add_trained_model(
    *,
    session: Session,
    run_id: int,
    kind: str,
    val_accuracy: float | None,
    confusion: Sequence[Any] | None,
) -> TrainedModel:
    """Store the model a completed run produced (not promoted)."""
    _check_kind(kind)
    row = TrainedModel(
        run_id=run_id,
        kind=kind,
        created_at=utc_now(),
        promoted=False,
        val_accuracy=val_accuracy,
        confusion_json=None if confusion is None else json.dumps(list(confusion)),
    )
    session.add(row)
    session.flush()
    return row


def get_trained_model(*, session: Session, id: int) -> TrainedModel | None:
    """The model with this id, or None."""
    return session.get(TrainedModel, id)


def list_trained_models(
    *, session: Session, kind: str | None = None, offset: int = 0, limit: int = 50
) -> tuple[list[TrainedModel], int]:
    """One page of models, newest first, and the total (optionally of one kind)."""
    check_page(offset, limit)
    query = select(TrainedModel)
    if kind is not None:
        query = query.where(TrainedModel.kind == kind)
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(TrainedModel.id.desc()).offset(offset).limit(limit))
    return list(rows), total


def promote_model(*, session: Session, id: int) -> TrainedModel:
    """Make model ``id`` the promoted one of its kind (the others of that kind are demoted).

    One ``UPDATE`` first, for SQLite's sake (see :func:`claim_next_training_run`);
    :class:`NotFound` for an unknown id.
    """
    kind = select(TrainedModel.kind).where(TrainedModel.id == id).scalar_subquery()
    chosen = TrainedModel.id == id
    result = session.execute(
        update(TrainedModel)
        .where(TrainedModel.kind == kind)
        .values(
            promoted=chosen,
            promoted_at=case((chosen, utc_now()), else_=None),
        )
        .execution_options(synchronize_session=False)
    )
    if not result.rowcount:
        raise NotFound("models", id)
    session.expire_all()
    row = session.get(TrainedModel, id)
    assert row is not None
    return row


def promoted_model(*, session: Session, kind: str) -> TrainedModel | None:
    """The promoted model of ``kind``, or None."""
    query = select(TrainedModel).where(TrainedModel.kind == kind, TrainedModel.promoted)
    return session.scalars(query.order_by(TrainedModel.id.desc()).limit(1)).first()
