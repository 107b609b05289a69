"""Teaching: tasks, a map's stored views, their values per task, and the teacher's events.

Like every repository, these functions take ``*, session``, add and flush, and never
commit: a teacher signal writes its new values and its event in one caller-owned
transaction. Values are ``float`` (the paper's ``v_i``); view poses are hidden truth
kept for plots only.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence

import numpy as np
from sqlalchemy import delete, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from storage.models import (
    PANORAMA_NBYTES,
    PANORAMA_SHAPE,
    TEACHER_EVENT_KINDS,
    StoredView,
    TeacherEvent,
    TeachTask,
    ViewValue,
)

MAX_TASK_NAME = 64
"""The longest task name, characters."""


class DuplicateTask(ValueError):
    """A task with this name already exists."""


class TaskHasEvents(RuntimeError):
    """The task has teacher events, which are an append-only log: it cannot be deleted."""


def create_task(*, session: Session, name: str) -> TeachTask:
    """A new task named ``name`` (stripped; see :func:`checked_task_name`).

    Raises:
        ValueError: an empty or too long name, or one with a ``/`` or a control character.
        DuplicateTask: the name is taken.
    """
    name = checked_task_name(name)
    row = TeachTask(name=name)
    _write_name(session, name, lambda: session.add(row))
    return row


def _write_name(session: Session, name: str, write: Callable[[], object]) -> None:
    """Run ``write``, which gives a task the name ``name``, in a savepoint, unless the name
    is taken: :class:`DuplicateTask` then, also when a concurrent writer took it meanwhile
    (the unique index refuses the flush)."""
    if get_task_by_name(session=session, name=name) is not None:
        raise DuplicateTask(f"a task named {name!r} already exists")
    try:
        with session.begin_nested():
            write()
            session.flush()
    except IntegrityError:
        raise DuplicateTask(f"a task named {name!r} already exists") from None


def checked_task_name(name: str) -> str:
    """``name`` stripped, if a task may have it: 1..64 characters, no ``/`` and no control
    characters (the name is a path segment of the API, ``/api/teach/{task}/reward``, and a
    ``/`` there, even escaped as ``%2F``, splits it).

    Raises:
        ValueError: saying which rule the name breaks.
    """
    name = name.strip()
    if not 1 <= len(name) <= MAX_TASK_NAME:
        raise ValueError(f"a task name must have 1 to {MAX_TASK_NAME} characters, got {name!r}")
    if not _path_safe(name):
        raise ValueError(f"a task name must not hold '/' or control characters, got {name!r}")
    return name


def rename_task(*, session: Session, task: TeachTask, name: str) -> TeachTask:
    """Give ``task`` the name ``name`` (stripped; see :func:`checked_task_name`). Its values
    and events refer to it by id and stay as they are. Renaming a task to its own name
    changes nothing.

    Raises:
        ValueError: a name no task may have.
        DuplicateTask: another task has the name.
    """
    name = checked_task_name(name)
    if name != task.name:
        _write_name(session, name, lambda: setattr(task, "name", name))
    return task


def delete_task(*, session: Session, task: TeachTask) -> None:
    """Delete ``task`` and its values -- only while it has no teacher event (a task created
    by mistake): the events are an append-only log, never deleted.

    Raises:
        TaskHasEvents: the task has been taught.
    """
    events = count_teacher_events(session=session, task_id=task.id)
    if events:
        raise TaskHasEvents(
            f"task {task.name!r} has {events} teacher event{'s' if events != 1 else ''}, an "
            "append-only log that is never deleted; rename the task instead"
        )
    session.execute(delete(ViewValue).where(ViewValue.task_id == task.id))
    session.delete(task)
    session.flush()


def get_task_by_name(*, session: Session, name: str) -> TeachTask | None:
    """The task named ``name``, or None (at once for a name no task can have: PostgreSQL
    refuses a NUL in a query's text)."""
    if not _path_safe(name):
        return None
    return session.scalars(select(TeachTask).where(TeachTask.name == name)).one_or_none()


def _path_safe(name: str) -> bool:
    """No ``/`` and only printable characters (no NUL, no control characters)."""
    return "/" not in name and name.isprintable()


def list_tasks(*, session: Session) -> list[TeachTask]:
    """Every task, oldest first."""
    return list(session.scalars(select(TeachTask).order_by(TeachTask.id)).all())


def add_stored_views(
    *, session: Session, map_id: int, panoramas: np.ndarray, poses: np.ndarray
) -> list[StoredView]:
    """Store a map's view database: view ``k`` gets ``view_index`` k.

    Args:
        panoramas: (V, 120, 720) uint8 grey panoramas.
        poses: (V, 3) x, y (m), theta (rad): hidden truth, for plots only.
    """
    panoramas = np.asarray(panoramas)
    if panoramas.dtype != np.uint8 or panoramas.shape[1:] != PANORAMA_SHAPE:
        raise ValueError(
            f"panoramas must be (V, {PANORAMA_SHAPE[0]}, {PANORAMA_SHAPE[1]}) uint8, got "
            f"{panoramas.shape} {panoramas.dtype}"
        )
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if len(poses) != len(panoramas):
        raise ValueError(f"{len(panoramas)} panoramas but {len(poses)} poses")
    rows = []
    for k, (panorama, pose) in enumerate(zip(panoramas, poses, strict=True)):
        blob = np.ascontiguousarray(panorama).tobytes()
        assert len(blob) == PANORAMA_NBYTES
        x, y, theta = (float(v) for v in pose)
        rows.append(StoredView(map_id=map_id, view_index=k, panorama=blob,
                               true_x=x, true_y=y, true_theta=theta))  # fmt: skip
    session.add_all(rows)
    session.flush()
    return rows


def list_stored_views(*, session: Session, map_id: int) -> list[StoredView]:
    """A map's stored views in ``view_index`` order (panoramas load on first access)."""
    query = select(StoredView).where(StoredView.map_id == map_id).order_by(StoredView.view_index)
    return list(session.scalars(query).all())


def get_stored_view(*, session: Session, id: int) -> StoredView | None:
    """The stored view with this id, or None."""
    return session.get(StoredView, id)


def ensure_task_values(
    *, session: Session, task_id: int, view_ids: Sequence[int], initial: np.ndarray
) -> int:
    """Give the task a value for every view of ``view_ids`` that has none (``initial[k]``
    for ``view_ids[k]``); returns how many were added."""
    have = set(session.scalars(select(ViewValue.view_id).where(ViewValue.task_id == task_id)).all())
    new = [
        ViewValue(task_id=task_id, view_id=int(v), value=float(initial[k]))
        for k, v in enumerate(view_ids)
        if int(v) not in have
    ]
    session.add_all(new)
    session.flush()
    return len(new)


def task_values(*, session: Session, task_id: int, view_ids: Sequence[int]) -> np.ndarray:
    """(V,) float64 the task's values of ``view_ids`` in that order (NaN where none)."""
    rows = session.execute(
        select(ViewValue.view_id, ViewValue.value).where(ViewValue.task_id == task_id)
    ).all()
    by_view = {int(view_id): float(value) for view_id, value in rows}
    return np.array([by_view.get(int(v), np.nan) for v in view_ids], dtype=np.float64)


def set_task_values(
    *, session: Session, task_id: int, view_ids: Sequence[int], values: Sequence[float]
) -> None:
    """Overwrite the task's values of ``view_ids`` (each must exist)."""
    wanted = {int(v): float(x) for v, x in zip(view_ids, values, strict=True)}
    if not wanted:
        return
    rows = session.scalars(
        select(ViewValue).where(ViewValue.task_id == task_id, ViewValue.view_id.in_(wanted))
    ).all()
    if len(rows) != len(wanted):
        missing = sorted(set(wanted) - {row.view_id for row in rows})
        raise LookupError(f"task {task_id} has no value for view(s) {missing}")
    for row in rows:
        row.value = wanted[row.view_id]
    session.flush()


def add_teacher_event(
    *,
    session: Session,
    task_id: int,
    step: int,
    signal: float,
    kind: str,
    view_ids: Sequence[int],
    values_before: Sequence[float],
    values_after: Sequence[float],
    reverts_event_id: int | None = None,
) -> TeacherEvent:
    """Append one teacher event (see :class:`storage.models.TeacherEvent`)."""
    if kind not in TEACHER_EVENT_KINDS:
        raise ValueError(f"kind must be one of {TEACHER_EVENT_KINDS}, got {kind!r}")
    if not len(view_ids) == len(values_before) == len(values_after):
        raise ValueError("view_ids, values_before and values_after must have the same length")
    row = TeacherEvent(
        task_id=task_id,
        step=int(step),
        signal=float(signal),
        kind=kind,
        reverts_event_id=reverts_event_id,
        view_ids_json=json.dumps([int(v) for v in view_ids]),
        values_before_json=json.dumps([float(v) for v in values_before]),
        values_after_json=json.dumps([float(v) for v in values_after]),
    )
    session.add(row)
    session.flush()
    return row


def list_teacher_events(
    *, session: Session, task_id: int | None = None, newest: int | None = None
) -> list[TeacherEvent]:
    """The teacher's events (of one task), oldest first; only the ``newest`` ones if given."""
    query = select(TeacherEvent)
    if task_id is not None:
        query = query.where(TeacherEvent.task_id == task_id)
    if newest is None:
        return list(session.scalars(query.order_by(TeacherEvent.id)).all())
    rows = session.scalars(query.order_by(TeacherEvent.id.desc()).limit(newest)).all()
    return list(reversed(rows))


def count_teacher_events(*, session: Session, task_id: int) -> int:
    """How many events the task has, undos included."""
    query = select(func.count()).select_from(TeacherEvent).where(TeacherEvent.task_id == task_id)
    return int(session.scalar(query) or 0)


def last_undoable_event(*, session: Session, task_id: int) -> TeacherEvent | None:
    """The task's newest reward or punishment that no undo has reverted yet, or None."""
    reverted = (
        select(TeacherEvent.reverts_event_id)
        .where(TeacherEvent.task_id == task_id, TeacherEvent.reverts_event_id.is_not(None))
        .scalar_subquery()
    )
    query = (
        select(TeacherEvent)
        .where(
            TeacherEvent.task_id == task_id,
            TeacherEvent.kind != "undo",
            TeacherEvent.id.not_in(reverted),
        )
        .order_by(TeacherEvent.id.desc())
        .limit(1)
    )
    return session.scalars(query).one_or_none()
