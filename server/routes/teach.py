"""Teaching by reward and punishment: tasks, teacher signals, the view database.

- ``GET /api/tasks``, ``POST /api/tasks {"name"}`` (409 taken, 422 empty);
  ``PATCH /api/tasks/{task} {"name"}`` renames (the same errors); ``DELETE
  /api/tasks/{task}`` deletes a task never taught (409 once it has an event, or while it
  drives the robot).
- ``POST /api/teach/{task}/reward {"value"}`` and ``/punish {"value"}``: the signal's size,
  a finite number from 0 to 10 (a punishment applies ``-value``); otherwise 422 and
  nothing is stored. ``/undo`` (409 when nothing is left to undo), ``/start`` (optional
  ``{"epsilon"}``: the exploration at first, 0..1), ``/stop``.
- ``GET /api/views`` (every stored view with its value per task), ``GET
  /api/views/{id}.png`` (its panorama), ``GET /api/tasks/{task}/goal-views``.

``{task}`` is the task's name (URL-encoded). The work is done by the app's
:class:`server.teaching.TeachingService`, which owns its transactions: a signal's values and
its event are committed together, and the scene is recoloured after the commit.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import cv2
from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request, Response, status
from starlette.concurrency import run_in_threadpool

from server.deps import RowId
from server.schemas import (
    GoalViewOut,
    GoalViewsOut,
    PoseOut,
    StoredViewOut,
    TaskCreate,
    TaskOut,
    TaskRename,
    TeacherEventOut,
    TeacherSignalIn,
    TeachRunOut,
    TeachStartIn,
    ViewsOut,
)
from server.teaching import (
    EXTRAS_KEY,
    MODE,
    NothingToUndo,
    TaskInfo,
    TaskRunning,
    TeacherSignal,
    TeachingService,
    UnknownTask,
)
from storage.repositories import DuplicateTask, TaskHasEvents

tasks_router = APIRouter(prefix="/api/tasks", tags=["tasks"])
teach_router = APIRouter(prefix="/api/teach", tags=["teach"])
views_router = APIRouter(prefix="/api/views", tags=["views"])
routers = (tasks_router, teach_router, views_router)


async def get_teaching(request: Request) -> TeachingService:
    """The app's teaching service (503 when the app was built without one)."""
    service = getattr(request.app.state, "teaching", None)
    if service is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "teaching is not available")
    return service


TeachingDep = Annotated[TeachingService, Depends(get_teaching)]
TaskName = Annotated[str, Path(description="the task's name")]


@contextmanager
def _unknown_task_is_404() -> Iterator[None]:
    """:class:`UnknownTask` raised inside becomes a 404 (also when a task is renamed or
    deleted by another request while this one waits)."""
    try:
        yield
    except UnknownTask as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from None


def _task_or_404(teaching: TeachingService, name: str) -> TaskInfo:
    with _unknown_task_is_404():
        return teaching.task(name)


def _driving(teaching: TeachingService) -> tuple[str, float] | None:
    """(task name, exploration now) of the controller driving the live robot, or None."""
    controller = teaching.driving_controller()
    return None if controller is None else (controller.task.name, controller.epsilon)


def _task_out(task: TaskInfo, driving: tuple[str, float] | None) -> TaskOut:
    """``task`` as the API shows it, running with its exploration if it is ``driving``'s."""
    running = driving is not None and driving[0] == task.name
    return TaskOut(id=task.id, name=task.name, created_at=task.created_at, running=running,
                   epsilon=driving[1] if running else None)  # fmt: skip


def _event_out(event: TeacherSignal) -> TeacherEventOut:
    return TeacherEventOut.model_validate(event, from_attributes=True)


# ---------------------------------------------------------------- tasks


@tasks_router.get("", response_model=list[TaskOut])
def list_tasks(teaching: TeachingDep) -> list[TaskOut]:
    """Every task, oldest first."""
    driving = _driving(teaching)
    return [_task_out(t, driving) for t in teaching.list_tasks()]


@tasks_router.post("", response_model=TaskOut, status_code=status.HTTP_201_CREATED)
def create_task(body: TaskCreate, teaching: TeachingDep) -> TaskOut:
    """A new task with fresh values (about 1e-7) for every stored view."""
    try:
        task = teaching.create_task(body.name)
    except DuplicateTask as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"name: {error}") from None
    return _task_out(task, None)


@tasks_router.patch("/{task}", response_model=TaskOut)
def rename_task(task: TaskName, body: TaskRename, teaching: TeachingDep) -> TaskOut:
    """Rename a task (409 when another task has the name, 422 for a name no task may have).
    Its values and events stay; a running task goes on under the new name."""
    try:
        with _unknown_task_is_404():
            info = teaching.rename_task(task, body.name)
    except DuplicateTask as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"name: {error}") from None
    return _task_out(info, _driving(teaching))


@tasks_router.delete("/{task}", status_code=status.HTTP_204_NO_CONTENT)
def delete_task(task: TaskName, teaching: TeachingDep) -> Response:
    """Delete a task that was never taught (one created by mistake) and its values: 409
    once it has a teacher event (the events are an append-only log; rename it instead) or
    while it drives the robot."""
    try:
        with _unknown_task_is_404():
            teaching.delete_task(task)
    except (TaskHasEvents, TaskRunning) as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@tasks_router.get("/{task}/goal-views", response_model=GoalViewsOut)
