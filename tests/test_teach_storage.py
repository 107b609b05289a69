"""The teaching tables on SQLite and PostgreSQL: tasks, stored views, values, events."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from storage.models import PANORAMA_SHAPE
from storage.repositories import (
    DuplicateTask,
    TaskHasEvents,
    add_stored_views,
    add_teacher_event,
    count_teacher_events,
    create_task,
    delete_task,
    ensure_task_values,
    get_or_create_map,
    get_task_by_name,
    last_undoable_event,
    list_stored_views,
    list_tasks,
    list_teacher_events,
    rename_task,
    set_task_values,
    task_values,
)


def _views(session: Session, n: int = 4) -> list[int]:
    map_row = get_or_create_map(session=session, name="m", map_json="{}")
    rng = np.random.default_rng(0)
    panoramas = rng.integers(0, 256, size=(n, *PANORAMA_SHAPE), dtype=np.uint8)
    poses = rng.uniform(0, 5, size=(n, 3))
    rows = add_stored_views(session=session, map_id=map_row.id, panoramas=panoramas, poses=poses)
    stored = list_stored_views(session=session, map_id=map_row.id)
    assert [r.view_index for r in stored] == list(range(n))
    np.testing.assert_array_equal(stored[1].panorama_grey, panoramas[1])
    assert stored[-1].true_pose == pytest.approx(tuple(poses[-1]))
    return [r.id for r in rows]


def test_tasks_are_unique_and_named(db_session: Session) -> None:
    create_task(session=db_session, name=" Lab ")
    with pytest.raises(DuplicateTask):
        create_task(session=db_session, name="Lab")
    with pytest.raises(ValueError, match="1 to 64"):
        create_task(session=db_session, name="  ")
    assert [t.name for t in list_tasks(session=db_session)] == ["Lab"]


@pytest.mark.parametrize("name", ["a\x00b", "Room A/B", "tab\tname"])
def test_a_name_no_task_can_have_is_refused_and_never_looked_up(
    db_session: Session, name: str
) -> None:
    """A NUL in a query's text is an error on PostgreSQL (it was a 500 at the API)."""
    with pytest.raises(ValueError, match="must not hold '/' or control characters"):
        create_task(session=db_session, name=name)
    assert get_task_by_name(session=db_session, name=name) is None
    assert list_tasks(session=db_session) == []


def test_a_map_stores_each_view_index_once(db_session: Session) -> None:
    map_id = get_or_create_map(session=db_session, name="m", map_json="{}").id
    _views(db_session, 2)
    with pytest.raises(IntegrityError), db_session.begin_nested():
        add_stored_views(session=db_session, map_id=map_id,
                         panoramas=np.zeros((1, *PANORAMA_SHAPE), np.uint8),
                         poses=np.zeros((1, 3)))  # fmt: skip


def test_values_are_created_once_and_overwritten(db_session: Session) -> None:
    view_ids = _views(db_session)
    task = create_task(session=db_session, name="Room A")
    initial = np.array([1e-8, -2e-8, 3e-8, 0.0])
    assert ensure_task_values(session=db_session, task_id=task.id, view_ids=view_ids,
                              initial=initial) == 4  # fmt: skip
    assert ensure_task_values(session=db_session, task_id=task.id, view_ids=view_ids,
                              initial=initial + 1) == 0  # fmt: skip
    set_task_values(session=db_session, task_id=task.id, view_ids=view_ids[1:3], values=[2.5, -1])
    got = task_values(session=db_session, task_id=task.id, view_ids=view_ids)
    np.testing.assert_array_equal(got, [1e-8, 2.5, -1.0, 0.0])
    with pytest.raises(LookupError):
        set_task_values(session=db_session, task_id=task.id, view_ids=[999999], values=[1.0])


