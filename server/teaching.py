"""Live teaching by reward and punishment: the view database, the values and the controller.

The robot keeps a database of panoramic views of the live map, taken at poses it does not
know (:class:`ViewDatabase`, built once and stored, so that a restarted server reuses it).
The views are laid out as in the teaching experiment, doorways, corridor junctions and the
views ahead along the corridors first, and a view inside every room
(:func:`load_or_build_views`; the views ahead cost
about 10 s of pose differences when a database is first built: 8.4 s on a 2-core machine).
A :class:`~server.teach_controller.TeachController` drives the live robot: at every
decision it finds the feasible stored views of the live panorama (the *active fields* of the
state) and chooses a target among them by epsilon-rejection with the task's values
(:mod:`server.teach_controller`).

The teacher's signals go through :class:`TeachingService`: a reward ``r`` (a punishment is
``-r``) is one TD step of equation (5) with coarse coding over the move the teacher
judges -- the robot's latest move towards a target, from the active fields ``s`` of the
decision that chose the target to the active fields ``s'`` of the next decision::

    V_i <- (1 - alpha) V_i + alpha (r + gamma mean_{j in s'} V_j)    for every i in s

While that move is still under way (no next decision yet) ``s'`` is ``s``. Before the
robot has chosen any target the signal judges where it stands: ``s`` is the current
active set and the update is terminal (``V(s') = 0``); with no controller, that set comes
from a scan of the live panorama. The new values and an
append-only event row (the views, their values before and after) are written in one
transaction; :meth:`TeachingService.undo` writes a new event that restores the values
before the newest reward or punishment not undone yet. Values live in the database, so a
restarted server resumes teaching where it stopped.

Threads: the controller runs on the simulation thread (its scans on one worker thread) and
reads values without locking (each task's values are an immutable array replaced on every
change); signals come from FastAPI's and viser's threads and are serialised by one lock.
Nothing here calls viser.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from datetime import datetime

import numpy as np
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from core.views.capture import CaptureSet, capture_digest, capture_grid, stored_view_layout
from core.views.estimates import CaptureEstimates
from core.views.homing import HomingConfig
from core.views.posediff import ESTIMATOR_VERSION, extract_features
from core.views.scan import StoredViewIndex
from core.views.td import td_update
from core.views.values import init_values
from core.world.model import World
from server.live import LiveSession
from server.teach_controller import EXTRAS_KEY, TeachController, feasible_views
from storage.db import transaction
from storage.models import TeacherEvent, TeachTask
from storage.repositories import (
    add_stored_views,
    add_teacher_event,
    count_teacher_events,
    create_task,
    delete_task,
    ensure_task_values,
    get_stored_view,
    get_task_by_name,
    last_undoable_event,
    list_stored_views,
    list_tasks,
    list_teacher_events,
    rename_task,
    set_task_values,
    task_values,
)

log = logging.getLogger(__name__)

MODE = "teach"
"""The live session's mode while the teaching controller drives."""
MAX_SIGNAL = 10.0
"""The largest size of one reward or punishment."""


class UnknownTask(LookupError):
    """No task has this name."""


class NothingToUndo(RuntimeError):
    """The task has no reward or punishment left to undo."""


class TaskRunning(RuntimeError):
    """The task is driving the robot now (stop it first)."""


