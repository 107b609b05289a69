"""The viser teacher scene driven without a browser.

Buttons are pressed through their handles (assigning ``value`` runs a handle's
callbacks, public viser API) and, once, the way a browser does it: a websocket
client that connects through the app's ``/viser`` proxy and sends GUI update
messages. The live session is not started, so queued commands run at once.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import msgspec
import numpy as np
import pytest
import viser
from fastapi import FastAPI
from fastapi.testclient import TestClient
from viser import _messages

from core.labels import DIRECTIONS, FEATURES
from core.world import load_world
from server.live import LiveSession, LiveState
from server.scene import SceneAdapter, make_viser_router
from server.scene.frames import yaw_wxyz
from server.scene.gui import DRIVE_SPEED, TURN_RATE
from server.scene.proxy import SUBPROTOCOL
from server.scene.robot import occupancy_points, sonar_fans
from tests.scene_tools import press


class GridStore:
    """A stand-in for the database: ``save_grid`` records what it was given."""

    def __init__(self) -> None:
        self.rows: list[tuple[LiveState, dict[str, str], str]] = []

    def save_grid(self, state: LiveState, labels: dict[str, str], labeller: str) -> int:
        self.rows.append((state, dict(labels), labeller))
        return len(self.rows)


@pytest.fixture(scope="module")
def world():
    return load_world()


@pytest.fixture
def store() -> GridStore:
    return GridStore()


@pytest.fixture
def live(world) -> LiveSession:
    return LiveSession(world, seed=3)


@pytest.fixture
def scene(live: LiveSession, store: GridStore) -> Iterator[SceneAdapter]:
    with SceneAdapter(live, port=0, save_grid=store.save_grid) as adapter:
        yield adapter


def _gui_uuid(handle) -> str:
    """The id viser's GUI messages carry for a handle (the one private read in this file)."""
    return handle._impl.uuid


def _wait_until(predicate, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for the scene")
        time.sleep(0.01)


# ---------------------------------------------------------------- drive and run


def test_drive_buttons_queue_velocities(scene: SceneAdapter, live: LiveSession) -> None:
    gui = scene.gui
    press(gui.forward)
    assert live.velocity == (DRIVE_SPEED, 0.0) and live.mode == "manual"
    press(gui.back)
    assert live.velocity == (-DRIVE_SPEED, 0.0)
    press(gui.turn_left)
    assert live.velocity == (0.0, TURN_RATE)
    press(gui.turn_right)
    assert live.velocity == (0.0, -TURN_RATE)
    press(gui.stop)
    assert live.velocity == (0.0, 0.0)


def test_wander_checkbox_sets_mode_and_follows_the_session(
    scene: SceneAdapter, live: LiveSession
) -> None:
    scene.gui.wander.value = True
    assert live.mode == "wander"
    press(scene.gui.forward)  # driving by hand leaves wander mode ...
    assert live.mode == "manual" and live.velocity == (DRIVE_SPEED, 0.0)
    scene.render(live.step_once())
    assert scene.gui.wander.value is False  # ... and the checkbox shows it
    assert live.velocity == (DRIVE_SPEED, 0.0)  # syncing the checkbox did not stop the robot


def test_pause_step_rate_and_reset(scene: SceneAdapter, live: LiveSession) -> None:
    gui = scene.gui
    press(gui.pause)
    assert live.paused
    scene.render(live.snapshot())
    assert gui.pause.label == "Resume"
    before = live.snapshot().step
    press(gui.step)
    assert live.snapshot().step == before + 1
    gui.rate.value = 20.0
    assert live.rate_hz == 20.0
    gui.seed.value = 7
    press(gui.reset)
    assert live.seed == 7 and live.snapshot().step == 0
    gui.seed.value = 2**31  # beyond the seed column of a saved grid: refused, field restored
    press(gui.step)
    press(gui.reset)
    assert live.seed == 7 and live.snapshot().step == 1 and gui.seed.value == 7
    press(gui.pause)
    assert not live.paused
    scene.render(live.snapshot())
    assert gui.pause.label == "Pause"
    assert "Step 1" in gui.status.content  # the refused reset left the stepped robot as it was


# ---------------------------------------------------------------- label this grid


def test_capture_and_save_stores_the_dropdown_labels(
    scene: SceneAdapter, live: LiveSession, store: GridStore
) -> None:
    gui = scene.gui
    assert gui.save.disabled
    press(gui.forward)
    for _ in range(5):
        live.step_once()
    press(gui.capture)
    captured = live.snapshot()
    oracle = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, captured.oracle, strict=True)}
    assert {d: gui.dropdowns[d].value for d in DIRECTIONS} == oracle  # pre-filled
    assert gui.captured_image.visible and not gui.save.disabled

    for _ in range(5):  # the robot drives on; the captured grid stays as it was
        live.step_once()
    chosen = {"front": "door", "left": "wall", "back": "opening", "right": "undefined"}
    for direction, feature in chosen.items():
        gui.dropdowns[direction].value = feature
    press(gui.save)

    assert len(store.rows) == 1
    state, labels, labeller = store.rows[0]
    assert labels == chosen and labeller == "human"
    assert state.step == captured.step
    np.testing.assert_array_equal(state.grid, captured.grid)
    assert "Saved grid #1" in gui.saved.content
    assert "Labelled grids: 1" in gui.counts.content
    assert "| door | 1 | 0 | 0 | 0 |" in gui.counts.content
    assert gui.save.disabled  # one save per capture

    press(gui.save)  # nothing captured any more: nothing stored
    assert len(store.rows) == 1


