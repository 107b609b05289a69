"""The Teach folder and the view database drawn in the scene (the paper's Figure 4, live).

- Every stored view is a dark arrow at its pose (one batched mesh,
  ``/world/views/markers``); north of it lies a dark plate (``/world/views/plates``) with
  one coloured square per task, left to right in task order (``/world/views/values``, one
  batched mesh): grey near 0, greener the higher the value, redder the lower (each task
  scaled by its largest ``|value|``, at least :data:`COLOR_SCALE_MIN`). The plate sits
  between the belief bars of the view's node and of the node 1 m north
  (:mod:`server.scene.belief`), and its row of squares shrinks with more tasks so that it
  stays :data:`ROW_MAX_M` wide, clear of the next view's plate 1 m away.
- These meshes use viser's ``toon3`` material: under the ``standard`` one, a flat face
  turned up to the light is drawn nearly white, and a grey or pale green square vanished
  on the floor (seen in headless Chromium).
- While the teaching controller drives, the feasible views of its last decision get a
  yellow disc (``/world/views/feasible``) and the chosen target a red ball
  (``/world/views/target``), from ``LiveState.extras["teach"]``.
- The Teach folder: pick or create a task, rename it, delete it while it was never taught,
  Start / Stop, Reward and Punish with a size slider, Undo last, a status line, and the
  *goal view*: the panorama of the view the selected task values most (once some value is
  above :data:`GOAL_MIN_VALUE`), what the task's goal looks like.

The app hands in a ``teaching`` object (:class:`Teaching`, in practice
:class:`server.teaching.TeachingService`). Its methods run on viser's callback threads:
they write the database or queue commands for the live session, never touch it
directly. After every change of values or tasks (this folder's own included) it calls
:meth:`TeachPanel.refresh_values` before returning (on the signalling thread), which
recolours the squares in one ``server.atomic()`` block;
:attr:`TeachPanel.last_reward_to_scene_ms` is the time from a Reward click to the end
of that block.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
import viser

from server.live import LiveState
from server.scene.frames import yaw_wxyz_batch

log = logging.getLogger(__name__)

NO_TASK = "(no task)"
"""The task dropdown's only option before any task exists."""
MODE = "teach"
EXTRAS_KEY = "teach"
COLOR_SCALE_MIN = 1.0
"""Values within +-this are drawn on a scale of this (fresh values stay grey)."""
SQUARE_M = 0.22
"""Side of a task's square, metres, while the row fits in :data:`ROW_MAX_M` (up to three
tasks); smaller with more (:func:`square_size`)."""
SQUARE_GAP_M = 0.04
ROW_MAX_M = 0.8
"""Widest row of squares, metres (views stand at least 1 m apart)."""
PLATE_BORDER_M = 0.03
"""Dark margin of the plate around the squares, metres."""
SQUARE_LIFT_M = 0.5
"""The plate's centre lies this far north of the view's position, metres: past the view
node's belief bar (to 0.29 m) and short of the next node's (from 0.71 m)."""
Z_MARKER, Z_PLATE, Z_SQUARE, Z_FEASIBLE = 0.03, 0.04, 0.05, 0.02
MATERIAL = "toon3"
MARKER_COLOR = (40, 40, 50)
PLATE_COLOR = (30, 32, 38)
MARKER_SCALE = 1.3
GOAL_MIN_VALUE = 1e-6
"""The goal view is shown once the task values some view above this (values start within
+-1e-7): before that, or with every value punished below it, no view is the goal."""
EXPLORE_DEFAULT = 0.99
"""The Explore slider's first position: the paper's epsilon at the start of teaching."""
GREY = np.array([205.0, 205.0, 205.0])
GREEN = np.array([20.0, 150.0, 60.0])
RED = np.array([200.0, 40.0, 40.0])


class ViewTable(Protocol):
    ids: np.ndarray  # (V,) stored-view ids
    poses: np.ndarray  # (V, 3) x, y (m), theta (rad), for drawing only


