"""Validation and paging shared by the repositories."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from core.labels import DIRECTIONS, FEATURES
from storage.errors import InvalidLabel
from storage.models import LABELLERS, CameraExample, GridExample

Pose = tuple[float, float, float]
"""``(x m, y m, theta rad)``."""

ExampleT = TypeVar("ExampleT", GridExample, CameraExample)

MAX_PAGE = 1000
"""The largest ``limit`` a list function accepts."""


def checked_features(labels: Mapping[str, str], *, complete: bool) -> dict[str, str]:
    """``labels`` validated against DIRECTIONS and FEATURES; all four if ``complete``."""
    for direction, feature in labels.items():
        if direction not in DIRECTIONS:
            raise InvalidLabel(f"unknown direction {direction!r}; expected one of {DIRECTIONS}")
        if feature not in FEATURES:
            raise InvalidLabel(
                f"unknown feature {feature!r} for direction {direction!r}; "
                f"expected one of {FEATURES}"
            )
    missing = [direction for direction in DIRECTIONS if direction not in labels]
    if complete and missing:
        raise InvalidLabel(f"labels miss direction(s) {missing}; all of {DIRECTIONS} are needed")
    return dict(labels)


def check_labeller(labeller: str) -> None:
    """Raise :class:`InvalidLabel` unless ``labeller`` is one of ``LABELLERS``."""
    if labeller not in LABELLERS:
        raise InvalidLabel(f"unknown labeller {labeller!r}; expected one of {LABELLERS}")


def check_page(offset: int, limit: int) -> None:
    """Raise ``ValueError`` unless ``offset >= 0`` and ``1 <= limit <= MAX_PAGE``."""
    if offset < 0:
        raise ValueError(f"offset must be >= 0, got {offset}")
    if not 1 <= limit <= MAX_PAGE:
        raise ValueError(f"limit must be in 1..{MAX_PAGE}, got {limit}")


def as_pose(pose: Sequence[float], what: str) -> Pose:
    """``pose`` as a ``(x m, y m, theta rad)`` tuple of floats."""
    if len(pose) != 3:
        raise ValueError(f"{what} must be (x, y, theta), got {pose!r}")
    x, y, theta = (float(value) for value in pose)
    return (x, y, theta)


def page(
    session: Session,
    model: type[ExampleT],
    query: Select[tuple[ExampleT]],
    offset: int,
    limit: int,
) -> tuple[list[ExampleT], int]:
    """Rows ``offset .. offset + limit`` of ``query`` in id order, and its total count."""
    total = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    rows = session.scalars(query.order_by(model.id).offset(offset).limit(limit)).all()
    return list(rows), total


def filtered(
    model: type[ExampleT], labelled: bool | None, map_id: int | None
) -> Select[tuple[ExampleT]]:
    """``SELECT model`` filtered by labelled state (``labelled_at`` set) and map."""
    query = select(model)
    if labelled is not None:
        column = model.labelled_at
        query = query.where(column.is_not(None) if labelled else column.is_(None))
    if map_id is not None:
        query = query.where(model.map_id == map_id)
    return query
