"""``/api/robot``: the state, the commands and their effect on the live session, bad input.

The live session is not started (``start_sim=False``): it steps only on a ``step``
command, so every test is deterministic.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from core.labels import DIRECTIONS, FEATURES
from server.app import create_app
from server.live import MAX_SPEED, MAX_TURN_RATE, LiveSession
from server.settings import Settings


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    app = create_app(
        Settings(db_url=f"sqlite:///{tmp_path / 'p.sqlite'}", viser=False, start_sim=False)
    )
    with TestClient(app) as test_client:
        yield test_client


def live_of(client: TestClient) -> LiveSession:
    return client.app.state.live


def command(client: TestClient, **body: object) -> dict:
    response = client.post("/api/robot/command", json=body)
    assert response.status_code == 200, response.text
    return response.json()


def steps(client: TestClient, n: int) -> dict:
    for _ in range(n):
        body = command(client, action="step")
    return body


def assert_still_steps(client: TestClient) -> None:
    before = live_of(client).snapshot().step
    assert command(client, action="step")["step"] == before + 1


def test_get_robot_reports_the_live_state(client: TestClient) -> None:
    response = client.get("/api/robot")
    assert response.status_code == 200
    body = response.json()
    state = live_of(client).snapshot()
    assert body["step"] == 0 and body["seed"] == 0
    x, y, theta = state.true_pose.tolist()
    assert body["true_pose"] == {"x": x, "y": y, "theta": theta}
    assert set(body["odometric_pose"]) == {"x", "y", "theta"}
    assert len(body["sonar"]) == 16 and len(body["specular"]) == 16 and len(body["bumpers"]) == 8
    assert body["sonar"] == pytest.approx(state.sonar.tolist())
    assert list(body["oracle"]) == list(DIRECTIONS)
    assert body["oracle"] == {d: FEATURES[k] for d, k in zip(DIRECTIONS, state.oracle, strict=True)}
    grid = state.grid
    assert body["grid"]["occupied_cells"] == int((1 / (1 + np.exp(-grid)) > 0.7).sum())
    assert body["grid"]["free_cells"] == int((1 / (1 + np.exp(-grid)) < 0.3).sum())
    assert body["grid"]["mean_logodds"] == pytest.approx(float(grid.mean()))
    assert body["mode"] == "manual" and body["paused"] is False
    assert body["rate_hz"] == 10.0 and body["achieved_hz"] == 0.0


def test_drive_moves_the_robot_forward(client: TestClient) -> None:
    start = live_of(client).snapshot().true_pose.copy()
    body = command(client, action="drive", v=0.4, omega=0.0)
    assert body["velocity"] == {"v": 0.4, "omega": 0.0}
    assert body["mode"] == "manual"
    assert live_of(client).velocity == (0.4, 0.0)
    body = steps(client, 5)
    assert body["step"] == 5
    heading = np.array([np.cos(start[2]), np.sin(start[2])])
    travelled = (live_of(client).snapshot().true_pose[:2] - start[:2]) @ heading
    assert travelled > 0.05


def test_stop_halts_the_robot(client: TestClient) -> None:
    command(client, action="drive", v=0.4, omega=0.5)
    steps(client, 3)
    body = command(client, action="stop")
    assert body["velocity"] == {"v": 0.0, "omega": 0.0}
    before = live_of(client).snapshot().true_pose.copy()
    steps(client, 3)
    after = live_of(client).snapshot().true_pose
    assert np.linalg.norm(after[:2] - before[:2]) < 0.01


def test_wander_drives_by_itself(client: TestClient) -> None:
    body = command(client, action="wander")
    assert body["mode"] == "wander"
    assert live_of(client).mode == "wander"
    start = live_of(client).snapshot().true_pose.copy()
    steps(client, 10)
    assert np.linalg.norm(live_of(client).snapshot().true_pose[:2] - start[:2]) > 0.05


def test_pause_and_resume(client: TestClient) -> None:
    assert command(client, action="pause")["paused"] is True
    assert live_of(client).paused is True
    assert command(client, action="step")["step"] == 1  # stepping by hand works while paused
    assert command(client, action="resume")["paused"] is False
    assert live_of(client).paused is False


def test_reset_with_and_without_a_seed(client: TestClient) -> None:
    steps(client, 4)
    body = command(client, action="reset", seed=7)
    assert body["step"] == 0 and body["seed"] == 7
    assert live_of(client).seed == 7
    steps(client, 2)
    body = command(client, action="reset", seed=None)
    assert body["step"] == 0 and body["seed"] == 7


def test_rate_sets_the_step_rate(client: TestClient) -> None:
    assert command(client, action="rate", hz=20.0)["rate_hz"] == 20.0
    assert live_of(client).rate_hz == 20.0


def post_raw(client: TestClient, raw: str):
    return client.post(
        "/api/robot/command", content=raw, headers={"content-type": "application/json"}
    )


@pytest.mark.parametrize("raw", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_speed_is_422(client: TestClient, raw: str) -> None:
    response = post_raw(client, f'{{"action":"drive","v":{raw},"omega":0}}')
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert "v:" in detail and "finite" in detail
    assert live_of(client).velocity == (0.0, 0.0)
    assert_still_steps(client)


def test_non_finite_turn_rate_is_422(client: TestClient) -> None:
    response = post_raw(client, '{"action":"drive","v":0.1,"omega":NaN}')
    assert response.status_code == 422
    assert "omega" in response.json()["detail"]
    assert_still_steps(client)


@pytest.mark.parametrize(
    ("body", "field", "limit"),
    [
        ({"v": 1e6, "omega": 0.0}, "v", MAX_SPEED),
        ({"v": -0.61, "omega": 0.0}, "v", MAX_SPEED),
        ({"v": 0.1, "omega": 100.0}, "omega", MAX_TURN_RATE),
    ],
)
def test_absurd_speed_is_422_naming_field_and_limit(
    client: TestClient, body: dict, field: str, limit: float
) -> None:
    response = client.post("/api/robot/command", json={"action": "drive", **body})
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert f"{field}:" in detail and str(limit) in detail
    assert live_of(client).velocity == (0.0, 0.0)
    assert_still_steps(client)


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ({"action": "fly"}, ["fly", "drive", "wander"]),
        ({"v": 0.1}, ["action"]),
        ({"action": "drive", "v": 0.1}, ["omega", "Field required"]),
        ({"action": "stop", "now": True}, ["now"]),
        ({"action": "rate", "hz": 0.0}, ["hz", "0.5"]),
        ({"action": "reset", "seed": -1}, ["seed"]),
        ({"action": "drive", "v": "fast", "omega": 0}, ["v"]),
    ],
)
def test_bad_command_is_422_saying_what(client: TestClient, body: dict, words: list[str]) -> None:
    response = client.post("/api/robot/command", json=body)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert isinstance(detail, str)
    for word in words:
        assert word in detail
    assert_still_steps(client)


def test_body_that_is_not_json_is_422(client: TestClient) -> None:
    response = post_raw(client, "drive please")
    assert response.status_code == 422
    assert "JSON" in response.json()["detail"]
    assert_still_steps(client)