class Teaching(Protocol):
    """What the Teach folder needs (see :class:`server.teaching.TeachingService`)."""

    def views_ready(self) -> bool: ...
    def views(self) -> ViewTable: ...
    def all_values(self) -> dict[str, np.ndarray]: ...
    def create_task(self, name: str) -> Any: ...
    def rename_task(self, name: str, new_name: str) -> Any: ...
    def delete_task(self, name: str) -> None: ...
    def start(self, name: str, seed: int | None = None, epsilon: float | None = None) -> Any: ...
    def stop(self) -> Any: ...
    def reward(self, name: str, size: float) -> Any: ...
    def punish(self, name: str, size: float) -> Any: ...
    def undo(self, name: str) -> Any: ...
    def panorama(self, view_id: int) -> np.ndarray | None: ...
    def add_listener(self, listener: Callable[[], None]) -> None: ...


def value_colors(values: np.ndarray) -> np.ndarray:
    """(V, 3) uint8 colours of one task's (V,) values: grey at 0, green high, red low."""
    values = np.asarray(values, dtype=np.float64)
    finite = values[np.isfinite(values)]
    scale = max(float(np.abs(finite).max()) if finite.size else 0.0, COLOR_SCALE_MIN)
    t = np.clip(np.nan_to_num(values) / scale, -1.0, 1.0)[:, None]
    rgb = np.where(t >= 0, GREY + t * (GREEN - GREY), GREY + (-t) * (RED - GREY))
    return np.round(rgb).astype(np.uint8)


def square_size(n_tasks: int) -> tuple[float, float]:
    """(side, pitch) of the squares in metres for ``n_tasks`` tasks: :data:`SQUARE_M` and
    its gap while the row fits in :data:`ROW_MAX_M`, scaled down together beyond."""
    pitch = SQUARE_M + SQUARE_GAP_M
    row = max(n_tasks, 1) * pitch - SQUARE_GAP_M
    shrink = min(1.0, ROW_MAX_M / row)
    return SQUARE_M * shrink, pitch * shrink


def square_positions(poses: np.ndarray, n_tasks: int) -> np.ndarray:
    """(V * T, 3) float32 centres of the squares, view-major (view v, task t at v*T + t)."""
    xy = np.asarray(poses, dtype=np.float64)[:, :2]
    _, pitch = square_size(n_tasks)
    offsets = (np.arange(n_tasks) - (n_tasks - 1) / 2.0) * pitch
    out = np.zeros((len(xy), n_tasks, 3), dtype=np.float32)
    out[:, :, 0] = xy[:, 0, None] + offsets[None]
    out[:, :, 1] = xy[:, 1, None] + SQUARE_LIFT_M
    out[:, :, 2] = Z_SQUARE
    return out.reshape(-1, 3)


def plate_extent(n_tasks: int) -> tuple[float, float]:
    """(width, depth) of a view's plate in metres: its row of squares and a border."""
    side, pitch = square_size(n_tasks)
    row = (max(n_tasks, 1) - 1) * pitch + side
    return row + 2 * PLATE_BORDER_M, side + 2 * PLATE_BORDER_M


