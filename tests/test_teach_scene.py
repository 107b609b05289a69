"""The Teach folder and the stored views in the viser scene, driven without a browser.

Buttons are pressed by assigning ``value`` (viser then runs their callbacks). The live
session is not started, so the commands the panel queues run at once.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy import Engine

from core.world import load_world
from server.live import LiveSession
from server.scene import SceneAdapter
from server.scene.belief import BAR_OFFSET_M, BAR_WIDTH_M
from server.scene.navigate import NOT_OURS
from server.scene.teach import (
    GREY,
    NO_TASK,
    SQUARE_LIFT_M,
    plate_extent,
    square_positions,
    square_size,
    value_colors,
)
from server.teaching import EXTRAS_KEY, MODE, TaskInfo, TeachingService
from storage.db import make_engine, session_factory, transaction
from storage.migrate import upgrade
from storage.repositories import get_or_create_map
from tests.scene_tools import press


class StubFields:
    """Stands in for the teaching controller: fixed active fields; it drives nowhere."""

    task = TaskInfo(-1, "(stub)", None)
    epsilon = 0.99

    def __init__(self, active: list[int], next_active: list[int]):
        self._fields = (np.array(active), np.array(next_active), False)

    def fields(self):
        return self._fields

    def act(self, session, obs):
        return 0.0, 0.0


def drive_with(teaching: TeachingService, stub: StubFields) -> None:
    """Make ``stub`` the controller driving the (not stepping) live robot."""
    teaching.controller = stub
    teaching.live.call(lambda s: s.set_controller(MODE, stub))


@pytest.fixture(scope="module")
def world():
    return load_world()


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    db = make_engine(f"sqlite:///{tmp_path / 'scene.sqlite'}")
    upgrade(db)
    yield db
    db.dispose()


@pytest.fixture
def scene(world, engine: Engine) -> Iterator[SceneAdapter]:
    sessions = session_factory(engine)
    with transaction(sessions) as session:
        map_id = get_or_create_map(session=session, name=world.name, map_json=world.source_json).id
    live = LiveSession(world, seed=0)
    teaching = TeachingService(sessions, map_id, world, live)
    with SceneAdapter(live, port=0, teaching=teaching) as adapter:
        yield adapter


def test_value_colours_are_grey_at_zero_and_green_or_red_at_the_extremes() -> None:
    colors = value_colors(np.array([0.0, 3.0, -3.0, 1e-7, np.nan]))
    np.testing.assert_array_equal(colors[0], GREY.astype(np.uint8))
    assert colors[1, 1] > colors[1, 0] and colors[2, 0] > colors[2, 1]
    np.testing.assert_array_equal(colors[3], colors[0])
    np.testing.assert_array_equal(colors[4], colors[0])


@pytest.mark.parametrize("n_tasks", [1, 2, 3, 4, 7, 12])
def test_a_views_plate_holds_its_squares_clear_of_the_belief_bars_and_the_next_view(
    n_tasks: int,
) -> None:
    poses = np.array([[3.0, 4.0, 0.5], [4.0, 4.0, -1.0]])  # two views on neighbouring nodes
    centres = square_positions(poses, n_tasks).reshape(2, n_tasks, 3)
    side, pitch = square_size(n_tasks)
    width, depth = plate_extent(n_tasks)
    assert side > 0 and pitch >= side
    # squares one pitch apart, centred over their view, inside its plate
    np.testing.assert_allclose(np.diff(centres[0, :, 0]), pitch, atol=1e-6)
    np.testing.assert_allclose(centres[:, :, 0].mean(axis=1), poses[:, 0], atol=1e-6)
    assert np.allclose(centres[:, :, 1], poses[:, 1, None] + SQUARE_LIFT_M, atol=1e-6)
    half_row = (centres[0, -1, 0] - centres[0, 0, 0] + side) / 2
    assert half_row < width / 2 and side < depth
    # north of the view's own bar, south of the bar of the node 1 m north
    south, north = SQUARE_LIFT_M - depth / 2, SQUARE_LIFT_M + depth / 2
    assert south > BAR_OFFSET_M + BAR_WIDTH_M / 2
    assert north < 1.0 - (BAR_OFFSET_M + BAR_WIDTH_M / 2)
    # and the plates of views 1 m apart do not touch
    assert width < 1.0 - 0.1


def test_create_a_task_and_reward_recolours_its_squares(scene: SceneAdapter) -> None:
    panel = scene.wait_teach()
    assert panel is not None and panel.squares is None
    assert panel.task.value == NO_TASK
    press(panel.reward)
    assert "Create a task first" in panel.status.content

    panel.new_task.value = "Room A"
    press(panel.create)
    assert panel.task.value == "Room A" and "Created" in panel.status.content
    panel.new_task.value = "Lab"
    press(panel.create)
    panel.task.value = "Room A"
    n_views = len(panel.view_ids)
    colors = np.asarray(panel.squares.batched_colors).reshape(n_views, 2, 3)
    assert np.all(colors == GREY.astype(np.uint8))
    plates = np.asarray(panel.plates.batched_positions)  # one dark plate per view
    np.testing.assert_allclose(plates[:, :2], panel.poses[:, :2] + [0.0, SQUARE_LIFT_M],
                               atol=1e-5)  # fmt: skip

    drive_with(panel.teaching, StubFields([4, 6], [6]))
    panel.size.value = 3.0
    press(panel.reward)
    assert panel.last_reward_to_scene_ms is not None and panel.last_reward_to_scene_ms >= 0
    assert "2 view(s) updated" in panel.status.content
    colors = np.asarray(panel.squares.batched_colors).reshape(n_views, 2, 3)
    for k in (4, 6):  # Room A's square of the rewarded views turned green
        assert colors[k, 0, 1] > colors[k, 0, 0]
        np.testing.assert_array_equal(colors[k, 1], GREY.astype(np.uint8))  # Lab: untouched
    assert np.all(colors[[0, 1, 2, 3, 5], 0] == GREY.astype(np.uint8))

    # the goal view: Room A's best-valued view, its own panorama
    values = panel.teaching.all_values()["Room A"]
    best = int(np.argmax(values))
    assert best in (4, 6) and panel.goal.visible and panel.goal_caption.visible
    view_id = int(panel.view_ids[best])
    np.testing.assert_array_equal(panel.goal.image[..., 0], panel.teaching.panorama(view_id))
    assert f"view {view_id}" in panel.goal_caption.content
    panel.task.value = "Lab"  # nothing taught there: no goal yet
    assert not panel.goal.visible
    panel.task.value = "Room A"
    assert panel.goal.visible

    press(panel.undo)
    assert "Undid event" in panel.status.content
    colors = np.asarray(panel.squares.batched_colors).reshape(n_views, 2, 3)
    assert np.all(colors == GREY.astype(np.uint8))
    assert not panel.goal.visible  # undone: no view is valued any more
    press(panel.undo)
    assert "Nothing undone" in panel.status.content


def test_a_rename_or_delete_through_the_api_lays_the_folder_out_again(scene: SceneAdapter) -> None:
    """The dashboard renames and deletes tasks; the scene's dropdown and squares follow."""
    panel = scene.wait_teach()
    for name in ("Room A", "Lab"):
        panel.new_task.value = name
        press(panel.create)
    panel.task.value = "Lab"
    drive_with(panel.teaching, StubFields([2], [2]))
    press(panel.reward)  # Lab is taught: view 2's Lab square turns green
    panel.teaching.rename_task("Lab", "The Lab")
    assert panel.task.options == ("Room A", "The Lab")
    n_views = len(panel.view_ids)
    colors = np.asarray(panel.squares.batched_colors).reshape(n_views, 2, 3)
    assert colors[2, 1, 1] > colors[2, 1, 0]  # the renamed task keeps its values
    panel.teaching.delete_task("Room A")
    assert panel.task.options == ("The Lab",) and panel.task.value == "The Lab"
    colors = np.asarray(panel.squares.batched_colors).reshape(n_views, 1, 3)
    assert colors[2, 0, 1] > colors[2, 0, 0]


