"""Grid examples: store, page, label, count, and load as training arrays."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from core.labels import DIRECTIONS, FEATURE_INDEX, FEATURES
from storage.blobs import GRID_DTYPE, GRID_SHAPE, encode_grid
from storage.errors import InvalidLabel, NotFound
from storage.models import SOURCES, GridExample, utc_now
from storage.repositories._common import (
    as_pose,
    check_labeller,
    check_page,
    checked_features,
    filtered,
    page,
)


@dataclass(frozen=True)
class LabelCounts:
    """How often each feature was labelled in each direction, over labelled grids.

    ``by_direction[direction][feature]`` holds every direction of ``DIRECTIONS``
    and every feature of ``FEATURES`` (zeros included), in those orders.
    """

    by_direction: dict[str, dict[str, int]]
    labelled_grids: int


def add_grid_example(
    *,
    session: Session,
    map_id: int,
    seed: int,
    occupancy_logodds: npt.ArrayLike,
    true_pose: Sequence[float],
    odom_pose: Sequence[float],
    source: str,
    oracle_labels: Mapping[str, str] | None = None,
    labels: Mapping[str, str] | None = None,
    labeller: str | None = None,
) -> GridExample:
    """Store a ``(32, 32)`` log-odds grid seen at ``true_pose`` (odometry: ``odom_pose``).

    ``oracle_labels`` is the simulator's truth (any subset of directions);
    ``labels`` with ``labeller`` labels the example at once (all four directions).
    """
    if source not in SOURCES:
        raise ValueError(f"unknown source {source!r}; expected one of {SOURCES}")
    oracle = checked_features(oracle_labels or {}, complete=False)
    if (labels is None) != (labeller is None):
        raise InvalidLabel("labels and labeller must be given together")
    tx, ty, ttheta = as_pose(true_pose, "true_pose")
    ox, oy, otheta = as_pose(odom_pose, "odom_pose")
    row = GridExample(
        created_at=utc_now(),  # now, not at flush, so it never follows labelled_at
        map_id=map_id,
        seed=int(seed),
        occupancy_logodds=encode_grid(occupancy_logodds),
        true_x=tx, true_y=ty, true_theta=ttheta,
        odom_x=ox, odom_y=oy, odom_theta=otheta,
        source=source,
        **{f"oracle_{direction}": feature for direction, feature in oracle.items()},
    )  # fmt: skip
    if labels is not None and labeller is not None:
        _apply_grid_labels(row, labels, labeller)
    session.add(row)
    session.flush()
    return row


def get_grid_example(*, session: Session, id: int) -> GridExample | None:
    """The grid example with this id, or None."""
    return session.get(GridExample, id)


def list_grid_examples(
    *,
    session: Session,
    labelled: bool | None = None,
    offset: int = 0,
    limit: int = 50,
    map_id: int | None = None,
) -> tuple[list[GridExample], int]:
    """One page of grid examples in id order, and the total matching the filters.

    ``labelled``: True only labelled, False only unlabelled, None both.
    """
    check_page(offset, limit)
    return page(session, GridExample, filtered(GridExample, labelled, map_id), offset, limit)


def set_grid_labels(
    *, session: Session, id: int, labels: Mapping[str, str], labeller: str
) -> GridExample:
    """Label all four directions of grid example ``id``, replacing earlier labels.

    Validates everything before touching the row: :class:`InvalidLabel` names the
    bad direction, feature or labeller; :class:`NotFound` for an unknown id.
    """
    checked = checked_features(labels, complete=True)
    check_labeller(labeller)
    row = session.get(GridExample, id)
    if row is None:
        raise NotFound("grid_examples", id)
    _apply_grid_labels(row, checked, labeller)
    session.flush()
    return row


def _apply_grid_labels(row: GridExample, labels: Mapping[str, str], labeller: str) -> None:
    checked = checked_features(labels, complete=True)
    check_labeller(labeller)
    for direction in DIRECTIONS:
        setattr(row, f"label_{direction}", checked[direction])
    row.labeller = labeller
    row.labelled_at = utc_now()


def count_labels(*, session: Session, map_id: int | None = None) -> LabelCounts:
    """Per direction, how many labelled grids carry each feature (optionally one map)."""
    by_direction = {direction: dict.fromkeys(FEATURES, 0) for direction in DIRECTIONS}
    labelled = GridExample.labelled_at.is_not(None)
    scope = [labelled] if map_id is None else [labelled, GridExample.map_id == map_id]
    for direction in DIRECTIONS:
        column = getattr(GridExample, f"label_{direction}")
        query = select(column, func.count()).where(*scope).group_by(column)
        for feature, count in session.execute(query):
            if feature is not None:
                by_direction[direction][feature] = count
    total = session.scalar(select(func.count()).select_from(GridExample).where(*scope)) or 0
    return LabelCounts(by_direction=by_direction, labelled_grids=total)


def load_grid_dataset(
    *,
    session: Session,
    ids: Sequence[int] | None = None,
    map_id: int | None = None,
    labelled_only: bool = True,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64], list[int]]:
    """Grids and labels as arrays for training.

    Returns ``grids (N, 32, 32) float32`` log-odds, ``labels (N, 4) int64`` with
    ``labels[n, k]`` the index in ``FEATURES`` of direction ``DIRECTIONS[k]`` (-1
    where unlabelled, only possible with ``labelled_only=False``), and the ids.
    With ``ids`` the rows come in that order and an unknown id raises
    :class:`NotFound` (unlabelled ones are left out when ``labelled_only``);
    otherwise in id order.
    """
    label_columns = [getattr(GridExample, f"label_{direction}") for direction in DIRECTIONS]
    query = select(GridExample.id, GridExample.occupancy_logodds, *label_columns)
    if ids is not None:
        query = query.where(GridExample.id.in_(list(ids)))
    if map_id is not None:
        query = query.where(GridExample.map_id == map_id)
    found: dict[int, Any] = {row.id: row for row in session.execute(query.order_by(GridExample.id))}
    if ids is not None:
        missing = [row_id for row_id in ids if row_id not in found]
        if missing:
            raise NotFound("grid_examples", missing[0])
        ordered = [found[row_id] for row_id in ids]
    else:
        ordered = list(found.values())
    if labelled_only:
        ordered = [row for row in ordered if all(feature is not None for feature in row[2:])]
    grids = np.empty((len(ordered), *GRID_SHAPE), dtype=np.float32)
    labels = np.full((len(ordered), len(DIRECTIONS)), -1, dtype=np.int64)
    for n, row in enumerate(ordered):
        grids[n] = np.frombuffer(row.occupancy_logodds, dtype=GRID_DTYPE).reshape(GRID_SHAPE)
        for k, feature in enumerate(row[2:]):
            if feature is not None:
                labels[n, k] = FEATURE_INDEX[feature]
    return grids, labels, [row.id for row in ordered]