def _rectangle(width: float, depth: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat (width, depth) rectangle centred on the origin: (4, 3) vertices, (2, 3) faces."""
    w, d = width / 2.0, depth / 2.0
    vertices = np.array([[-w, -d, 0], [w, -d, 0], [w, d, 0], [-w, d, 0]], dtype=np.float32)
    return vertices, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)


def _arrow_mesh() -> tuple[np.ndarray, np.ndarray]:
    vertices = np.array([[0.18, 0, 0], [-0.1, 0.09, 0], [-0.05, 0, 0], [-0.1, -0.09, 0]],
                        dtype=np.float32)  # fmt: skip
    return vertices, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)


class TeachPanel:
    """The Teach folder and the view nodes; handles are public so tests can press them."""

    def __init__(self, server: viser.ViserServer, teaching: Teaching) -> None:
        self.server = server
        self.teaching = teaching
        views = teaching.views()
        self.view_ids = np.asarray(views.ids, dtype=np.int64)
        self.poses = np.asarray(views.poses, dtype=np.float64)
        self._position = {int(v): k for k, v in enumerate(self.view_ids)}
        self._lock = threading.RLock()  # refreshes come from viser's pool and the API
        self._task_names: list[str] = []
        self._values: Mapping[str, np.ndarray] = {}  # as of the last refresh_values
        self._shown_key: tuple[Any, ...] | None = None
        self.squares: Any = None
        self.plates: Any = None
        self.last_reward_to_scene_ms: float | None = None
        self._recoloured_at = 0.0
        self._draw_views()
        self._build_gui()
        self.refresh_values()
        teaching.add_listener(self.refresh_values)

    # ------------------------------------------------------------------ building

    def _draw_views(self) -> None:
        scene = self.server.scene
        n = len(self.view_ids)
        vertices, faces = _arrow_mesh()
        positions = np.column_stack([self.poses[:, :2], np.full(n, Z_MARKER)]).astype(np.float32)
        self.markers = scene.add_batched_meshes_simple(
            "/world/views/markers", vertices * MARKER_SCALE, faces,
            batched_wxyzs=yaw_wxyz_batch(self.poses[:, 2]), batched_positions=positions,
            batched_colors=MARKER_COLOR, material=MATERIAL, side="double", cast_shadow=False,
            receive_shadow=False,
        )  # fmt: skip
        first = np.array([[self.poses[0, 0], self.poses[0, 1], Z_FEASIBLE]] if n else [[0, 0, 0]])
        self.feasible = scene.add_point_cloud(
            "/world/views/feasible", first.astype(np.float32), colors=(245, 200, 40),
            point_size=0.5, point_shape="circle", visible=False,
        )  # fmt: skip
        self.target = scene.add_icosphere(
            "/world/views/target", radius=0.14, color=(220, 30, 30), visible=False
        )

    def _build_gui(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Teach"):
            self.task = gui.add_dropdown("Task", (NO_TASK,), initial_value=NO_TASK,
                                         hint="The task the signals teach")  # fmt: skip
            self.new_task = gui.add_text("New task", "", hint="A name, e.g. Room A")
            self.create = gui.add_button("Create", icon=viser.Icon.PLUS)
            self.rename = gui.add_button("Rename", icon=viser.Icon.PENCIL,
                                         hint="Give the selected task the name in New task: "
                                         "its values and signals stay")  # fmt: skip
            self.delete = gui.add_button("Delete", icon=viser.Icon.TRASH,
                                         hint="Delete the selected task, only if it was never "
                                         "taught (a typo): signals are kept for good")  # fmt: skip
            self.start = gui.add_button("Start", icon=viser.Icon.PLAYER_PLAY,
                                        hint="The robot moves by the policy")  # fmt: skip
            self.explore = gui.add_slider(
                "Explore", min=0.0, max=1.0, step=0.01, initial_value=EXPLORE_DEFAULT,
                hint="Epsilon at Start: the chance of passing over each feasible view (0.99, "
                "the paper's, nearly at random; 0: the best-valued view, what it has learned)",
            )  # fmt: skip
            self.stop = gui.add_button("Stop", icon=viser.Icon.PLAYER_STOP)
            self.size = gui.add_slider("Size", min=0.0, max=10.0, step=0.5, initial_value=1.0)
            self.reward = gui.add_button("Reward", color="green", icon=viser.Icon.THUMB_UP)
            self.punish = gui.add_button("Punish", color="red", icon=viser.Icon.THUMB_DOWN)
            self.undo = gui.add_button("Undo last", icon=viser.Icon.ARROW_BACK_UP)
            self.status = gui.add_markdown("*Create or pick a task, then Start.*")
            self.goal_caption = gui.add_markdown("", visible=False)
            self.goal = gui.add_image(np.zeros((12, 72, 3), np.uint8), label="Goal view",
                                      format="png", visible=False)  # fmt: skip
        self._goal_shown: tuple[str, int] | None = None
        self.task.on_update(lambda _: self.refresh_goal(self._values))
        self.create.on_click(lambda _: self.create_task())
        self.rename.on_click(lambda _: self.rename_task())
        self.delete.on_click(lambda _: self.delete_task())
        self.start.on_click(lambda _: self.start_teaching())
        self.stop.on_click(lambda _: self.stop_teaching())
        self.reward.on_click(lambda _: self.give("reward"))
        self.punish.on_click(lambda _: self.give("punish"))
        self.undo.on_click(lambda _: self.undo_last())

    # ------------------------------------------------------------------ callbacks

    def selected_task(self) -> str | None:
        name = str(self.task.value)
        return None if name == NO_TASK else name

    def create_task(self) -> str | None:
        """Create the task named in "New task" and select it (viser's callback thread)."""
        name = str(self.new_task.value).strip()
        try:
            self.teaching.create_task(name)
        except Exception as exc:  # ValueError (empty name), DuplicateTask...
            self.status.content = f"**Not created:** {_message(exc)}"
            return None
        self.task.value = name
        self.new_task.value = ""
        self.status.content = f"Created task **{name}**."
        return name

    def rename_task(self) -> str | None:
        """Give the selected task the name in "New task" and keep it selected."""
        name = self._task_or_say()
        if name is None:
            return None
        new_name = str(self.new_task.value).strip()
        try:
            self.teaching.rename_task(name, new_name)
        except Exception as exc:  # ValueError (a bad name), DuplicateTask, UnknownTask
            self.status.content = f"**Not renamed:** {_message(exc)}"
            return None
        self.task.value = new_name
        self.new_task.value = ""
        self.status.content = f"Renamed **{name}** to **{new_name}**."
        return new_name

    def delete_task(self) -> bool:
        """Delete the selected task if it was never taught (the storage refuses otherwise)."""
        name = self._task_or_say()
        if name is None:
            return False
        try:
            self.teaching.delete_task(name)
        except Exception as exc:  # TaskHasEvents, TaskRunning, UnknownTask
            self.status.content = f"**Not deleted:** {_message(exc)}"
            return False
        self.status.content = f"Deleted task **{name}**."
        return True

    def start_teaching(self) -> None:
        name = self._task_or_say()
        if name is None:
            return
        epsilon = float(self.explore.value)
        try:
            self.teaching.start(name, epsilon=epsilon)  # queued for the simulation thread
        except Exception as exc:
            self.status.content = f"**Not started:** {_message(exc)}"
            return
        if epsilon == 0.0:
            self.status.content = (f"Showing what **{name}** has learned (explore 0): the robot "
                                   "takes the best-valued view each time.")  # fmt: skip
        else:
            self.status.content = (f"Teaching **{name}** (explore {epsilon:.2f}): reward or "
                                   "punish what the robot does.")  # fmt: skip

    def stop_teaching(self) -> None:
        try:
            self.teaching.stop()
        except Exception as exc:
            self.status.content = f"**Not stopped:** {_message(exc)}"
            return
        self.status.content = "Stopped."

    def give(self, kind: str) -> Any:
        """Reward or punish by the slider's size; the squares are recoloured before it returns."""
        name = self._task_or_say()
        if name is None:
            return None
        size = float(self.size.value)
        clicked = time.perf_counter()
        try:
            signal = self.teaching.reward if kind == "reward" else self.teaching.punish
            event = signal(name, size)
        except Exception as exc:
            log.exception("teacher signal failed")
            self.status.content = f"**Not applied:** {_message(exc)}"
            return None
        self.last_reward_to_scene_ms = (self._recoloured_at - clicked) * 1000.0
        sign = "+" if kind == "reward" else "-"
        views = len(getattr(event, "view_ids", ()))
        self.status.content = (
            f"{kind.capitalize()} {sign}{size:g} for **{name}**: {views} view(s) updated"
            f" (event #{getattr(event, 'id', '?')}, scene in "
            f"{self.last_reward_to_scene_ms:.0f} ms)."
            + ("" if views else " No view is feasible here: nothing learned.")
        )
        return event

    def undo_last(self) -> Any:
        name = self._task_or_say()
        if name is None:
            return None
        try:
            event = self.teaching.undo(name)
        except Exception as exc:  # NothingToUndo
            self.status.content = f"**Nothing undone:** {_message(exc)}"
            return None
        self.status.content = f"Undid event #{getattr(event, 'reverts_event_id', '?')}."
        return event

    def _task_or_say(self) -> str | None:
        name = self.selected_task()
        if name is None:
            self.status.content = "**Create a task first.**"
        return name

    # ------------------------------------------------------------------ drawing

    def refresh_values(self) -> None:
        """Recolour the squares from the current values (re-laid out when tasks change)."""
        values = self.teaching.all_values()
        with self._lock:
            self._values = values  # every change of values comes through here (listener)
            names = list(values)
            colors = (
                np.stack([value_colors(values[n]) for n in names], axis=1).reshape(-1, 3)
                if names and len(self.view_ids) else None
            )  # fmt: skip
            with self.server.atomic():
                if names != self._task_names:
                    self._relayout(names, colors)
                elif colors is not None and self.squares is not None:
                    self.squares.batched_colors = colors
            self._recoloured_at = time.perf_counter()
            self.refresh_goal(values)

    def refresh_goal(self, values: Mapping[str, np.ndarray]) -> None:
        """Show the selected task's best-valued view (read from the database only when it
        changes), or hide it while no view is valued above :data:`GOAL_MIN_VALUE`."""
        name = self.selected_task()
        task_values = values.get(name) if name is not None else None
        if task_values is None or len(task_values) == 0:
            best = None
        else:
            k = int(np.argmax(task_values))
            best = k if float(task_values[k]) > GOAL_MIN_VALUE else None
        with self._lock:
            if best is None:
                self._goal_shown = None
                self.goal.visible = self.goal_caption.visible = False
                return
            view_id = int(self.view_ids[best])
            if self._goal_shown != (name, view_id):
                panorama = self.teaching.panorama(view_id)
                if panorama is None:
                    return
                self.goal.image = np.repeat(np.asarray(panorama, np.uint8)[..., None], 3, axis=2)
                self._goal_shown = (name, view_id)
            self.goal_caption.content = (
                f"**What {name} looks like**: view {view_id}, its best value "
                f"({float(task_values[best]):.3f})."
            )
            self.goal.visible = self.goal_caption.visible = True

    def _relayout(self, names: list[str], colors: np.ndarray | None) -> None:
        self._task_names = names
        for handle in (self.squares, self.plates):
            if handle is not None:
                handle.remove()
        self.squares = self.plates = None
        if colors is not None:
            scene, n = self.server.scene, len(self.view_ids)
            flat = dict(material=MATERIAL, side="double", cast_shadow=False,
                        receive_shadow=False)  # fmt: skip
            plates = np.column_stack([self.poses[:, 0], self.poses[:, 1] + SQUARE_LIFT_M,
                                      np.full(n, Z_PLATE)]).astype(np.float32)  # fmt: skip
            self.plates = scene.add_batched_meshes_simple(
                "/world/views/plates", *_rectangle(*plate_extent(len(names))),
                batched_wxyzs=yaw_wxyz_batch(np.zeros(n)), batched_positions=plates,
                batched_colors=PLATE_COLOR, **flat,
            )  # fmt: skip
            side, _ = square_size(len(names))
            positions = square_positions(self.poses, len(names))
            self.squares = scene.add_batched_meshes_simple(
                "/world/views/values", *_rectangle(side, side),
                batched_wxyzs=yaw_wxyz_batch(np.zeros(len(positions))), batched_positions=positions,
                batched_colors=colors, **flat,
            )  # fmt: skip
        selected = self.selected_task()
        self.task.options = tuple(names) if names else (NO_TASK,)
        if selected in names:
            self.task.value = selected
        elif names:
            self.task.value = names[0]

    def sync(self, state: LiveState) -> None:
        """Highlight the feasible views and the target (inside the adapter's frame)."""
        shown: Mapping[str, Any] | None = state.extras.get(EXTRAS_KEY)
        if state.mode != MODE:
            shown = None
        feasible: Sequence[int] = () if shown is None else tuple(shown.get("feasible", ()))
        target = None if shown is None else shown.get("target")
        key = (feasible, target)
        if key == self._shown_key:
            return
        self._shown_key = key
        where = [self._position[int(v)] for v in feasible if int(v) in self._position]
        if where:
            xy = self.poses[where, :2]
            self.feasible.points = np.column_stack([xy, np.full(len(xy), Z_FEASIBLE)]).astype(
                np.float32
            )
            self.feasible.colors = np.tile(np.array([245, 200, 40], np.uint8), (len(xy), 1))
        self.feasible.visible = bool(where)
        k = self._position.get(int(target)) if target is not None else None
        if k is not None:
            self.target.position = (float(self.poses[k, 0]), float(self.poses[k, 1]), 0.35)
        self.target.visible = k is not None


def _message(exc: BaseException) -> str:
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    return str(exc) or type(exc).__name__
