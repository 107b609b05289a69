"""Pose-difference estimates cached in the database, on SQLite and PostgreSQL."""

from __future__ import annotations

from dataclasses import astuple

import numpy as np
import pytest
from sqlalchemy import Engine, func, select
from sqlalchemy.exc import IntegrityError

from core.views.posediff import PoseDiff
from storage.db import session_factory, transaction
from storage.models import PoseEstimate
from storage.pose_cache import DatabasePoseDiffCache
from storage.repositories import get_or_create_map
from storage.repositories.estimates import add_pose_estimates

FEASIBLE = PoseDiff(0.25, -1.5, 80, 41, 0.62, 0.2, False, True, 3.1, 0.7)
AT_VIEW = PoseDiff(-0.1, float("nan"), 60, 55, 0.9, 0.01, True, True, 0.0, 1.0)
NOTHING = PoseDiff(3.0, float("nan"), 0, 0, 0.0, float("inf"), False, False)


def _same(a: PoseDiff, b: PoseDiff) -> bool:
    return np.array_equal(np.array(astuple(a), float), np.array(astuple(b), float), equal_nan=True)


def _map(engine: Engine) -> int:
    with transaction(session_factory(engine)) as session:
        return get_or_create_map(session=session, name="office", map_json="{}").id


def test_estimates_survive_a_new_cache_exactly(engine: Engine) -> None:
    sessions, map_id = session_factory(engine), _map(engine)
    cache = DatabasePoseDiffCache(sessions, map_id, "teach seed=0")
    for (c, v), d in {(0, 0): AT_VIEW, (5, 2): FEASIBLE, (7, 1): NOTHING}.items():
        cache.put(c, v, d)
    assert cache.flush() == 3 and cache.flush() == 0
    again = DatabasePoseDiffCache(sessions, map_id, "teach seed=0")
    assert len(again) == 3
    assert _same(again.get(0, 0), AT_VIEW)  # NaN direction kept
    assert _same(again.get(5, 2), FEASIBLE)
    assert _same(again.get(7, 1), NOTHING)  # NaN direction and distance, infinite parallax
    assert again.get(1, 1) is None
    assert len(DatabasePoseDiffCache(sessions, map_id, "teach seed=1")) == 0  # other key


def test_a_stored_pair_is_not_stored_twice(engine: Engine) -> None:
    sessions, map_id = session_factory(engine), _map(engine)
    cache = DatabasePoseDiffCache(sessions, map_id, "k")
    cache.put(3, 4, FEASIBLE)
    cache.flush()
    with pytest.raises(ValueError, match="already stored"):
        cache.put(3, 4, NOTHING)
    with pytest.raises(IntegrityError), transaction(sessions) as session:
        add_pose_estimates(session=session, map_id=map_id, cache_key="k",
                           estimates={(3, 4): NOTHING})  # fmt: skip
    with transaction(sessions) as session:
        assert session.scalar(select(func.count()).select_from(PoseEstimate)) == 1


@pytest.mark.parametrize("key", ["", "x" * 201])
def test_a_bad_key_is_refused_and_stores_nothing(engine: Engine, key: str) -> None:
    sessions, map_id = session_factory(engine), _map(engine)
    with pytest.raises(ValueError, match="cache_key"), transaction(sessions) as session:
        add_pose_estimates(session=session, map_id=map_id, cache_key=key,
                           estimates={(0, 0): FEASIBLE})  # fmt: skip
    with transaction(sessions) as session:
        assert session.scalar(select(func.count()).select_from(PoseEstimate)) == 0
