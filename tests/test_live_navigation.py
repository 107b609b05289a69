"""Live navigation and recycling: the API, the controllers in the live session, the scene.

The live session is never started: tests step it with ``live.call(lambda s:
s.step_once())``, so every run is deterministic for its seed.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from core.nav.map_model import true_state
from core.world import load_world
from server import navigation
from server.app import create_app
from server.live import LiveSession, LiveState
from server.scene import SceneAdapter
from server.scene.belief import FULL_BAR_P, MAX_BAR_M, MIN_BAR_M, bar_heights
from server.scene.navigate import floor_point
from server.settings import Settings


@pytest.fixture(scope="module")
def world():
    return load_world()


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(
        Settings(db_url=f"sqlite:///{tmp_path / 'p.sqlite'}", viser=False, start_sim=False)
    )
    with TestClient(app) as test_client:
        yield test_client
        navigation.stop(test_client.app.state.live)  # let a navigator's worker unwind


@pytest.fixture
def live(world) -> Iterator[LiveSession]:
    session = LiveSession(world, seed=0)
    yield session
    session.call(navigation.stop)


def run_until(live: LiveSession, done, max_steps: int) -> LiveState:
    """Step until ``done(state)`` or the mode leaves the controller; the last state."""
    state = live.snapshot()
    for _ in range(max_steps):
        state = live.call(lambda s: s.step_once())
        if done(state):
            break
    return state


def navigating(state: LiveState) -> bool:
    return state.mode == "navigate"


# ---------------------------------------------------------------- API errors


def test_navigate_to_an_unknown_node_is_404_naming_the_range(client: TestClient, world) -> None:
    response = client.post("/api/navigate", json={"node": 10_000})
    assert response.status_code == 404
    assert response.json()["detail"] == f"no node 10000; nodes are 0..{len(world.nodes) - 1}"
    assert client.post("/api/navigate", json={"node": -1}).status_code == 404


def test_navigate_to_an_unknown_room_is_404_naming_the_rooms(client: TestClient) -> None:
    response = client.post("/api/navigate", json={"room": "Kitchen"})
    assert response.status_code == 404
    assert response.json()["detail"] == "no room 'Kitchen' to go to; rooms are A, B, Lab"
    corridor = client.post("/api/navigate", json={"room": "South corridor"})
    assert corridor.status_code == 404


def test_navigate_to_an_unknown_landmark_is_404(client: TestClient) -> None:
    response = client.post("/api/navigate", json={"landmark": "9"})
    assert response.status_code == 404
    assert "landmarks are 1, 2, 3" in response.json()["detail"]


@pytest.mark.parametrize(
    "body",
    [{}, {"node": 3, "room": "A"}, {"action": "stop", "node": 3}, {"action": "fly"}, {"node": "x"}],
)
def test_malformed_navigate_bodies_are_422(client: TestClient, body: dict) -> None:
    response = client.post("/api/navigate", json=body)
    assert response.status_code == 422, response.text
    assert response.json()["detail"]


def test_recycle_at_an_unknown_position_is_422_naming_the_positions(client: TestClient) -> None:
    response = client.post("/api/recycle", json={"position": "Z"})
    assert response.status_code == 422
    assert response.json()["detail"] == "unknown trash-can position 'Z'; positions are A, B, C, D"
    assert client.app.state.live.mode == "manual"


# ---------------------------------------------------------------- API success


def test_belief_before_navigation_is_uniform(client: TestClient, world) -> None:
    response = client.get("/api/belief")
    assert response.status_code == 200
    body = response.json()
    n_states = 4 * len(world.nodes)
    assert body["n_states"] == n_states
    assert len(body["belief"]) == len(body["state_ids"]) == len(body["node"]) == n_states
    assert body["state_ids"][:5] == [0, 1, 2, 3, 4] and body["node"][4] == 1
    assert body["heading"][4:8] == [0, 1, 2, 3]
    assert math.isclose(sum(body["belief"]), 1.0, abs_tol=1e-9)
    assert math.isclose(body["entropy"], math.log2(n_states), rel_tol=1e-9)
    assert body["status"] == "idle"
    home = client.app.state.live.snapshot().true_pose
    assert body["true_state"]["node"] == world.nodes.nearest(home[:2])
    assert set(body["most_likely"]) == {"state", "node", "heading", "xy", "probability"}


def test_navigate_to_a_room_returns_the_plan_and_drives(client: TestClient, world) -> None:
    response = client.post("/api/navigate", json={"landmark": "3"})
    assert response.status_code == 200, response.text
    plan = response.json()
    goal = world.nodes.landmarks["3"]
    assert plan["status"] == "navigating" and plan["goal"] == goal
    assert plan["route"][0] == world.nodes.landmarks["1"] and plan["route"][-1] == goal
    assert plan["observations"] == "table1"  # no detector is promoted
    live: LiveSession = client.app.state.live
    assert live.mode == "navigate"
    before = live.snapshot().true_pose.copy()
    state = run_until(live, lambda s: False, 30)
    assert np.linalg.norm(state.true_pose[:2] - before[:2]) > 0.1
    robot = client.get("/api/robot")
    assert robot.status_code == 200 and robot.json()["mode"] == "navigate"
    belief = client.get("/api/belief").json()
    assert belief["status"] == "navigating" and belief["goal"] == goal
    assert belief["entropy"] < math.log2(belief["n_states"]) - 1  # it starts on odometry
    stopped = client.post("/api/navigate", json={"action": "stop"})
    assert stopped.status_code == 200 and stopped.json() == {"status": "stopped", "route": []}
    assert live.mode == "manual"
    live.call(lambda s: s.reset())
    after_reset = client.get("/api/belief").json()
    assert after_reset["status"] == "idle"
    assert math.isclose(after_reset["entropy"], math.log2(after_reset["n_states"]))


def test_kidnap_moves_the_robot_but_not_its_odometry(client: TestClient, world) -> None:
    live: LiveSession = client.app.state.live
    odometry = live.sim.odometric_pose.copy()
    response = client.post("/api/navigate", json={"action": "kidnap"})
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "kidnapped"
    np.testing.assert_allclose(live.sim.true_pose[:2], world.nodes.xy[body["node"]])
    np.testing.assert_array_equal(live.sim.odometric_pose, odometry)


def test_recycle_places_the_can_in_the_sim_and_starts_the_hunt(client: TestClient) -> None:
    live: LiveSession = client.app.state.live
    response = client.post("/api/recycle", json={"position": "C"})
    assert response.status_code == 200, response.text
    body = response.json()
    assert body == {"status": "hunting", "position": "C", "can_xy": [20.5, 11.5]}
    assert live.world.trash_can().position == "C" and live.sim.world is live.world
    assert live.mode == "recycle"
    # The simulator's obstacles moved with the can: a ray at C now hits it.
    can_segments = live.sim.drive.segments.a[-8:]
    assert np.linalg.norm(can_segments.mean(axis=0) - [20.5, 11.5]) < 0.1


# ---------------------------------------------------------------- runs in the live session


def test_navigate_from_node_1_to_node_3_arrives(live: LiveSession, world) -> None:
    goal = world.nodes.landmarks["3"]
    live.call(lambda s: navigation.start_navigation(s, goal))
    state = run_until(live, lambda s: not navigating(s), 2000)
    published = state.extras["navigation"]
    assert state.mode == "manual" and published["status"] == "arrived"
    assert np.linalg.norm(state.true_pose[:2] - world.nodes.xy[goal]) < 0.6
    assert published["most_likely"] // 4 == goal
    assert math.isclose(float(published["belief"].sum()), 1.0, abs_tol=1e-9)
    assert published["events"] >= 8  # one observation per node at least


def test_kidnap_spreads_the_belief_then_it_recovers(world) -> None:
    """A fixed seed from which it recovers: from some nodes the aliasing of the north
    and south corridors fools it for a whole route (see server.navigation.KIDNAP_PROB)."""
    live = LiveSession(world, seed=3)
    model = navigation.world_model(world)
    live.call(lambda s: navigation.start_navigation(s, world.nodes.landmarks["3"]))
    state = run_until(live, lambda s: not navigating(s), 2000)
    before = state.extras["navigation"]
    kidnapped = live.call(lambda s: navigation.kidnap(s, np.random.default_rng(3)))
    live.call(lambda s: navigation.start_navigation(s, world.nodes.landmarks["1"]))
    events, entropies, recovered = before["events"], [], False
    for _ in range(3000):
        state = live.call(lambda s: s.step_once())
        published = state.extras["navigation"]
        if published["events"] == events:
            continue
        events = published["events"]
        entropies.append(published["entropy"])
        truth = true_state(model, state.true_pose)
        if len(entropies) > 1 and published["most_likely"] // 4 == truth // 4:
            recovered = True
            break
    assert kidnapped["node"] != before["most_likely"] // 4
    assert max(entropies) > before["entropy"] + 1.0  # the observations contradict the belief
    live.call(navigation.stop)
    assert recovered, "the most likely node never became the true node again"
    assert entropies[-1] < max(entropies) - 1.0


def test_a_hunt_from_the_lab_finds_the_can_at_a(live: LiveSession) -> None:
    live.call(lambda s: s.sim.teleport(np.array([*s.world.starts["lab"].as_array()])))
    live.call(lambda s: navigation.start_recycle(s, "A"))
    state = run_until(live, lambda s: s.mode != "recycle", 4000)
    published = state.extras["recycle"]
    assert published["status"] == "found" and published["found"]
    assert published["distance_m"] <= navigation.VERY_NEAR_M


def test_stop_ends_the_worker_and_keeps_the_belief(live: LiveSession, world) -> None:
    live.call(lambda s: navigation.start_navigation(s, world.nodes.landmarks["3"]))
    run_until(live, lambda s: False, 20)
    controller = live.controller
    live.call(navigation.stop)
    assert live.mode == "manual" and live.extras["navigation"]["status"] == "stopped"
    controller._bridge._thread.join(2.0)  # noqa: SLF001 - the worker must unwind
    assert not controller._bridge._thread.is_alive()  # noqa: SLF001
    kept = navigation.current_belief(live, navigation.world_model(world))
    np.testing.assert_array_equal(kept, live.extras["navigation"]["belief"])


# ---------------------------------------------------------------- the scene


@pytest.fixture
def scene(live: LiveSession) -> Iterator[SceneAdapter]:
    with SceneAdapter(live, port=0) as adapter:
        yield adapter


def test_the_belief_bars_follow_the_belief(scene: SceneAdapter, live: LiveSession, world) -> None:
    panels = scene.navigation
    assert panels is not None
    bars = panels.belief.bars
    n_states = 4 * len(world.nodes)
    assert bars.batched_positions.shape == (n_states, 3)
    # Uniform over 1,312 states: a flat field of slivers, not a forest of full bars.
    uniform_height = MAX_BAR_M / FULL_BAR_P / n_states
    np.testing.assert_allclose(bars.batched_scales[:, 2], uniform_height, rtol=1e-5)
    live.call(lambda s: navigation.start_navigation(s, world.nodes.landmarks["3"]))
    state = run_until(live, lambda s: s.extras["navigation"]["events"] >= 3, 400)
    scene.render(live.snapshot())
    belief = state.extras["navigation"]["belief"]
    heights = bars.batched_scales[:, 2]
    np.testing.assert_allclose(heights, bar_heights(belief), rtol=1e-6)
    # Heights are proportional to probability up to FULL_BAR_P, then capped.
    between = (belief * MAX_BAR_M / FULL_BAR_P > MIN_BAR_M) & (belief < FULL_BAR_P)
    np.testing.assert_allclose(heights[between], belief[between] * MAX_BAR_M / FULL_BAR_P,
                               rtol=1e-5)  # fmt: skip
    assert heights.max() == pytest.approx(MAX_BAR_M)  # the belief is confident after 3 events
    np.testing.assert_allclose(bars.batched_positions[:, 2], heights / 2, rtol=1e-6)
    best = int(np.argmax(belief))
    assert tuple(panels.belief.most_likely.position[:2]) == pytest.approx(
        tuple(world.nodes.xy[best // 4])
    )
    assert "Entropy:" in panels.navigate.status.content


def test_navigate_panel_buttons_queue_commands(
    scene: SceneAdapter, live: LiveSession, world
) -> None:
    panel = scene.navigation.navigate
    panel.goal.value = "Room Lab"
    panel.go.value = True  # pressing a button runs its callbacks on this thread
    assert live.mode == "navigate" and live.controller.goal_node == world.nodes.landmarks["Lab"]
    panel.stop.value = True
    assert live.mode == "manual"
    before = live.sim.true_pose.copy()
    panel.kidnap.value = True
    assert np.linalg.norm(live.sim.true_pose[:2] - before[:2]) >= 3.0


def test_a_click_near_a_node_goes_there(scene: SceneAdapter, live: LiveSession, world) -> None:
    panel = scene.navigation.navigate
    x, y = world.nodes.xy[world.nodes.landmarks["6"]]
    origin, direction = (x - 2.0, y - 1.0, 10.0), (0.2, 0.1, -1.0)  # meets z = 0 at the node
    np.testing.assert_allclose(floor_point(origin, direction), (x, y))
    assert panel.click(origin, direction) == world.nodes.landmarks["6"]
    assert live.controller.goal_node == world.nodes.landmarks["6"]
    assert panel.click((0.0, 0.0, 10.0), (0.0, 0.0, 1.0)) is None  # up into the sky
    assert floor_point((0.0, 0.0, 5.0), (1.0, 0.0, 0.0)) is None


def test_recycle_panel_moves_the_can_and_reports_found(
    scene: SceneAdapter, live: LiveSession
) -> None:
    panel = scene.navigation.recycle
    live.call(lambda s: s.sim.teleport(np.array([21.0, 7.0, 0.0])))  # 1 m from A, facing it
    panel.position.value = "A"
    panel.start.value = True
    assert live.mode == "recycle"
    run_until(live, lambda s: s.mode != "recycle", 400)
    scene.render(live.snapshot())
    assert "Found" in panel.status.content
    panel.position.value = "D"
    panel.start.value = True
    scene.render(live.snapshot())
    can = scene.world_nodes["/world/trash_cans/yellow_can"]
    assert tuple(can.position[:2]) == pytest.approx((29.5, 7.5))