def test_counts_come_from_get_counts_when_given(live: LiveSession, store: GridStore) -> None:
    counts = {d: dict.fromkeys(FEATURES, 0) for d in DIRECTIONS}
    counts["left"]["opening"] = 41
    scene = SceneAdapter(live, port=0, save_grid=store.save_grid, get_counts=lambda: counts)
    with scene as adapter:
        assert "| opening | 0 | 41 | 0 | 0 |" in adapter.gui.counts.content


def test_a_failing_save_keeps_the_capture(live: LiveSession) -> None:
    def broken_save(state, labels, labeller):
        raise RuntimeError("database is down")

    with SceneAdapter(live, port=0, save_grid=broken_save) as adapter:
        press(adapter.gui.capture)
        press(adapter.gui.save)
        assert "database is down" in adapter.gui.saved.content
        assert not adapter.gui.save.disabled  # the teacher can try again


# ---------------------------------------------------------------- scene nodes


def test_scene_has_the_map_robot_and_grid(scene: SceneAdapter, world) -> None:
    walls = scene.world_nodes["/world/walls"]
    assert isinstance(walls, viser.BatchedMeshHandle)
    assert walls.batched_positions.shape == (len(world.segments.a), 3)
    smooth = walls.batched_colors[world.segments.smooth]
    rough = walls.batched_colors[~world.segments.smooth & (world.segments.kind == 0)]
    assert len(smooth) and len(rough) and not np.array_equal(smooth[0], rough[0])
    assert "/world/doors" in scene.world_nodes
    assert any(path.startswith("/world/rooms/") for path in scene.world_nodes)
    assert any(path.startswith("/world/trash_cans/") for path in scene.world_nodes)
    robot = scene.robot
    assert robot is not None
    assert isinstance(robot.body, viser.CylinderHandle)
    assert isinstance(robot.occupancy, viser.PointCloudHandle)
    assert set(robot.direction_labels) == set(DIRECTIONS)


def test_a_state_update_moves_the_robot_to_the_true_pose(
    scene: SceneAdapter, live: LiveSession
) -> None:
    press(scene.gui.turn_left)
    for _ in range(8):
        live.step_once()
    press(scene.gui.forward)
    for _ in range(8):
        live.step_once()
    state = live.snapshot()
    # The listener hands the state to the updater thread, which draws it within a frame.
    _wait_until(lambda: np.allclose(scene.robot.robot.position[:2], state.true_pose[:2]))
    np.testing.assert_allclose(scene.robot.robot.wxyz, yaw_wxyz(state.true_pose[2]), atol=1e-6)
    np.testing.assert_allclose(scene.robot.ghost.position[:2], state.odometric_pose[:2])
    np.testing.assert_allclose(scene.robot.grid.position[:2], state.true_pose[:2])
    oracle = FEATURES[int(state.oracle[0])]
    assert scene.robot.direction_labels["front"].text == f"front: {oracle}"


def test_set_prediction_shows_the_detector_beside_the_oracle(scene: SceneAdapter) -> None:
    scene.set_prediction({"front": "door"}, {"front": 0.83})
    assert scene.robot.direction_labels["front"].text.endswith("net: door 83%")
    scene.set_prediction(None)
    assert "net" not in scene.robot.direction_labels["front"].text