@dataclass(frozen=True)
class TeachConfig:
    """How the live teaching works (the paper's alpha, gamma and epsilon as defaults)."""

    n_views: int = 43  # stored views, as in the paper
    capture_seed: int = 0  # draws the capture grid's headings
    views_seed: int = 1  # draws the first stored view when the map has no doorway or junction
    # store the views ahead along the corridors (core.views.ahead), as the teaching experiment
    # does: there, on the built-in map, they let some sequence of feasible targets reach the
    # rooms from 0.82-0.92 of the poses instead of 0.28-0.41; they cost about 10 s of pose
    # differences when a database is first built
    views_ahead: bool = True
    init_seed: int = 0  # a task's first values: U(-1e-7, 1e-7) from [init_seed, task id]
    alpha: float = 0.9  # TD learning rate (kept fixed live: the teacher sets the pace)
    gamma: float = 0.9  # discount
    epsilon: float = 0.99  # rejection probability when teaching starts
    decay: float = 0.95  # epsilon is multiplied by this every `epoch_decisions` decisions
    epoch_decisions: int = 100
    # stored views verified per scan, the best ranked by core.views.scan (None: all of them,
    # as the teaching experiment's areas; 113-132 ms for 43 in session 9, 230-370 ms on a
    # slower machine before the column check was made faster)
    top_k: int | None = None
    vocabulary_seed: int = 0  # draws the scan's visual words from the stored views
    scan_lag_s: float = 0.2  # a decision applies this long (sim time) after its panorama
    step_m: float = 0.5  # the fixed step towards the target, metres of odometry
    max_decision_steps: int = 40  # simulator steps before deciding again anyway
    rescan_steps: int = 5  # steps between scans while nothing is feasible (wandering)
    homing: HomingConfig = HomingConfig()  # speed, turning, sliding along obstacles
    memory: bool = True  # an abandoned target waits ABANDON_STEPS decisions (core.views.memory)
    # the target stays feasible while its pose difference passes with this many inliers
    # (MIN_INLIERS, 24, for the others): hysteresis against flicker; 0: off, as in the emulation
    track_min_inliers: int = 16


@dataclass(frozen=True)
class ViewDatabase:
    """The live map's stored views.

    Attributes:
        ids: (V,) int64 stored-view row ids, in ``view_index`` order (position k = view k).
        poses: (V, 3) x, y (m), theta (rad): hidden truth, for drawing only.
        index: their features, for :func:`scan`.
    """

    ids: np.ndarray
    poses: np.ndarray
    index: StoredViewIndex

    def __len__(self) -> int:
        return len(self.ids)

    def positions(self, view_ids: list[int] | np.ndarray) -> np.ndarray:
        """(n,) int64 positions of ``view_ids`` (KeyError for a view not in the database)."""
        where = {int(v): k for k, v in enumerate(self.ids)}
        return np.array([where[int(v)] for v in view_ids], dtype=np.int64)


@dataclass(frozen=True)
class TaskInfo:
    id: int
    name: str
    created_at: datetime


@dataclass(frozen=True)
class TeacherSignal:
    """A stored teacher event (see :class:`storage.models.TeacherEvent`)."""

    id: int
    created_at: datetime
    task: str
    step: int
    signal: float
    kind: str
    reverts_event_id: int | None
    view_ids: list[int]
    values_before: list[float]
    values_after: list[float]


def check_signal_size(size: float) -> float:
    """``size`` as a float; ``ValueError`` unless finite and in ``[0, MAX_SIGNAL]``."""
    size = float(size)
    if not math.isfinite(size):
        raise ValueError(f"value must be a finite number, got {size}")
    if not 0.0 <= size <= MAX_SIGNAL:
        raise ValueError(f"value must be between 0 and {MAX_SIGNAL:g}, got {size:g}")
    return size


def load_or_build_views(
    sessions: sessionmaker[Session], map_id: int, world: World, config: TeachConfig
) -> ViewDatabase:
    """The map's stored views from the database, captured and stored first if there are none.

    Capturing renders a panorama at every grid pose (about a second on the built-in map);
    the stored views are those of :func:`core.views.capture.stored_view_layout` (doorways
    and corridor junctions, with ``config.views_ahead`` the views ahead along the corridors
    (:mod:`core.views.ahead`), the rest spread by travel distance, and a view inside every
    room; fixed seeds), as in the teaching experiment. The views ahead take about 10 s of
    pose differences on the built-in map, paid once per database (a restart reads the
    stored views back) and once per process (:func:`view_layout` keeps the layout in
    memory).
    """
    with transaction(sessions) as session:
        rows = list_stored_views(session=session, map_id=map_id)
        stored = [(r.id, r.true_pose, r.panorama_grey) for r in rows]
    if not stored:
        capture = capture_grid(world, np.random.default_rng(config.capture_seed))
        chosen = view_layout(world, capture, config)
        try:
            with transaction(sessions) as session:
                rows = add_stored_views(session=session, map_id=map_id,
                                        panoramas=capture.panoramas[chosen],
                                        poses=capture.poses[chosen])  # fmt: skip
                stored = [(r.id, r.true_pose, r.panorama_grey) for r in rows]
        except IntegrityError:  # another process stored them meanwhile
            return load_or_build_views(sessions, map_id, world, config)
        log.info("stored %d views for map %d", len(stored), map_id)
    ids = np.array([s[0] for s in stored], dtype=np.int64)
    poses = np.array([s[1] for s in stored], dtype=np.float64).reshape(-1, 3)
    index = StoredViewIndex.build([extract_features(s[2]) for s in stored],
                                  np.random.default_rng(config.vocabulary_seed))  # fmt: skip
    return ViewDatabase(ids, poses, index)


