"""``/api/models``: the detectors completed training runs produced -- list, promote.

Promoting a model stores the flag (one promoted model per kind) and loads its net into
``app.state`` (see :func:`server.jobs.current_detector`), where the live scene finds it.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, status

from core.labels import FEATURES
from server.deps import Offset, RowId, SessionDep
from server.jobs import current_detector, detector_state_name, load_detector
from server.schemas import ModelOut, ModelPage
from storage.errors import NotFound
from storage.models import CAMERA_LABELS, TrainedModel
from storage.repositories import MAX_PAGE, get_trained_model, list_trained_models, promote_model

router = APIRouter(prefix="/api/models", tags=["models"])


@router.get("", response_model=ModelPage)
def list_models(
    request: Request,
    session: SessionDep,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
) -> ModelPage:
    """One page of trained models, newest first."""
    rows, total = list_trained_models(session=session, offset=offset, limit=limit)
    items = [model_out(row, request) for row in rows]
    return ModelPage(items=items, total=total, offset=offset, limit=limit)


@router.get("/{model_id}", response_model=ModelOut)
def get_model(model_id: RowId, request: Request, session: SessionDep) -> ModelOut:
    """One trained model with its validation confusion matrix."""
    return model_out(_model_or_404(session, model_id), request)


@router.post("/{model_id}/promote", response_model=ModelOut)
def promote_detector(model_id: RowId, request: Request, session: SessionDep) -> ModelOut:
    """Make this model the live detector of its kind."""
    row = promote_model(session=session, id=model_id)  # a write first, for SQLite's sake
    checkpoint = row.run.checkpoint
    if checkpoint is None:  # rolls the promotion back
        raise HTTPException(status.HTTP_409_CONFLICT, f"model {model_id} has no checkpoint")
    detector = load_detector(checkpoint)
    setattr(request.app.state, detector_state_name(row.kind), (row.id, detector))
    return model_out(row, request)


def _model_or_404(session: SessionDep, model_id: int) -> TrainedModel:
    row = get_trained_model(session=session, id=model_id)
    if row is None:
        raise NotFound("models", model_id)
    return row


def model_out(row: TrainedModel, request: Request) -> ModelOut:
    """The API view of a trained model."""
    live = current_detector(request.app, row.kind)
    return ModelOut(
        id=row.id,
        run_id=row.run_id,
        kind=row.kind,  # type: ignore[arg-type]  # checked by the table's constraint
        created_at=row.created_at,
        promoted=row.promoted,
        promoted_at=row.promoted_at,
        live=live is not None and live[0] == row.id,
        val_accuracy=row.val_accuracy,
        confusion=row.confusion,
        confusion_order=list(FEATURES if row.kind == "features" else CAMERA_LABELS),
    )