def test_sonar_fans_are_coloured_by_echo() -> None:
    from core.sim.sonar import SonarConfig

    config = SonarConfig()
    ranges = np.full(16, 2.0)
    ranges[1] = config.max_range
    specular = np.zeros(16, dtype=bool)
    specular[2] = True
    points, colours = sonar_fans(ranges, specular, config)
    per_sonar = points.shape[0] // 16
    assert points.shape == colours.shape == (16 * per_sonar, 2, 3)
    first, max_range, lost = (colours[k * per_sonar, 0] for k in (0, 1, 2))
    assert len({tuple(first), tuple(max_range), tuple(lost)}) == 3
    # Sonar 0 points forward: its cone's edge runs from the rim to 2 m beyond it.
    np.testing.assert_allclose(np.linalg.norm(points[0, 0, :2]), config.mount_radius)
    np.testing.assert_allclose(np.linalg.norm(points[0, 1, :2] - points[0, 0, :2]), 2.0)


def test_occupancy_points_are_in_the_robot_frame() -> None:
    grid = np.zeros((32, 32), dtype=np.float32)
    grid[0, 31] = 3.5  # the front-right corner cell: x = +3.1 m, y = -3.1 m
    points, colours = occupancy_points(grid)
    assert points.shape == (1, 3) and colours.shape == (1, 3)
    np.testing.assert_allclose(points[0, :2], (3.1, -3.1), atol=1e-6)
    assert colours[0].max() < 60  # occupied: dark


# ---------------------------------------------------------------- through the proxy


def test_a_websocket_client_saves_through_the_proxy(
    scene: SceneAdapter, live: LiveSession, store: GridStore
) -> None:
    """As a browser would: connect to /viser via the app, then send GUI updates."""
    app = FastAPI()
    app.include_router(make_viser_router(lambda: scene.port))
    client = TestClient(app)
    page = client.get("/viser/")
    assert page.status_code == 200 and "<html" in page.text[:200].lower()

    def send(ws, message: _messages.Message) -> None:
        ws.send_bytes(msgspec.msgpack.encode(message.as_serializable_dict()))

    with client.websocket_connect("/viser", subprotocols=[SUBPROTOCOL]) as ws:
        assert ws.accepted_subprotocol == SUBPROTOCOL
        assert len(ws.receive_bytes()) > 0  # viser sends the scene to a new client
        send(
            ws,
            _messages.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(0.0, 0.0, 10.0),
                fov=1.3,
                near=0.01,
                far=1000.0,
                image_height=600,
                image_width=800,
                look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            ),
        )
        gui = scene.gui
        send(ws, _messages.GuiUpdateMessage(_gui_uuid(gui.forward), {"value": True}))
        _wait_until(lambda: live.velocity == (DRIVE_SPEED, 0.0))
        send(ws, _messages.GuiUpdateMessage(_gui_uuid(gui.capture), {"value": True}))
        _wait_until(lambda: not gui.save.disabled)
        send(ws, _messages.GuiUpdateMessage(_gui_uuid(gui.dropdowns["back"]), {"value": "door"}))
        _wait_until(lambda: gui.dropdowns["back"].value == "door")
        send(ws, _messages.GuiUpdateMessage(_gui_uuid(gui.save), {"value": True}))
        _wait_until(lambda: len(store.rows) == 1)
    assert store.rows[0][1]["back"] == "door"
    assert store.rows[0][2] == "human"


def test_the_proxy_refuses_when_viser_is_not_running() -> None:
    from starlette.websockets import WebSocketDisconnect

    app = FastAPI()
    app.include_router(make_viser_router(lambda: None))
    with (
        pytest.raises(WebSocketDisconnect),
        TestClient(app).websocket_connect("/viser", subprotocols=[SUBPROTOCOL]) as ws,
    ):
        ws.receive_bytes()


@pytest.mark.parametrize("fps", [0.0, -1.0, 61.0, float("nan")])
def test_a_frame_rate_out_of_range_is_refused(live: LiveSession, fps: float) -> None:
    with pytest.raises(ValueError, match="max_fps must be in"):
        SceneAdapter(live, port=0, max_fps=fps)


def test_the_frame_rate_is_the_one_asked_for(live: LiveSession) -> None:
    assert SceneAdapter(live, port=0, max_fps=2.5).max_fps == pytest.approx(2.5)


@pytest.mark.parametrize("rate", [0.0, 0.4, 51.0, float("nan")])
def test_a_session_refuses_a_rate_out_of_range(world, rate: float) -> None:
    with pytest.raises(ValueError, match="rate must be between 0.5 and 50 Hz"):
        LiveSession(world, rate_hz=rate)