_LAYOUTS: dict[tuple[str, int, int, bool, str], tuple[int, ...]] = {}
"""The memo of :func:`view_layout`: key -> the chosen capture indices (immutable)."""


def view_layout(world: World, capture: CaptureSet, config: TeachConfig) -> np.ndarray:
    """(V,) int64 capture indices of the live map's stored views, in the order chosen.

    :func:`core.views.capture.stored_view_layout` of ``min(config.n_views, len(capture))``
    views, the first drawn from ``default_rng(config.views_seed)`` where the map has no
    doorway or junction, with the views ahead (from :class:`CaptureEstimates` of
    ``capture``) when ``config.views_ahead``.

    The layout is memoised for the life of the process, because every fresh database
    (every test that starts an app) would otherwise pay the views ahead again. The memo's
    key is what decides the layout: a digest of the map and the capture poses (the lattice
    and the headings drawn from ``config.capture_seed``; the panoramas follow from them:
    :func:`core.views.capture.capture_digest`), ``views_seed``, the number of views,
    ``views_ahead`` and, with them, :data:`core.views.posediff.ESTIMATOR_VERSION`. It holds
    the indices as a tuple and every call returns a new array, so no caller can change it.
    Two threads that miss at once both compute the same layout; the second one stored wins.

    Args:
        world: the live map.
        capture: its capture grid, ``capture_grid(world, default_rng(config.capture_seed))``.
        config: ``n_views``, ``views_seed`` and ``views_ahead`` are read.
    """
    n_views = min(config.n_views, len(capture))
    version = ESTIMATOR_VERSION if config.views_ahead else ""
    key = (capture_digest(world, capture), config.views_seed, n_views, config.views_ahead,
           version)  # fmt: skip
    chosen = _LAYOUTS.get(key)
    if chosen is None:
        log.info("laying out %d stored views of map %r (views ahead: %s; about 10 s with them "
                 "on the built-in map, once per database)", n_views, world.name,
                 config.views_ahead)  # fmt: skip
        start = time.perf_counter()
        estimate = CaptureEstimates(capture) if config.views_ahead else None
        layout = stored_view_layout(world, capture, n_views,
                                    np.random.default_rng(config.views_seed), estimate)  # fmt: skip
        chosen = tuple(int(i) for i in layout)
        _LAYOUTS[key] = chosen
        log.info("laid out %d stored views in %.1f s", n_views, time.perf_counter() - start)
    else:
        log.info("%d stored views of map %r laid out as before in this process",
                 n_views, world.name)  # fmt: skip
    return np.array(chosen, dtype=np.int64)