def test_the_last_undoable_event_skips_undone_ones(db_session: Session) -> None:
    view_ids = _views(db_session)
    task = create_task(session=db_session, name="Room B")
    assert last_undoable_event(session=db_session, task_id=task.id) is None

    def add(kind: str, reverts: int | None = None) -> int:
        return add_teacher_event(session=db_session, task_id=task.id, step=7, signal=1.0,
                                 kind=kind, view_ids=view_ids[:1], values_before=[0.0],
                                 values_after=[0.9], reverts_event_id=reverts).id  # fmt: skip

    first, second = add("reward"), add("punish")
    assert last_undoable_event(session=db_session, task_id=task.id).id == second
    add("undo", reverts=second)
    assert last_undoable_event(session=db_session, task_id=task.id).id == first
    add("undo", reverts=first)
    assert last_undoable_event(session=db_session, task_id=task.id) is None
    events = list_teacher_events(session=db_session, task_id=task.id)
    assert [e.kind for e in events] == ["reward", "punish", "undo", "undo"]
    assert events[0].view_ids == view_ids[:1] and events[0].values_after == [0.9]
    assert events[0].created_at.tzinfo is not None
    newest = list_teacher_events(session=db_session, task_id=task.id, newest=3)
    assert [e.id for e in newest] == [e.id for e in events[1:]]  # the newest three, in order
    assert count_teacher_events(session=db_session, task_id=task.id) == 4
    other = create_task(session=db_session, name="Lab")
    assert count_teacher_events(session=db_session, task_id=other.id) == 0
    assert list_teacher_events(session=db_session, task_id=other.id, newest=2) == []
    with pytest.raises(ValueError, match="kind"):
        add("applause")
    with pytest.raises(IntegrityError), db_session.begin_nested():
        add("undo", reverts=first)  # an event is undone once


def test_a_renamed_task_keeps_its_values_and_events(db_session: Session) -> None:
    view_ids = _views(db_session)
    task = create_task(session=db_session, name="Room A")
    create_task(session=db_session, name="Lab")
    ensure_task_values(session=db_session, task_id=task.id, view_ids=view_ids,
                       initial=np.array([1.0, 2.0, 3.0, 4.0]))  # fmt: skip
    add_teacher_event(session=db_session, task_id=task.id, step=1, signal=1.0, kind="reward",
                      view_ids=view_ids[:1], values_before=[0.0], values_after=[1.0])  # fmt: skip
    with pytest.raises(DuplicateTask, match="'Lab' already exists"):
        rename_task(session=db_session, task=task, name=" Lab")
    with pytest.raises(ValueError, match="must not hold '/'"):
        rename_task(session=db_session, task=task, name="A/B")
    assert task.name == "Room A"
    rename_task(session=db_session, task=task, name=" Room B ")
    db_session.expire_all()
    assert get_task_by_name(session=db_session, name="Room A") is None
    renamed = get_task_by_name(session=db_session, name="Room B")
    assert renamed is not None and renamed.id == task.id
    got = task_values(session=db_session, task_id=task.id, view_ids=view_ids)
    np.testing.assert_array_equal(got, [1.0, 2.0, 3.0, 4.0])
    assert count_teacher_events(session=db_session, task_id=task.id) == 1
    assert [t.name for t in list_tasks(session=db_session)] == ["Room B", "Lab"]


def test_only_a_task_never_taught_is_deleted(db_session: Session) -> None:
    view_ids = _views(db_session)
    taught = create_task(session=db_session, name="Room A")
    typo = create_task(session=db_session, name="Rom A")
    for task in (taught, typo):
        ensure_task_values(session=db_session, task_id=task.id, view_ids=view_ids,
                           initial=np.zeros(4))  # fmt: skip
    add_teacher_event(session=db_session, task_id=taught.id, step=1, signal=1.0, kind="reward",
                      view_ids=view_ids[:1], values_before=[0.0], values_after=[1.0])  # fmt: skip
    with pytest.raises(TaskHasEvents, match="has 1 teacher event, an append-only log"):
        delete_task(session=db_session, task=taught)
    typo_id = typo.id
    delete_task(session=db_session, task=typo)
    assert [t.name for t in list_tasks(session=db_session)] == ["Room A"]
    assert len(task_values(session=db_session, task_id=taught.id, view_ids=view_ids)) == 4
    left = task_values(session=db_session, task_id=typo_id, view_ids=view_ids)
    assert np.isnan(left).all()  # no value rows are left for the deleted task