def test_the_folder_renames_a_task_and_deletes_only_one_never_taught(
    scene: SceneAdapter,
) -> None:
    panel = scene.wait_teach()
    teaching = panel.teaching
    press(panel.rename)
    assert "Create a task first" in panel.status.content
    for name in ("Room A", "Lab"):
        panel.new_task.value = name
        press(panel.create)
    panel.task.value = "Lab"
    drive_with(teaching, StubFields([2], [2]))
    press(panel.reward)  # Lab is taught

    panel.new_task.value = "Room A"  # taken
    press(panel.rename)
    assert "**Not renamed:**" in panel.status.content and "Room A" in panel.status.content
    panel.new_task.value = "   "
    press(panel.rename)
    assert "**Not renamed:**" in panel.status.content
    assert [t.name for t in teaching.list_tasks()] == ["Room A", "Lab"]

    panel.new_task.value = "The Lab"
    press(panel.rename)
    assert panel.status.content == "Renamed **Lab** to **The Lab**."
    assert panel.task.options == ("Room A", "The Lab") and panel.task.value == "The Lab"
    assert panel.new_task.value == ""
    assert teaching.all_values()["The Lab"][2] > 0.5  # its values came with it (0.9)

    press(panel.delete)  # taught: refused, and nothing is lost
    assert "**Not deleted:**" in panel.status.content
    assert "teacher event" in panel.status.content
    assert [t.name for t in teaching.list_tasks()] == ["Room A", "The Lab"]
    assert teaching.events("The Lab")[1] == 1

    panel.task.value = "Room A"  # never taught: a typo may go
    press(panel.delete)
    assert panel.status.content == "Deleted task **Room A**."
    assert [t.name for t in teaching.list_tasks()] == ["The Lab"]
    assert panel.task.options == ("The Lab",) and panel.task.value == "The Lab"


