"""``/api/jobs``: training runs -- start, list, show, follow live (server-sent events), cancel.

A run is trained by the app's :class:`server.jobs.JobRunner`; the database row is the
truth, the event stream a live view of it. Route order: ``/examples`` (what each kind of
run would train on) is declared before ``/{id}``; ``/{id}/events`` and ``/{id}/cancel`` are
distinct paths.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, status
from fastapi.responses import StreamingResponse
from pydantic import ValidationError
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from server.deps import Offset, RowId, SessionDep
from server.jobs import (
    HOW_TO_LABEL,
    MIN_EXAMPLES,
    JobRunnerDep,
    TooFewExamples,
    is_finished,
    job_config,
    queue_job,
    status_event,
)
from server.schemas import EpochOut, JobCreate, JobDetailOut, JobOut, JobPage, TrainableOut
from storage.db import transaction
from storage.errors import NotFound
from storage.models import TrainingRun
from storage.repositories import (
    MAX_PAGE,
    cancel_queued_run,
    count_labelled_examples,
    get_training_run,
    list_training_epochs,
    list_training_runs,
)

router = APIRouter(prefix="/api/jobs", tags=["jobs"])

EVENT_POLL_S = 1.0
"""How long the event stream waits for a pushed event before it re-reads the run."""

KEEPALIVE = ": keep-alive\n\n"


@router.post("", response_model=JobOut, status_code=status.HTTP_202_ACCEPTED)
def create_job(body: JobCreate, request: Request, runner: JobRunnerDep) -> JobOut:
    """Queue a training run on the labelled examples (all of them when ``example_ids`` is null)."""
    fields = body.config.model_dump(exclude_unset=True) if body.config is not None else {}
    try:
        config = job_config(body.kind, fields)
    except (TypeError, ValueError, ValidationError) as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, _config_message(error)) from None
    sessions: sessionmaker[Session] = request.app.state.sessions
    try:
        return queue_job(sessions, runner, body.kind, config, body.example_ids, job_summary)
    except NotFound as error:
        what = error.table.removesuffix("s").replace("_", " ")
        detail = f"example_ids: no {what} with id {error.row_id}"
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail) from None
    except TooFewExamples as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None


@router.get("/examples", response_model=list[TrainableOut])
def trainable_examples(session: SessionDep) -> list[TrainableOut]:
    """Per kind of run, how many labelled examples it would train on, how many it needs, and
    where they come from (declared before ``/{job_id}``)."""
    return [TrainableOut(kind=kind, labelled=count_labelled_examples(session=session, kind=kind),
                         needed=MIN_EXAMPLES, how_to_label=how)
            for kind, how in HOW_TO_LABEL.items()]  # fmt: skip


@router.get("", response_model=JobPage)
def list_jobs(
    session: SessionDep,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
) -> JobPage:
    """One page of training runs, newest first."""
    rows, total = list_training_runs(session=session, offset=offset, limit=limit)
    return JobPage(items=[job_summary(row) for row in rows], total=total, offset=offset,
                   limit=limit)  # fmt: skip


@router.get("/{job_id}", response_model=JobDetailOut)
def get_job(job_id: RowId, session: SessionDep) -> JobDetailOut:
    """One training run with its example ids and per-epoch metrics."""
    return job_detail(_run_or_404(session, job_id))


@router.post("/{job_id}/cancel", response_model=JobOut, status_code=status.HTTP_202_ACCEPTED)
def cancel_job(job_id: RowId, session: SessionDep, runner: JobRunnerDep) -> JobOut:
    """Cancel a queued run at once, or ask a running one to stop before its next epoch."""
    # The write comes first, for SQLite's sake (see create_job).
    cancelled_queued = cancel_queued_run(session=session, id=job_id)
    run = _run_or_404(session, job_id)
    if not cancelled_queued:
        if is_finished(run.status):
            raise HTTPException(
                status.HTTP_409_CONFLICT,
                f"job {job_id} is already {run.status}; "
                "only queued or running jobs can be cancelled",
            )
        runner.cancel(job_id)  # it is running: the trainer checks before every epoch
    return job_summary(run)


@router.get(
    "/{job_id}/events",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}, "description": "epoch events"}},
)
async def stream_job_events(
    job_id: RowId, request: Request, runner: JobRunnerDep
) -> StreamingResponse:
    """Server-sent events: ``data: {json}`` per epoch (stored ones first), then a final
    ``status`` event when the run has finished (see :mod:`server.jobs` for the payloads)."""
    sessions: sessionmaker[Session] = request.app.state.sessions
    # Subscribe before reading: every epoch is then stored, unstored-but-remembered, or next.
    events, unstored = runner.subscribe(job_id)
    try:
        first = await run_in_threadpool(_progress, sessions, job_id, 0)
    except BaseException:
        runner.unsubscribe(job_id, events)
        raise
    if first is None:
        runner.unsubscribe(job_id, events)
        raise NotFound("training_runs", job_id)
    first = (sorted([*first[0], *unstored], key=lambda event: event["epoch"]), first[1])

    async def stream() -> AsyncIterator[str]:
        try:
            async for event in _follow(sessions, job_id, events, first):
                yield event
        finally:
            runner.unsubscribe(job_id, events)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})  # fmt: skip


async def _follow(
    sessions: sessionmaker[Session],
    job_id: int,
    events: asyncio.Queue[dict[str, Any]],
    first: tuple[list[dict[str, Any]], dict[str, Any]],
) -> AsyncIterator[str]:
    """The SSE lines of a run: stored epochs, then pushed ones, until it has finished.

    Without a pushed event for :data:`EVENT_POLL_S`, the run is re-read, so that a missed
    event (a run cancelled while queued, a worker that died) still ends the stream.
    """
    epochs, latest = first
    last_epoch = 0
    while True:
        for event in epochs:
            if event["epoch"] > last_epoch:
                last_epoch = event["epoch"]
                yield _sse(event)
        if is_finished(latest["status"]):
            yield _sse(latest)
            return
        try:
            pushed = await asyncio.wait_for(events.get(), timeout=EVENT_POLL_S)
        except TimeoutError:
            progress = await run_in_threadpool(_progress, sessions, job_id, last_epoch)
            if progress is None:
                return
            epochs, latest = progress
            yield KEEPALIVE
            continue
        if pushed["type"] == "epoch":
            epochs = [pushed]
        else:
            epochs, latest = [], pushed
            if not is_finished(pushed["status"]):
                yield _sse(pushed)


def _progress(
    sessions: sessionmaker[Session], job_id: int, after_epoch: int
) -> tuple[list[dict[str, Any]], dict[str, Any]] | None:
    """The stored epoch events after ``after_epoch`` and the run's status event, or None."""
    with transaction(sessions) as session:
        run = get_training_run(session=session, id=job_id)
        if run is None:
            return None
        epochs = [
            {"type": "epoch", "run_id": job_id, **EpochOut.model_validate(row).model_dump()}
            for row in list_training_epochs(session=session, run_id=job_id)
            if row.epoch > after_epoch
        ]
        return epochs, status_event(run)