class TeachingService:
    """Tasks, values and teacher signals for the live map; shared by the API and the scene.

    Args:
        sessions: the database's session factory (each method owns its transactions).
        map_id: the live map's row.
        world: the live map (for capturing the view database).
        live: the live session (its step is stored with each event; its panorama gives
            the active fields before the controller has run). None in unit tests.
        config: see :class:`TeachConfig`.
    """

    def __init__(
        self,
        sessions: sessionmaker[Session],
        map_id: int,
        world: World,
        live: LiveSession | None = None,
        config: TeachConfig | None = None,
    ) -> None:
        self.sessions = sessions
        self.map_id = map_id
        self.world = world
        self.live = live
        self.config = config or TeachConfig()
        self._lock = threading.RLock()  # serialises signals, undo, task creation, renames, deletes
        self._build_lock = threading.Lock()
        self._views: ViewDatabase | None = None
        self._values: dict[int, np.ndarray] = {}  # task id -> (V,) read-only, replaced
        self.controller: TeachController | None = None
        self._starting: Counter[int] = Counter()  # task id -> starts not yet applied
        self._starting_lock = threading.Lock()  # also taken on the simulation thread
        self._listeners: list[Callable[[], None]] = []

    # ------------------------------------------------------------------ views and tasks

    def views_ready(self) -> bool:
        """Whether :meth:`views` returns at once (the view database is loaded)."""
        return self._views is not None

    def views(self) -> ViewDatabase:
        """The view database (built on first use, seconds; stored for the next start)."""
        views = self._views
        if views is not None:
            return views
        with self._build_lock:
            if self._views is None:
                self._views = load_or_build_views(self.sessions, self.map_id, self.world,
                                                  self.config)  # fmt: skip
            return self._views

    def list_tasks(self) -> list[TaskInfo]:
        """Every task, oldest first."""
        with transaction(self.sessions) as session:
            return [TaskInfo(t.id, t.name, t.created_at) for t in list_tasks(session=session)]

    def task(self, name: str) -> TaskInfo:
        """The task named ``name`` (:class:`UnknownTask` if none)."""
        with transaction(self.sessions) as session:
            row = _task_row(session, name)
            return TaskInfo(row.id, row.name, row.created_at)

    def create_task(self, name: str) -> TaskInfo:
        """A new task with fresh values (``ValueError``: empty name; ``DuplicateTask``)."""
        views = self.views()
        with self._lock, transaction(self.sessions) as session:
            row = create_task(session=session, name=name)
            self._ensure_values(session, row.id, views)
            info = TaskInfo(row.id, row.name, row.created_at)
        self._notify()
        return info

    def rename_task(self, name: str, new_name: str) -> TaskInfo:
        """Rename the task ``name`` (:class:`UnknownTask`; ``ValueError``: a name no task may
        have; ``DuplicateTask``). Its values and events stay; a running controller goes on
        under the new name."""
        with self._lock, transaction(self.sessions) as session:
            row = _task_row(session, name)
            rename_task(session=session, task=row, name=new_name)
            info = TaskInfo(row.id, row.name, row.created_at)
            controller = self.controller
            if controller is not None and controller.task.id == info.id:
                controller.task = info  # one rebinding, read whole by the sim thread
        self._notify()
        return info

    def delete_task(self, name: str) -> None:
        """Delete the task ``name`` and its values, if it was never taught
        (:class:`UnknownTask`; :class:`TaskRunning` while it drives the robot;
        ``TaskHasEvents`` once it has a teacher event)."""
        with self._lock, transaction(self.sessions) as session:
            row = _task_row(session, name)
            with self._starting_lock:
                starting = self._starting[row.id] > 0
            if starting or self.running_task() == row.name:
                raise TaskRunning(f"task {row.name!r} is driving the robot: stop it first")
            task_id = row.id
            delete_task(session=session, task=row)
        self._values.pop(task_id, None)
        self._notify()

    def running_task(self) -> str | None:
        """The name of the task whose controller drives the live robot now, or None."""
        controller = self.driving_controller()
        return None if controller is None else controller.task.name

    def driving_controller(self) -> TeachController | None:
        """The teaching controller if it drives the live robot now (the live mode is
        teaching's), else None: a stopped one, or one that driving by hand, wandering or
        navigating replaced, drives nothing (a controller needs a live session)."""
        controller = self.controller
        if controller is None or self.live is None or self.live.snapshot().mode != MODE:
            return None
        return controller

    def values_of(self, task_id: int) -> np.ndarray:
        """(V,) the task's values (read-only; no lock, safe on the simulation thread)."""
        values = self._values.get(task_id)
        if values is None:
            with transaction(self.sessions) as session:
                values = self._ensure_values(session, task_id, self.views())
        return values

    def all_values(self) -> dict[str, np.ndarray]:
        """Task name -> (V,) values, tasks oldest first."""
        with self._lock:  # a task deleted meanwhile would get its values again
            return {t.name: self.values_of(t.id) for t in self.list_tasks()}

    def goal_views(self, name: str, limit: int = 3) -> list[tuple[int, float]]:
        """The ``limit`` views with the highest values of the task: what its goal looks like."""
        with self._lock:
            values = self.values_of(self.task(name).id)
        order = np.argsort(-values, kind="stable")[:limit]
        ids = self.views().ids
        return [(int(ids[k]), float(values[k])) for k in order]

    def panorama(self, view_id: int) -> np.ndarray | None:
        """(120, 720) uint8 panorama of a stored view of the live map, or None."""
        with transaction(self.sessions) as session:
            row = get_stored_view(session=session, id=view_id)
            if row is None or row.map_id != self.map_id:
                return None
            return row.panorama_grey

    def _ensure_values(self, session: Session, task_id: int, views: ViewDatabase) -> np.ndarray:
        rng = np.random.default_rng([self.config.init_seed, task_id])
        initial = init_values(1, len(views), rng)[0]
        ensure_task_values(session=session, task_id=task_id, view_ids=views.ids.tolist(),
                           initial=initial)  # fmt: skip
        values = task_values(session=session, task_id=task_id, view_ids=views.ids.tolist())
        values.flags.writeable = False
        self._values[task_id] = values
        return values

    # ------------------------------------------------------------------ signals

    def reward(self, name: str, size: float) -> TeacherSignal:
        """Reward the last move by ``size`` (0..MAX_SIGNAL)."""
        return self.signal(name, check_signal_size(size), "reward")

    def punish(self, name: str, size: float) -> TeacherSignal:
        """Punish the last move by ``size`` (0..MAX_SIGNAL): a reward of ``-size``."""
        return self.signal(name, -check_signal_size(size), "punish")

    def signal(self, name: str, reward: float, kind: str) -> TeacherSignal:
        """One TD step (see the module docstring); values and event in one transaction."""
        if not math.isfinite(reward):
            raise ValueError(f"value must be a finite number, got {reward}")
        self.task(name)  # an unknown task is refused before waiting for the fields
        views = self.views()
        active, next_active, terminal = self.active_fields()  # may wait on the sim thread
        step = self._step()
        with self._lock:
            task = self.task(name)  # again, under the lock: renamed or deleted meanwhile?
            values = np.array(self.values_of(task.id), dtype=np.float64)
            changed = np.unique(active)
            before = values[changed].copy()
            td_update(values, active, reward, next_active, self.config.alpha,
                      self.config.gamma, terminal)  # fmt: skip
            view_ids = views.ids[changed].tolist()
            with transaction(self.sessions) as session:
                set_task_values(session=session, task_id=task.id, view_ids=view_ids,
                                values=values[changed].tolist())  # fmt: skip
                row = add_teacher_event(session=session, task_id=task.id, step=step,
                                        signal=reward, kind=kind, view_ids=view_ids,
                                        values_before=before.tolist(),
                                        values_after=values[changed].tolist())  # fmt: skip
                event = _signal_of(row, task.name)
            values.flags.writeable = False
            self._values[task.id] = values
        self._notify()
        return event

    def undo(self, name: str) -> TeacherSignal:
        """Restore the values before the task's newest reward or punishment not yet undone.

        The undo is itself an event (kind ``undo``, signal 0, ``reverts_event_id``).
        Raises :class:`NothingToUndo` when there is none.
        """
        views = self.views()
        step = self._step()
        with self._lock:
            task = self.task(name)  # under the lock, which a rename or a delete holds
            with transaction(self.sessions) as session:
                last = last_undoable_event(session=session, task_id=task.id)
                if last is None:
                    raise NothingToUndo(f"task {task.name!r} has nothing to undo")
                view_ids, restored = last.view_ids, last.values_before
                current = task_values(session=session, task_id=task.id, view_ids=view_ids)
                set_task_values(session=session, task_id=task.id, view_ids=view_ids,
                                values=restored)  # fmt: skip
                row = add_teacher_event(session=session, task_id=task.id, step=step,
                                        signal=0.0, kind="undo", view_ids=view_ids,
                                        values_before=current.tolist(), values_after=restored,
                                        reverts_event_id=last.id)  # fmt: skip
                event = _signal_of(row, task.name)
            values = np.array(self.values_of(task.id), dtype=np.float64)
            values[views.positions(view_ids)] = restored
            values.flags.writeable = False
            self._values[task.id] = values
        self._notify()
        return event

    def events(self, name: str, newest: int | None = None) -> tuple[list[TeacherSignal], int]:
        """(the task's events, oldest first, only the ``newest`` ones if given; how many it
        has in all, undos included), read in one transaction."""
        task = self.task(name)
        with transaction(self.sessions) as session:
            rows = list_teacher_events(session=session, task_id=task.id, newest=newest)
            total = count_teacher_events(session=session, task_id=task.id)
            return [_signal_of(r, task.name) for r in rows], total

    def active_fields(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(s, s', terminal)``: the positions a signal updates, those it bootstraps from.

        The controller's fields while it drives the robot; otherwise (never started, stopped,
        or replaced by driving by hand, wandering or navigating) the views feasible from the
        live panorama now, terminal. A stopped controller's fields are of where it stopped,
        not of where the robot is when the teacher judges it."""
        controller = self.driving_controller()
        fields = controller.fields() if controller is not None else None
        if fields is not None:
            return fields
        return self.scan_live(), np.empty(0, dtype=np.int64), True

    def scan_live(self) -> np.ndarray:
        """(n,) positions of the views feasible from the live panorama (queued, waited for)."""
        if self.live is None:
            return np.empty(0, dtype=np.int64)
        panorama = self.live.call(lambda s: s.sim.render_panorama())
        found = feasible_views(extract_features(panorama), self.views().index, self.config.top_k)
        return np.array(sorted(found), dtype=np.int64)

    # ------------------------------------------------------------------ driving

    def start(self, name: str, seed: int | None = None, epsilon: float | None = None) -> Future:
        """Let a new controller drive the live robot for task ``name`` (queued), exploring
        with ``epsilon`` at first (0..1; None: the config's, the paper's 0.99; 0 follows
        the learned values alone: what the robot has learned). Its draws come from
        ``[seed, task id]``; ``seed`` None: the live run's seed (the Run folder's)."""
        if self.live is None:
            raise RuntimeError("no live session")
        if epsilon is not None and not 0.0 <= epsilon <= 1.0:
            raise ValueError(f"epsilon must be from 0 to 1, got {epsilon}")
        seed = int(self.live.snapshot().seed) if seed is None else seed
        with self._lock:  # not while the task is being deleted
            task = self.task(name)
            rng = np.random.default_rng([seed, task.id])
            controller = TeachController(self, task, rng, epsilon)
            self.controller = controller
            with self._starting_lock:  # until the simulation thread applies it: no delete
                self._starting[task.id] += 1

        def drive(session: LiveSession) -> None:
            try:
                session.set_controller(MODE, controller)
            finally:
                with self._starting_lock:
                    self._starting[task.id] -= 1

        return self.live.submit(drive)

    def stop(self) -> Future:
        """Stop the teaching controller (queued); the robot stands still in manual mode."""
        if self.live is None:
            raise RuntimeError("no live session")

        def stop_teaching(session: LiveSession) -> None:
            session.extras.pop(EXTRAS_KEY, None)
            if session.mode == MODE:
                session.set_mode("manual")

        return self.live.submit(stop_teaching)

    # ------------------------------------------------------------------ listeners

    def add_listener(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` on the signalling thread after values or tasks change."""
        self._listeners.append(listener)

    def _notify(self) -> None:
        for listener in list(self._listeners):
            try:
                listener()
            except Exception:  # a broken view must not lose the teacher's signal
                log.exception("teaching listener failed")

    def _step(self) -> int:
        return 0 if self.live is None else int(self.live.snapshot().step)


def _task_row(session: Session, name: str) -> TeachTask:
    """The row of the task named ``name`` (:class:`UnknownTask` if none)."""
    row = get_task_by_name(session=session, name=name)
    if row is None:
        raise UnknownTask(f"no task named {name!r}")
    return row


def _signal_of(row: TeacherEvent, task: str) -> TeacherSignal:
    return TeacherSignal(
        id=row.id,
        created_at=row.created_at,
        task=task,
        step=row.step,
        signal=row.signal,
        kind=row.kind,
        reverts_event_id=row.reverts_event_id,
        view_ids=row.view_ids,
        values_before=row.values_before,
        values_after=row.values_after,
    )
