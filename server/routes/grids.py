"""``/api/grids``: stored occupancy-grid examples — capture, page, show, label, draw, count.

Route order matters: ``/counts`` and ``/{id}.png`` are declared before ``/{id}``.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Response, status

from server.deps import GridSaverDep, LiveDep, Offset, RowId, SessionDep
from server.routes.grid_picture import render_grid_png
from server.schemas import (
    GridCapture,
    GridLabelsIn,
    GridOut,
    GridPage,
    GridSummaryOut,
    LabelCountsOut,
)
from storage.errors import NotFound
from storage.models import GridExample
from storage.repositories import (
    MAX_PAGE,
    count_labels,
    get_grid_example,
    list_grid_examples,
    set_grid_labels,
)

router = APIRouter(prefix="/api/grids", tags=["grids"])


@router.get("", response_model=GridPage)
def list_grids(
    session: SessionDep,
    labelled: Annotated[bool | None, Query(description="only labelled / unlabelled")] = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_PAGE)] = 50,
) -> GridPage:
    """One page of grid examples in id order (without their values)."""
    rows, total = list_grid_examples(session=session, labelled=labelled, offset=offset, limit=limit)
    items = [grid_summary(row) for row in rows]
    return GridPage(items=items, total=total, offset=offset, limit=limit)


@router.post("", response_model=GridOut, status_code=status.HTTP_201_CREATED)
def create_grid(
    session: SessionDep, live: LiveDep, save_grid: GridSaverDep, capture: GridCapture | None = None
) -> GridOut:
    """Capture the live robot's current grid (labelled at once if labels are given)."""
    capture = capture or GridCapture()
    labels = capture.labels.model_dump() if capture.labels is not None else {}
    grid_id = save_grid(live.snapshot(), labels, capture.labeller)
    return grid_detail(_grid_or_404(session, grid_id))


@router.get("/counts", response_model=LabelCountsOut)
def get_grid_counts(session: SessionDep) -> LabelCountsOut:
    """How often each feature was labelled per direction, and how many grids are labelled."""
    counts = count_labels(session=session)
    _, total = list_grid_examples(session=session, limit=1)
    return LabelCountsOut(
        by_direction=counts.by_direction, labelled_grids=counts.labelled_grids, total_grids=total
    )


@router.get(
    "/{grid_id}.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "the grid, robot facing up"}},
)
def get_grid_png(grid_id: RowId, session: SessionDep) -> Response:
    """The grid as a picture: robot facing up, the four quadrants outlined, the labels written."""
    row = _grid_or_404(session, grid_id)
    png = render_grid_png(row.grid, labels=row.labels, oracle_labels=row.oracle_labels)
    return Response(content=png, media_type="image/png")


@router.get("/{grid_id}", response_model=GridOut)
def get_grid(grid_id: RowId, session: SessionDep) -> GridOut:
    """One grid example with its 32 x 32 log-odds."""
    return grid_detail(_grid_or_404(session, grid_id))


@router.put("/{grid_id}/labels", response_model=GridOut)
def put_grid_labels(grid_id: RowId, body: GridLabelsIn, session: SessionDep) -> GridOut:
    """Label all four directions (replacing earlier labels); the row is unchanged on error."""
    labels = body.model_dump(exclude={"labeller"})
    row = set_grid_labels(session=session, id=grid_id, labels=labels, labeller=body.labeller)
    return grid_detail(row)


def _grid_or_404(session: SessionDep, grid_id: int) -> GridExample:
    row = get_grid_example(session=session, id=grid_id)
    if row is None:
        raise NotFound("grid_examples", grid_id)
    return row


def grid_summary(row: GridExample) -> GridSummaryOut:
    """The API view of a stored grid example, without its values."""
    return GridSummaryOut.model_validate(_fields(row))


def grid_detail(row: GridExample) -> GridOut:
    """The API view of a stored grid example with its values as a 32 x 32 nested list."""
    return GridOut.model_validate({**_fields(row), "values": row.grid.tolist()})


def _fields(row: GridExample) -> dict[str, object]:
    def pose(x: float, y: float, theta: float) -> dict[str, float]:
        return {"x": x, "y": y, "theta": theta}

    return {
        "id": row.id,
        "map_id": row.map_id,
        "seed": row.seed,
        "source": row.source,
        "labeller": row.labeller,
        "labelled": row.labelled_at is not None,
        "labels": row.labels,
        "oracle_labels": row.oracle_labels,
        "true_pose": pose(*row.true_pose),
        "odom_pose": pose(*row.odom_pose),
        "created_at": row.created_at,
        "labelled_at": row.labelled_at,
    }