def _sse(event: dict[str, Any]) -> str:
    return f"data: {json.dumps(event)}\n\n"


def _config_message(error: Exception) -> str:
    """A TrainConfig complaint as ``config.<field>: what``, or ``config: what``."""
    text = str(error)
    if text.startswith(("config.", "kind:")):
        return text
    if isinstance(error, TypeError) and "unexpected keyword argument" in text:
        field = text.rsplit(" ", 1)[-1].strip("'")
        return f"config.{field}: unknown field"
    return f"config: {text}"


def _run_or_404(session: Session, job_id: int) -> TrainingRun:
    row = get_training_run(session=session, id=job_id)
    if row is None:
        raise NotFound("training_runs", job_id)
    return row


def job_summary(row: TrainingRun) -> JobOut:
    """The API view of a run, without its epochs."""
    return JobOut.model_validate(_fields(row))


def job_detail(row: TrainingRun) -> JobDetailOut:
    """The API view of a run with its example ids and epochs."""
    epochs = [EpochOut.model_validate(epoch) for epoch in row.epochs]
    return JobDetailOut.model_validate({**_fields(row), "example_ids": row.example_ids,
                                        "epochs": epochs})  # fmt: skip


def _fields(row: TrainingRun) -> dict[str, object]:
    return {
        "id": row.id,
        "kind": row.kind,
        "status": row.status,
        "config": row.config,
        "n_examples": len(row.example_ids),
        "dataset_digest": row.dataset_digest,
        "created_at": row.created_at,
        "started_at": row.started_at,
        "finished_at": row.finished_at,
        "error": row.error,
        "stop_reason": row.stop_reason,
        "epochs_run": row.epochs_run,
        "best_val_accuracy": row.best_val_accuracy,
        "checkpoint_nbytes": row.checkpoint_nbytes,
        "model_id": row.model.id if row.model is not None else None,
    }