def list_goal_views(
    task: TaskName, teaching: TeachingDep, limit: Annotated[int, Query(ge=1, le=100)] = 3
) -> GoalViewsOut:
    """The task's highest-valued views, best first: what its goal looks like."""
    info = _task_or_404(teaching, task)
    items = [GoalViewOut(id=view_id, value=value, png=f"/api/views/{view_id}.png")
             for view_id, value in teaching.goal_views(info.name, limit)]  # fmt: skip
    return GoalViewsOut(task=info.name, items=items)


@tasks_router.get("/{task}/events", response_model=list[TeacherEventOut])
def list_events(
    task: TaskName,
    teaching: TeachingDep,
    response: Response,
    limit: Annotated[
        int | None, Query(ge=1, le=10_000, description="only the newest this many")
    ] = None,
) -> list[TeacherEventOut]:
    """The task's teacher events, oldest first (the newest ``limit`` of them if given); the
    ``X-Total-Count`` header says how many the task has in all."""
    info = _task_or_404(teaching, task)
    events, total = teaching.events(info.name, limit)
    response.headers["X-Total-Count"] = str(total)
    return [_event_out(e) for e in events]


# ---------------------------------------------------------------- teacher signals


@teach_router.post("/{task}/reward", response_model=TeacherEventOut)
async def reward_task(
    task: TaskName, body: TeacherSignalIn, teaching: TeachingDep
) -> TeacherEventOut:
    """Reward the robot's last move by ``value`` (TD step over its active views)."""
    with _unknown_task_is_404():
        return _event_out(await run_in_threadpool(teaching.reward, task, body.value))


@teach_router.post("/{task}/punish", response_model=TeacherEventOut)
async def punish_task(
    task: TaskName, body: TeacherSignalIn, teaching: TeachingDep
) -> TeacherEventOut:
    """Punish the robot's last move by ``value`` (a reward of ``-value``)."""
    with _unknown_task_is_404():
        return _event_out(await run_in_threadpool(teaching.punish, task, body.value))


@teach_router.post("/{task}/undo", response_model=TeacherEventOut)
def undo_signal(task: TaskName, teaching: TeachingDep) -> TeacherEventOut:
    """Reverse the task's newest reward or punishment not undone yet (a new event)."""
    try:
        with _unknown_task_is_404():
            return _event_out(teaching.undo(task))
    except NothingToUndo as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from None


@teach_router.post("/{task}/start", response_model=TeachRunOut)
async def start_teaching(
    task: TaskName, teaching: TeachingDep, body: TeachStartIn | None = None
) -> TeachRunOut:
    """Let the teaching controller drive the live robot for this task, exploring with
    ``epsilon`` at first (default 0.99; 0: what it has learned)."""
    info = _task_or_404(teaching, task)
    epsilon = body.epsilon if body is not None else None
    future = await run_in_threadpool(teaching.start, info.name, None, epsilon)
    await run_in_threadpool(future.result, 5.0)
    controller = teaching.controller
    return TeachRunOut(task=info.name, mode=teaching.live.snapshot().mode,
                       epsilon=controller.epsilon if controller is not None else None)  # fmt: skip


@teach_router.post("/{task}/stop", response_model=TeachRunOut)
async def stop_teaching(task: TaskName, teaching: TeachingDep) -> TeachRunOut:
    """Stop the teaching controller; the robot stands still in manual mode."""
    info = _task_or_404(teaching, task)
    await run_in_threadpool(teaching.stop().result, 5.0)
    return TeachRunOut(task=info.name, mode=teaching.live.snapshot().mode)


# ---------------------------------------------------------------- views


@views_router.get("", response_model=ViewsOut)
def list_views(teaching: TeachingDep) -> ViewsOut:
    """Every stored view of the live map with its value for every task."""
    views = teaching.views()
    values = teaching.all_values()
    items = [
        StoredViewOut(
            id=int(view_id),
            index=k,
            pose=PoseOut(x=pose[0], y=pose[1], theta=pose[2]),
            values={name: float(v[k]) for name, v in values.items()},
            png=f"/api/views/{int(view_id)}.png",
        )
        for k, (view_id, pose) in enumerate(zip(views.ids, views.poses.tolist(), strict=True))
    ]
    state = None if teaching.live is None else teaching.live.snapshot()
    teaching_now = state is not None and state.mode == MODE
    shown = (state.extras.get(EXTRAS_KEY) or {}) if teaching_now else {}
    return ViewsOut(tasks=list(values), items=items, feasible=list(shown.get("feasible", ())),
                    target=shown.get("target"))  # fmt: skip


@views_router.get("/{view_id}.png", response_class=Response,
                  responses={200: {"content": {"image/png": {}}}})  # fmt: skip
def get_view_png(view_id: RowId, teaching: TeachingDep) -> Response:
    """The stored view's (120, 720) grey panorama as a PNG."""
    panorama = teaching.panorama(view_id)
    if panorama is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no stored view with id {view_id}")
    ok, png = cv2.imencode(".png", panorama)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise HTTPException(status.HTTP_500_INTERNAL_SERVER_ERROR, "PNG encoding failed")
    return Response(content=png.tobytes(), media_type="image/png")
