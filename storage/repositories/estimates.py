"""Cached pose-difference estimates of an experiment's capture set (``pose_estimates``).

Like every repository, these functions take ``*, session``, add and flush, and never
commit. :class:`storage.pose_cache.DatabasePoseDiffCache` builds the experiment's cache on
them. Not re-exported by :mod:`storage.repositories`: this module imports
:mod:`core.views.posediff` (and with it OpenCV), which the other users of storage do not need.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from core.views.posediff import PoseDiff
from storage.models import PoseEstimate

MAX_CACHE_KEY = 200
"""The longest cache key, characters."""


def load_pose_estimates(
    *, session: Session, map_id: int, cache_key: str
) -> dict[tuple[int, int], PoseDiff]:
    """Every estimate stored under ``cache_key`` for the map, by ``(capture, view)``."""
    rows = session.execute(
        select(PoseEstimate).where(
            PoseEstimate.map_id == map_id, PoseEstimate.cache_key == cache_key
        )
    ).scalars()
    return {(r.capture_index, r.view_index): _estimate_of(r) for r in rows}


def add_pose_estimates(
    *,
    session: Session,
    map_id: int,
    cache_key: str,
    estimates: Mapping[tuple[int, int], PoseDiff],
) -> int:
    """Store ``estimates`` under ``cache_key`` (one multi-row insert); returns how many.

    Raises:
        ValueError: an empty or too long key, or a negative index.
        sqlalchemy.exc.IntegrityError: a ``(capture, view)`` already stored under the key.
    """
    if not cache_key or len(cache_key) > MAX_CACHE_KEY:
        raise ValueError(f"cache_key must be 1 to {MAX_CACHE_KEY} characters")
    rows = []
    for (capture, view), d in estimates.items():
        if capture < 0 or view < 0:
            raise ValueError(f"indices must be >= 0, got ({capture}, {view})")
        rows.append(
            {
                "map_id": map_id,
                "cache_key": cache_key,
                "capture_index": int(capture),
                "view_index": int(view),
                "rotation": float(d.rotation),
                "direction": _finite_or_none(d.direction),
                "matches": int(d.matches),
                "inliers": int(d.inliers),
                "fraction": float(d.fraction),
                "parallax": _finite_or_none(d.parallax),
                "at_view": bool(d.at_view),
                "feasible": bool(d.feasible),
                "distance": _finite_or_none(d.distance),
                "geometry": float(d.geometry),
            }
        )
    if rows:
        session.execute(insert(PoseEstimate), rows)
        session.flush()
    return len(rows)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _estimate_of(row: PoseEstimate) -> PoseDiff:
    nan = float("nan")
    return PoseDiff(
        rotation=row.rotation,
        direction=nan if row.direction is None else row.direction,
        matches=row.matches,
        inliers=row.inliers,
        fraction=row.fraction,
        parallax=float("inf") if row.parallax is None else row.parallax,
        at_view=row.at_view,
        feasible=row.feasible,
        distance=nan if row.distance is None else row.distance,
        geometry=row.geometry,
    )