def test_start_and_stop_drive_the_live_robot(scene: SceneAdapter) -> None:
    panel = scene.wait_teach()
    panel.new_task.value = "Room B"
    press(panel.create)
    press(panel.start)
    assert scene.live.mode == MODE and "Teaching **Room B** (explore 0.99)" in panel.status.content
    assert panel.teaching.controller.epsilon == pytest.approx(0.99)
    scene.live.step_once()
    press(panel.stop)
    assert scene.live.mode == "manual" and EXTRAS_KEY not in scene.live.extras
    panel.explore.value = 0.0  # what it has learned: no exploration
    press(panel.start)
    assert panel.teaching.controller.epsilon == 0.0
    assert "Showing what **Room B** has learned" in panel.status.content
    press(panel.stop)


def test_navigate_stop_says_teaching_drives_and_leaves_it_running(scene: SceneAdapter) -> None:
    panel = scene.wait_teach()
    panel.new_task.value = "Room B"
    press(panel.create)
    press(panel.start)
    press(scene.navigation.navigate.stop)
    assert scene.live.mode == MODE  # still teaching
    assert scene.navigation.navigate.status.content == NOT_OURS
    press(panel.stop)
    assert scene.live.mode == "manual"


def test_feasible_views_and_the_target_are_highlighted(scene: SceneAdapter) -> None:
    panel = scene.wait_teach()
    ids = panel.view_ids
    state = dataclasses.replace(
        scene.live.snapshot(),
        mode=MODE,
        extras={EXTRAS_KEY: {"task": "x", "feasible": (int(ids[2]), int(ids[9])),
                             "target": int(ids[9])}},
    )  # fmt: skip
    scene.render(state)
    assert panel.feasible.visible and panel.target.visible
    np.testing.assert_allclose(np.asarray(panel.feasible.points)[:, :2],
                               panel.poses[[2, 9], :2], atol=1e-2)  # fmt: skip
    np.testing.assert_allclose(panel.target.position[:2], panel.poses[9, :2])
    scene.render(dataclasses.replace(state, mode="manual"))
    assert not panel.feasible.visible and not panel.target.visible


class GatedTeaching(TeachingService):
    """The real service whose view database is held back until ``gate`` is set."""

    def __init__(self, *args, gate: threading.Event, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.gate = gate

    def views(self):
        assert self.gate.wait(120), "the test never opened the gate"
        return super().views()


def test_the_scene_runs_while_a_new_view_database_is_prepared(world, engine: Engine) -> None:
    sessions = session_factory(engine)
    with transaction(sessions) as session:
        map_id = get_or_create_map(session=session, name=world.name, map_json=world.source_json).id
    live = LiveSession(world, seed=0)
    gate = threading.Event()
    teaching = GatedTeaching(sessions, map_id, world, live, gate=gate)
    with SceneAdapter(live, port=0, teaching=teaching) as adapter:
        # start() has returned and the scene draws, though no view is stored yet
        assert adapter.teach is None and not teaching.views_ready()
        assert "Preparing the view database" in adapter.teach_waiting.content
        adapter.render(live.snapshot())
        assert adapter.robot is not None
        with pytest.raises(TimeoutError, match="not built within 0.1 s"):
            adapter.wait_teach(timeout_s=0.1)
        gate.set()
        panel = adapter.wait_teach()
        assert panel is adapter.teach and adapter.teach_waiting is None
        assert len(panel.view_ids) == 43 and teaching.views_ready()
