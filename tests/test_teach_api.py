"""Teaching over HTTP: tasks, rewards (and their error paths), undo, views, restarts, and
the live view database's layout (with the views ahead, memoised per process).

The live session is not started (``start_sim=False``): it steps only when a test says so.
Where a test needs known active fields it installs a stub in place of the controller
(``TeachingService.controller`` is what a signal reads its ``(s, s', terminal)`` from).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine

import server.teaching as server_teaching
from core.views.capture import CaptureSet, capture_grid, stored_view_layout
from core.views.estimates import CaptureEstimates
from core.views.posediff import MIN_INLIERS, PoseDiff, extract_features, pose_difference
from core.world import load_world
from core.world.model import World, map_digest
from server.app import create_app
from server.settings import Settings
from server.teach_controller import TeachController, lag_steps
from server.teaching import (
    EXTRAS_KEY,
    MODE,
    TaskInfo,
    TeachConfig,
    TeachingService,
    view_layout,
)
from storage.db import make_engine, session_factory, transaction
from storage.migrate import upgrade
from storage.repositories import get_or_create_map

TASK = "Room A"
URL_TASK = "Room%20A"


class StubFields:
    """Stands in for the teaching controller: fixed active fields (view positions); it
    drives the robot nowhere."""

    task = TaskInfo(-1, "(stub)", None)
    epsilon = 0.99

    def __init__(self, active: list[int], next_active: list[int], terminal: bool = False):
        self._fields = (np.array(active), np.array(next_active), terminal)

    def fields(self) -> tuple[np.ndarray, np.ndarray, bool]:
        return self._fields

    def act(self, session: object, obs: object) -> tuple[float, float]:
        return 0.0, 0.0


def drive_with(teaching: TeachingService, stub: StubFields) -> None:
    """Make ``stub`` the teaching controller driving the live robot: a signal reads the
    fields of the controller that drives (the live session is not stepping in these tests)."""
    teaching.controller = stub
    teaching.live.call(lambda s: s.set_controller(MODE, stub))


def make_client(db_path: Path) -> TestClient:
    settings = Settings(db_url=f"sqlite:///{db_path}", viser=False, start_sim=False)
    return TestClient(create_app(settings))


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with make_client(tmp_path / "p.sqlite") as test_client:
        yield test_client


@pytest.fixture
def task_client(client: TestClient) -> TestClient:
    assert client.post("/api/tasks", json={"name": TASK}).status_code == 201
    return client


def teaching_of(client: TestClient) -> TeachingService:
    return client.app.state.teaching


def values_of(client: TestClient, task: str = TASK) -> np.ndarray:
    body = client.get("/api/views").json()
    return np.array([item["values"][task] for item in body["items"]])


def events_of(client: TestClient, task: str = URL_TASK) -> list[dict]:
    response = client.get(f"/api/tasks/{task}/events")
    assert response.status_code == 200
    return response.json()


# ---------------------------------------------------------------- tasks


def test_create_and_list_tasks(client: TestClient) -> None:
    assert client.get("/api/tasks").json() == []
    response = client.post("/api/tasks", json={"name": "  Room A "})
    assert response.status_code == 201
    body = response.json()
    assert body["name"] == "Room A" and body["running"] is False
    assert [t["name"] for t in client.get("/api/tasks").json()] == ["Room A"]
    values = values_of(client)
    assert values.shape == (43,) and np.all(np.abs(values) <= 1e-7)


def test_duplicate_task_is_409_and_stores_nothing(task_client: TestClient) -> None:
    response = task_client.post("/api/tasks", json={"name": TASK})
    assert response.status_code == 409
    assert "already exists" in response.json()["detail"]
    assert len(task_client.get("/api/tasks").json()) == 1


@pytest.mark.parametrize("name", ["", "   "])
def test_empty_task_name_is_422(client: TestClient, name: str) -> None:
    response = client.post("/api/tasks", json={"name": name})
    assert response.status_code == 422
    assert response.json()["detail"].startswith("body.name:")
    assert client.get("/api/tasks").json() == []


@pytest.mark.parametrize("name", ["Room A/B", "/", "tab\there", "new\nline"])
def test_a_task_name_that_cannot_be_a_path_segment_is_422(client: TestClient, name: str) -> None:
    """``/`` splits ``/api/teach/{task}/...`` even as ``%2F``: such a task could be created
    and then never taught."""
    response = client.post("/api/tasks", json={"name": name})
    assert response.status_code == 422
    assert response.json()["detail"].startswith("name: a task name must not hold '/'")
    assert client.get("/api/tasks").json() == []


def test_a_task_name_with_url_characters_is_taught_through_its_escaped_path(
    client: TestClient,
) -> None:
    from urllib.parse import quote

    name = "50% of Room B? #2"
    assert client.post("/api/tasks", json={"name": name}).status_code == 201
    drive_with(teaching_of(client), StubFields([3], [3]))
    path = quote(name, safe="")
    event = client.post(f"/api/teach/{path}/reward", json={"value": 1.0})
    assert event.status_code == 200 and event.json()["task"] == name
    assert [e["id"] for e in events_of(client, path)] == [event.json()["id"]]
    assert values_of(client, name)[3] > 0.5


def _value_rows(client: TestClient, task_id: int) -> int:
    from sqlalchemy import func, select

    from storage.models import ViewValue

    with transaction(teaching_of(client).sessions) as session:
        query = select(func.count()).select_from(ViewValue).where(ViewValue.task_id == task_id)
        return int(session.scalar(query))


def test_a_rename_keeps_the_values_and_the_events(task_client: TestClient) -> None:
    drive_with(teaching_of(task_client), StubFields([2], [2]))
    event = task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 2.0}).json()
    before = values_of(task_client)
    response = task_client.patch(f"/api/tasks/{URL_TASK}", json={"name": " Room  B "})
    assert response.status_code == 200
    assert response.json()["name"] == "Room  B" and response.json()["running"] is False
    assert [t["name"] for t in task_client.get("/api/tasks").json()] == ["Room  B"]
    np.testing.assert_array_equal(values_of(task_client, "Room  B"), before)
    moved = events_of(task_client, "Room%20%20B")
    assert [e["id"] for e in moved] == [event["id"]] and moved[0]["task"] == "Room  B"
    assert task_client.get(f"/api/tasks/{URL_TASK}/events").status_code == 404
    same = task_client.patch("/api/tasks/Room%20%20B", json={"name": "Room  B"})
    assert same.status_code == 200 and same.json()["id"] == response.json()["id"]


@pytest.mark.parametrize(
    ("body", "status", "detail"),
    [
        ({"name": "Lab"}, 409, "a task named 'Lab' already exists"),
        ({"name": "  "}, 422, "body.name:"),
        ({"name": "a/b"}, 422, "name: a task name must not hold '/'"),
        ({"name": "x" * 65}, 422, "body.name:"),
        ({"name": "B", "extra": 1}, 422, "body.extra:"),
    ],
)
def test_a_refused_rename_changes_nothing(
    task_client: TestClient, body: dict, status: int, detail: str
) -> None:
    assert task_client.post("/api/tasks", json={"name": "Lab"}).status_code == 201
    response = task_client.patch(f"/api/tasks/{URL_TASK}", json=body)
    assert response.status_code == status
    assert response.json()["detail"].startswith(detail)
    assert [t["name"] for t in task_client.get("/api/tasks").json()] == [TASK, "Lab"]


def test_renaming_an_unknown_task_is_404(client: TestClient) -> None:
    response = client.patch("/api/tasks/nobody", json={"name": "B"})
    assert response.status_code == 404 and "no task named 'nobody'" in response.json()["detail"]
    assert client.get("/api/tasks").json() == []


def test_a_task_never_taught_is_deleted_with_its_values(task_client: TestClient) -> None:
    task_id = task_client.get("/api/tasks").json()[0]["id"]
    assert _value_rows(task_client, task_id) == 43
    response = task_client.delete(f"/api/tasks/{URL_TASK}")
    assert response.status_code == 204 and response.content == b""
    assert task_client.get("/api/tasks").json() == []
    assert _value_rows(task_client, task_id) == 0
    views = task_client.get("/api/views").json()["items"]
    assert all(TASK not in item["values"] for item in views)
    assert task_client.delete(f"/api/tasks/{URL_TASK}").status_code == 404
    again = task_client.post("/api/tasks", json={"name": TASK})  # the name is free again
    assert again.status_code == 201
    assert _value_rows(task_client, again.json()["id"]) == 43


def test_a_taught_task_is_not_deleted(task_client: TestClient) -> None:
    drive_with(teaching_of(task_client), StubFields([1], [1]))
    task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 1.0})
    task_client.post(f"/api/teach/{URL_TASK}/undo")  # undone, but still in the log
    values = values_of(task_client)
    response = task_client.delete(f"/api/tasks/{URL_TASK}")
    assert response.status_code == 409
    assert response.json()["detail"] == (
        "task 'Room A' has 2 teacher events, an append-only log that is never deleted; "
        "rename the task instead"
    )
    assert [e["kind"] for e in events_of(task_client)] == ["reward", "undo"]
    np.testing.assert_array_equal(values_of(task_client), values)


class DeletingFields(StubFields):
    """Deletes the task while the signal waits for the robot's fields (another request's
    delete, landing at the worst moment)."""

    def __init__(self, teaching: TeachingService, task: str) -> None:
        super().__init__([1], [1])
        self.teaching, self.task_name = teaching, task

    def fields(self) -> tuple[np.ndarray, np.ndarray, bool]:
        self.teaching.delete_task(self.task_name)
        return super().fields()


def test_a_signal_for_a_task_deleted_meanwhile_is_404_and_stores_nothing(
    task_client: TestClient,
) -> None:
    teaching = teaching_of(task_client)
    task_id = task_client.get("/api/tasks").json()[0]["id"]
    drive_with(teaching, DeletingFields(teaching, TASK))
    response = task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 1.0})
    assert response.status_code == 404 and "no task named 'Room A'" in response.json()["detail"]
    assert task_client.get("/api/tasks").json() == []
    assert _value_rows(task_client, task_id) == 0  # not re-created for the deleted task


def test_a_task_whose_start_is_not_applied_yet_is_not_deleted(task_client: TestClient) -> None:
    """A start is queued for the simulation thread; a delete in between would have left the
    new controller driving a deleted task."""
    import threading

    teaching, live = teaching_of(task_client), task_client.app.state.live
    live.start()
    try:
        gate = threading.Event()
        live.submit(lambda s: gate.wait(10))  # the simulation thread is busy meanwhile
        started = teaching.start(TASK)
        refused = task_client.delete(f"/api/tasks/{URL_TASK}")
        gate.set()
        started.result(10)
    finally:
        live.stop()
    assert refused.status_code == 409
    assert refused.json()["detail"] == "task 'Room A' is driving the robot: stop it first"
    assert live.snapshot().mode == MODE
    task_client.post(f"/api/teach/{URL_TASK}/stop")
    assert task_client.delete(f"/api/tasks/{URL_TASK}").status_code == 204


def test_the_running_task_is_not_deleted_and_is_renamed_running(
    task_client: TestClient,
) -> None:
    teaching, live, _, controller = _started_controller(task_client)
    response = task_client.delete(f"/api/tasks/{URL_TASK}")
    assert response.status_code == 409
    assert response.json()["detail"] == "task 'Room A' is driving the robot: stop it first"
    renamed = task_client.patch(f"/api/tasks/{URL_TASK}", json={"name": "Room B"})
    assert renamed.status_code == 200 and renamed.json()["running"] is True
    assert teaching.controller is controller and controller.task.name == "Room B"
    assert [t["running"] for t in task_client.get("/api/tasks").json()] == [True]
    assert task_client.post("/api/teach/Room%20B/stop").status_code == 200
    live.step_once()
    assert task_client.delete("/api/tasks/Room%20B").status_code == 204


# ---------------------------------------------------------------- reward error paths


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ('{"value": NaN}', "finite"),
        ('{"value": Infinity}', "finite"),
        ('{"value": -Infinity}', "finite"),
        ('{"value": 11}', "less than or equal to 10"),
        ('{"value": 1e308}', "less than or equal to 10"),
        ('{"value": -3}', "greater than or equal to 0"),
        ('{"value": "lots"}', "valid number"),
        ('{"value": "2"}', "valid number"),  # a number, not a string of one
        ('{"value": true}', "valid number"),  # nor a boolean taken for 1
    ],
)
@pytest.mark.parametrize("kind", ["reward", "punish"])
def test_bad_signal_is_422_and_changes_nothing(
    task_client: TestClient, kind: str, raw: str, message: str
) -> None:
    drive_with(teaching_of(task_client), StubFields([0, 1], [1, 2]))
    before = values_of(task_client)
    response = task_client.post(
        f"/api/teach/{URL_TASK}/{kind}", content=raw, headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert detail.startswith("body.value:") and message in detail
    np.testing.assert_array_equal(values_of(task_client), before)
    assert events_of(task_client) == []


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("post", "/api/teach/Nobody/reward"),
        ("post", "/api/teach/Nobody/punish"),
        ("post", "/api/teach/Nobody/undo"),
        ("post", "/api/teach/Nobody/start"),
        ("post", "/api/teach/Nobody/stop"),
        ("get", "/api/tasks/Nobody/goal-views"),
        ("get", "/api/tasks/Nobody/events"),
    ],
)
def test_unknown_task_is_404(task_client: TestClient, method: str, path: str) -> None:
    before = values_of(task_client)
    kwargs = {"json": {"value": 1.0}} if path.endswith(("reward", "punish")) else {}
    response = getattr(task_client, method)(path, **kwargs)
    assert response.status_code == 404
    assert response.json()["detail"] == "no task named 'Nobody'"
    np.testing.assert_array_equal(values_of(task_client), before)
    assert events_of(task_client) == []


# ---------------------------------------------------------------- TD learning and undo


def test_reward_changes_the_active_views_by_the_td_amount(task_client: TestClient) -> None:
    drive_with(teaching_of(task_client), StubFields([3, 5, 8], [8, 13]))
    v = values_of(task_client)
    response = task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 3.0})
    assert response.status_code == 200, response.text
    # Equation (5) by hand: alpha = gamma = 0.9, V(s') the mean over s' (before the update).
    target = 3.0 + 0.9 * (v[8] + v[13]) / 2.0
    expected = v.copy()
    for i in (3, 5, 8):
        expected[i] = 0.1 * v[i] + 0.9 * target
    after = values_of(task_client)
    np.testing.assert_allclose(after, expected, rtol=0, atol=1e-12)
    assert after[3] == pytest.approx(2.7, abs=1e-6)

    event = response.json()
    ids = [item["id"] for item in task_client.get("/api/views").json()["items"]]
    assert event["kind"] == "reward" and event["signal"] == 3.0 and event["task"] == TASK
    assert event["view_ids"] == [ids[3], ids[5], ids[8]]
    assert event["values_before"] == pytest.approx([v[3], v[5], v[8]], abs=1e-15)
    assert event["values_after"] == pytest.approx([expected[3], expected[5], expected[8]])
    assert events_of(task_client) == [event]


def test_punish_is_a_negative_reward(task_client: TestClient) -> None:
    drive_with(teaching_of(task_client), StubFields([2], [], terminal=True))
    v = values_of(task_client)
    event = task_client.post(f"/api/teach/{URL_TASK}/punish", json={"value": 1.0}).json()
    assert event["kind"] == "punish" and event["signal"] == -1.0
    assert values_of(task_client)[2] == pytest.approx(0.1 * v[2] - 0.9, abs=1e-12)


def test_undo_restores_the_values_and_is_an_event(task_client: TestClient) -> None:
    teaching = teaching_of(task_client)
    start = values_of(task_client)
    drive_with(teaching, StubFields([1, 2], [2]))
    first = task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 2.0}).json()
    after_first = values_of(task_client)
    drive_with(teaching, StubFields([2, 4], [4]))
    second = task_client.post(f"/api/teach/{URL_TASK}/punish", json={"value": 1.0}).json()

    undo = task_client.post(f"/api/teach/{URL_TASK}/undo")
    assert undo.status_code == 200
    body = undo.json()
    assert body["kind"] == "undo" and body["reverts_event_id"] == second["id"]
    assert body["signal"] == 0.0 and body["view_ids"] == second["view_ids"]
    assert body["values_after"] == second["values_before"]
    np.testing.assert_array_equal(values_of(task_client), after_first)

    again = task_client.post(f"/api/teach/{URL_TASK}/undo").json()
    assert again["reverts_event_id"] == first["id"]
    np.testing.assert_array_equal(values_of(task_client), start)

    nothing = task_client.post(f"/api/teach/{URL_TASK}/undo")
    assert nothing.status_code == 409 and "nothing to undo" in nothing.json()["detail"]
    kinds = [e["kind"] for e in events_of(task_client)]
    assert kinds == ["reward", "punish", "undo", "undo"]


def test_events_limit_gives_the_newest_oldest_first_and_counts_them_all(
    task_client: TestClient,
) -> None:
    drive_with(teaching_of(task_client), StubFields([1], [1]))
    for size in (1.0, 2.0, 3.0):
        task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": size})
    task_client.post(f"/api/teach/{URL_TASK}/undo")
    every = events_of(task_client)
    assert [e["kind"] for e in every] == ["reward", "reward", "reward", "undo"]

    response = task_client.get(f"/api/tasks/{URL_TASK}/events", params={"limit": 2})
    assert response.status_code == 200
    assert response.json() == every[-2:]  # the newest two, oldest first
    assert response.headers["x-total-count"] == "4"
    assert task_client.get(f"/api/tasks/{URL_TASK}/events", params={"limit": 9}).json() == every

    for bad in (0, -1, "two", 10_001):
        refused = task_client.get(f"/api/tasks/{URL_TASK}/events", params={"limit": bad})
        assert refused.status_code == 422
        assert refused.json()["detail"].startswith("query.limit: ")


def test_goal_views_are_the_highest_valued(task_client: TestClient) -> None:
    drive_with(teaching_of(task_client), StubFields([7], [], terminal=True))
    task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 3.0})
    items = task_client.get("/api/views").json()["items"]
    goal = task_client.get(f"/api/tasks/{URL_TASK}/goal-views", params={"limit": 2}).json()
    assert goal["task"] == TASK and len(goal["items"]) == 2
    assert goal["items"][0]["id"] == items[7]["id"]
    assert goal["items"][0]["value"] == pytest.approx(2.7, abs=1e-6)
    png = task_client.get(goal["items"][0]["png"])
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png.content.startswith(b"\x89PNG")
    assert task_client.get("/api/views/999999.png").status_code == 404


# ---------------------------------------------------------------- restart


def test_a_restarted_server_resumes_values_and_events(tmp_path: Path) -> None:
    db = tmp_path / "shared.sqlite"
    with make_client(db) as first:
        first.post("/api/tasks", json={"name": TASK})
        drive_with(teaching_of(first), StubFields([0, 4], [4, 9]))
        event = first.post(f"/api/teach/{URL_TASK}/reward", json={"value": 1.5}).json()
        values = values_of(first)
        view_ids = [item["id"] for item in first.get("/api/views").json()["items"]]
    with make_client(db) as second:
        assert [t["name"] for t in second.get("/api/tasks").json()] == [TASK]
        assert [item["id"] for item in second.get("/api/views").json()["items"]] == view_ids
        np.testing.assert_array_equal(values_of(second), values)
        assert events_of(second) == [event]
        undo = second.post(f"/api/teach/{URL_TASK}/undo").json()
        assert undo["reverts_event_id"] == event["id"]
        assert values_of(second)[0] == pytest.approx(event["values_before"][0], abs=0)


# ---------------------------------------------------------------- the controller


def test_the_controller_steps_and_publishes_feasible_views(task_client: TestClient) -> None:
    live = task_client.app.state.live
    response = task_client.post(f"/api/teach/{URL_TASK}/start")
    assert response.status_code == 200
    assert response.json() == {"task": TASK, "mode": MODE, "epsilon": 0.99}
    assert task_client.get("/api/tasks").json()[0]["running"] is True
    start = live.snapshot().odometric_pose.copy()
    for _ in range(40):
        state = live.step_once()
    assert state.mode == MODE
    shown = state.extras[EXTRAS_KEY]
    ids = {item["id"] for item in task_client.get("/api/views").json()["items"]}
    assert shown["task"] == TASK and shown["decisions"] >= 1
    assert set(shown["feasible"]) <= ids
    assert shown["target"] is None or shown["target"] in shown["feasible"]
    assert not np.allclose(state.odometric_pose, start)
    views = task_client.get("/api/views").json()
    assert views["feasible"] == list(shown["feasible"]) and views["target"] == shown["target"]

    stopped = task_client.post(f"/api/teach/{URL_TASK}/stop").json()
    assert stopped["mode"] == "manual"
    assert EXTRAS_KEY not in live.snapshot().extras


def test_navigation_stop_leaves_teaching_running(task_client: TestClient) -> None:
    """Stop on the Navigate panel (or its API) ends navigation, not the teacher's run."""
    live = task_client.app.state.live
    assert task_client.post(f"/api/teach/{URL_TASK}/start").status_code == 200
    live.step_once()  # the first scan starts
    response = task_client.post("/api/navigate", json={"action": "stop"})
    assert response.status_code == 409
    assert "'teach'" in response.json()["detail"] and "/api/teach/" in response.json()["detail"]
    for _ in range(lag_steps(teaching_of(task_client).config.scan_lag_s, live.rate_hz)):
        state = live.step_once()
    assert state.mode == MODE and EXTRAS_KEY in state.extras  # still teaching: it decided
    assert task_client.post(f"/api/teach/{URL_TASK}/stop").json()["mode"] == "manual"
    assert task_client.post("/api/navigate", json={"action": "stop"}).json()["status"] == "stopped"


def test_the_controller_sees_the_view_it_stands_on(task_client: TestClient) -> None:
    """Standing on a stored view, the robot finds it feasible: an active field of its state."""
    teaching = teaching_of(task_client)
    views = teaching.views()
    live = task_client.app.state.live
    pose = views.poses[0].copy()
    live.call(lambda s: setattr(s.sim, "true_pose", pose))  # test-only: put the robot there
    task_client.post(f"/api/teach/{URL_TASK}/start")
    state = live.step_once()  # the scan starts from here; the robot stands until it is in
    assert EXTRAS_KEY not in state.extras
    for _ in range(lag_steps(teaching.config.scan_lag_s, live.rate_hz)):
        assert np.allclose(state.true_pose, pose)  # standing while the first scan runs
        state = live.step_once()
    shown = state.extras[EXTRAS_KEY]
    assert int(views.ids[0]) in shown["feasible"]
    fields = teaching.controller.fields()
    assert fields is not None and 0 in fields[0].tolist()


def test_the_scan_lag_is_simulated_time() -> None:
    assert [lag_steps(0.2, hz) for hz in (0.5, 10.0, 50.0)] == [1, 2, 10]
    assert lag_steps(0.0, 10.0) == 0  # the scan inside the step


def test_at_50_hz_the_first_decision_comes_ten_steps_after_its_panorama(
    task_client: TestClient,
) -> None:
    live = task_client.app.state.live
    live.set_rate(50.0)
    task_client.post(f"/api/teach/{URL_TASK}/start")
    shown = [EXTRAS_KEY in live.step_once().extras for _ in range(12)]
    assert shown == [False] * 10 + [True, True]


def _started_controller(task_client: TestClient):
    """Start teaching the task and step once: (teaching service, live session, stored views,
    the controller)."""
    teaching = teaching_of(task_client)
    live = task_client.app.state.live
    task_client.post(f"/api/teach/{URL_TASK}/start")
    live.step_once()
    return teaching, live, teaching.views(), teaching.controller


def test_start_takes_the_exploration_and_refuses_one_out_of_range(
    task_client: TestClient,
) -> None:
    live = task_client.app.state.live
    for body in ({"epsilon": 1.5}, {"epsilon": -0.1}, {"epsilon": "0.5"}, {"eps": 0.1}):
        response = task_client.post(f"/api/teach/{URL_TASK}/start", json=body)
        assert response.status_code == 422, body
        assert response.json()["detail"].startswith("body.eps")
        assert live.snapshot().mode == "manual" and teaching_of(task_client).controller is None
    default = task_client.post(f"/api/teach/{URL_TASK}/start")  # no body: the paper's 0.99
    assert default.status_code == 200 and default.json()["epsilon"] == pytest.approx(0.99)
    greedy = task_client.post(f"/api/teach/{URL_TASK}/start", json={"epsilon": 0})
    assert greedy.status_code == 200
    assert greedy.json() == {"task": TASK, "mode": MODE, "epsilon": 0.0}
    controller = teaching_of(task_client).controller
    controller.decisions = 1000  # no decay brings it back
    assert controller.epsilon == 0.0
    assert [(t["running"], t["epsilon"]) for t in task_client.get("/api/tasks").json()] == [
        (True, 0.0)
    ]
    stopped = task_client.post(f"/api/teach/{URL_TASK}/stop").json()
    assert stopped == {"task": TASK, "mode": "manual", "epsilon": None}
    assert task_client.get("/api/tasks").json()[0]["epsilon"] is None


def test_the_listed_exploration_decays_while_teaching(task_client: TestClient) -> None:
    task_client.post(f"/api/teach/{URL_TASK}/start")
    teaching_of(task_client).controller.decisions = 200  # two epochs of decisions
    listed = task_client.get("/api/tasks").json()[0]["epsilon"]
    assert listed == pytest.approx(0.99 * 0.95**2)
    task_client.post(f"/api/teach/{URL_TASK}/stop")


def test_the_controller_draws_from_the_live_runs_seed(task_client: TestClient) -> None:
    live = task_client.app.state.live
    task_id = task_client.get("/api/tasks").json()[0]["id"]
    live.call(lambda s: s.reset(5))
    task_client.post(f"/api/teach/{URL_TASK}/start")
    draw = teaching_of(task_client).controller.rng.random()
    assert draw == np.random.default_rng([5, task_id]).random()
    task_client.post(f"/api/teach/{URL_TASK}/stop")


def test_after_stop_a_signal_judges_where_the_robot_is_not_where_teaching_stopped(
    task_client: TestClient,
) -> None:
    """The stopped controller's fields are of the place it stopped at; the teacher who then
    drives the robot elsewhere by hand and rewards judges the new place."""
    teaching, live, views, controller = _started_controller(task_client)
    here = views.poses[0].copy()
    live.call(lambda s: setattr(s.sim, "true_pose", here))
    live.call(lambda s: controller.decide(s, s.sim.odometric_pose.copy()))
    stopped_at = controller.fields()[0]
    assert len(stopped_at) > 0
    task_client.post(f"/api/teach/{URL_TASK}/stop")
    far = int(np.argmax(np.linalg.norm(views.poses[:, :2] - here[:2], axis=1)))
    there = views.poses[far].copy()
    live.call(lambda s: setattr(s.sim, "true_pose", there))
    now = teaching.scan_live()
    assert len(now) > 0 and set(now.tolist()) != set(stopped_at.tolist())
    event = task_client.post(f"/api/teach/{URL_TASK}/reward", json={"value": 1.0}).json()
    assert event["view_ids"] == [int(views.ids[k]) for k in now]


def test_the_controller_keeps_its_target_until_the_feasible_set_changes(
    task_client: TestClient,
) -> None:
    """Standing still, every scan finds the same views: the first choice stands, although
    epsilon-rejection at 0.99 would draw the target afresh each time."""
    teaching, live, views, controller = _started_controller(task_client)
    for k in range(len(views)):  # a stored view with others feasible around it
        pose = views.poses[k].copy()
        live.call(lambda s, p=pose: setattr(s.sim, "true_pose", p))
        live.call(lambda s: controller.decide(s, s.sim.odometric_pose.copy()))
        if len(teaching.scan_live()) >= 3 and controller.target is not None:
            break
    else:
        pytest.fail("no stored view with three feasible views")
    first = controller.target
    targets = []
    for _ in range(6):
        live.call(lambda s: controller.decide(s, s.sim.odometric_pose.copy()))
        targets.append(controller.target)
    assert targets == [first] * 6


def test_the_controller_does_not_go_back_to_a_target_it_abandoned(
    task_client: TestClient,
) -> None:
    """Once the robot drops target a for another, a waits ABANDON_STEPS decisions while
    other candidates remain (core.views.memory), as in the emulation."""
    from core.views.memory import ABANDON_STEPS

    teaching, live, views, controller = _started_controller(task_client)
    assert controller.memory is not None

    def decide_afresh() -> int | None:
        controller._feasible = np.empty(0, dtype=np.int64)  # as if a border was crossed
        live.call(lambda s: controller.decide(s, s.sim.odometric_pose.copy()))
        return controller.target

    for k in range(len(views)):  # a stored view with three others to head for
        pose = views.poses[k].copy()
        live.call(lambda s, p=pose: setattr(s.sim, "true_pose", p))
        if len(teaching.scan_live()) >= 4 and decide_afresh() is not None:
            break
    else:
        pytest.fail("no stored view with four feasible views")
    first = controller.target
    for _ in range(30):  # epsilon-rejection at 0.99: the next choice is nearly uniform
        if decide_afresh() != first:
            break
    second = controller.target
    assert second is not None and second != first
    assert controller.memory.cooldown[0, first] == ABANDON_STEPS - 1
    assert decide_afresh() not in (first, None)


def test_the_target_stays_feasible_while_it_passes_with_fewer_inliers(
    task_client: TestClient,
) -> None:
    """Hysteresis: at a pose where a stored view's pose difference has between
    track_min_inliers and MIN_INLIERS inliers, the scan counts it only while it is the
    target; a scan with the tracking off, or with another target, leaves it out."""
    teaching, live, views, controller = _started_controller(task_client)
    track = teaching.config.track_min_inliers
    assert 0 < track < MIN_INLIERS
    world = teaching.world
    found = None
    for k in range(len(views)):  # a pose 1.5-3 m off a view where it passes only loosely
        for dx, dy in ((2.0, 0.0), (-2.0, 0.0), (0.0, 2.0), (0.0, -2.0), (3.0, 0.0), (1.5, 0.0)):
            xy = views.poses[k, :2] + (dx, dy)
            if world.room_at(xy + 1e-6) is None:
                continue
            pose = np.array([*xy, 0.7])
            live.call(lambda s, p=pose: s.sim.teleport(p))
            here = extract_features(live.call(lambda s: s.sim.render_panorama()))
            strict = pose_difference(views.index.features[k], here)
            loose = pose_difference(views.index.features[k], here, min_inliers=track)
            if loose.feasible and not strict.feasible:
                found = (k, here)
                break
        if found is not None:
            break
    else:
        pytest.fail("no pose where a view passes with fewer inliers only")
    k, here = found
    assert k in controller._scan(here, k)  # the target: kept
    assert k not in controller._scan(here, None)  # no target: as the emulation's areas
    other = (k + 1) % len(views)
    assert k not in controller._scan(here, other)
    teaching.config = dataclasses.replace(teaching.config, track_min_inliers=0)
    untracked = TeachController(teaching, controller.task, np.random.default_rng(0))
    assert k not in untracked._scan(here, k)


# ---------------------------------------------------------------- the view database


@pytest.fixture
def service_on(tmp_path: Path) -> Iterator[Callable[[str, TeachConfig], TeachingService]]:
    """``service_on(name, config)``: a teaching service on a fresh SQLite database
    ``tmp_path/name`` of the built-in map (no live session); engines disposed afterwards."""
    engines: list[Engine] = []

    def make(name: str, config: TeachConfig) -> TeachingService:
        engine = make_engine(f"sqlite:///{tmp_path / name}")
        engines.append(engine)
        upgrade(engine)
        sessions = session_factory(engine)
        world = load_world()
        with transaction(sessions) as session:
            map_id = get_or_create_map(session=session, name=world.name,
                                       map_json=world.source_json).id  # fmt: skip
        return TeachingService(sessions, map_id, world, config=config)

    yield make
    for engine in engines:
        engine.dispose()


def _plain_layout(world: World, capture: CaptureSet, config: TeachConfig) -> np.ndarray:
    return stored_view_layout(world, capture, config.n_views,
                              np.random.default_rng(config.views_seed))  # fmt: skip


def test_the_live_view_database_has_the_views_ahead(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The app's 43 views are the teaching experiment's layout with the views ahead."""
    made: list[CaptureEstimates] = []

    class Recorded(CaptureEstimates):  # keeps the app's pose differences for the check
        def __init__(self, capture: CaptureSet) -> None:
            super().__init__(capture)
            made.append(self)

    monkeypatch.setattr(server_teaching, "CaptureEstimates", Recorded)
    teaching = teaching_of(client)
    config, world = teaching.config, teaching.world
    assert config.views_ahead
    views = teaching.views()
    capture = capture_grid(world, np.random.default_rng(config.capture_seed))
    # the app's estimates where it laid the views out itself, fresh ones where this process
    # had laid them out before (the memo): the same pose differences, ~15 s fewer
    estimate = made[0] if made else CaptureEstimates(capture)
    np.testing.assert_array_equal(estimate.capture.panoramas, capture.panoramas)
    ahead = stored_view_layout(world, capture, 43, np.random.default_rng(config.views_seed),
                               estimate)  # fmt: skip
    plain = _plain_layout(world, capture, config)
    np.testing.assert_array_equal(views.poses, capture.poses[ahead])
    assert len(client.get("/api/views").json()["items"]) == 43
    # the views ahead push out some of the views spread by distance alone
    assert len(set(ahead.tolist()) - set(plain.tolist())) >= 3


def test_without_views_ahead_the_old_layout_is_stored(service_on) -> None:
    config = TeachConfig(views_ahead=False)
    teaching = service_on("plain.sqlite", config)
    capture = capture_grid(teaching.world, np.random.default_rng(config.capture_seed))
    plain = _plain_layout(teaching.world, capture, config)
    np.testing.assert_array_equal(teaching.views().poses, capture.poses[plain])


def test_the_layout_is_memoised_per_process(service_on, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second fresh database reuses the layout; another key computes afresh."""
    memo: dict = {}
    calls: list[object] = []

    def counted(*args, **kwargs) -> np.ndarray:
        calls.append(args[4] if len(args) > 4 else kwargs.get("estimate"))
        return stored_view_layout(*args, **kwargs)

    monkeypatch.setattr(server_teaching, "_LAYOUTS", memo)
    monkeypatch.setattr(server_teaching, "stored_view_layout", counted)
    config = TeachConfig(views_ahead=False)
    first = service_on("first.sqlite", config).views()
    second = service_on("second.sqlite", config).views()
    assert len(calls) == 1 and calls[0] is None and len(memo) == 1
    np.testing.assert_array_equal(second.poses, first.poses)
    world = load_world()
    capture = capture_grid(world, np.random.default_rng(config.capture_seed))
    chosen = view_layout(world, capture, config)
    np.testing.assert_array_equal(capture.poses[chosen], first.poses)
    chosen[:] = 0  # the caller's copy: the memo keeps its own
    np.testing.assert_array_equal(capture.poses[view_layout(world, capture, config)], first.poses)
    assert len(calls) == 1
    assert len(view_layout(world, capture, TeachConfig(n_views=40, views_ahead=False))) == 40
    assert len(calls) == 2 and len(memo) == 2

    def nothing_feasible(s: int, v: int) -> PoseDiff:  # no view ahead, and fast
        return PoseDiff(0.0, 0.0, 1, 1, 1.0, 0.0, False, False, 10.0)

    monkeypatch.setattr(server_teaching, "CaptureEstimates", lambda capture: nothing_feasible)
    ahead = view_layout(world, capture, TeachConfig(views_ahead=True))
    assert len(calls) == 3 and calls[2] is nothing_feasible and len(memo) == 3
    np.testing.assert_array_equal(ahead, _plain_layout(world, capture, config))
    moved = world.with_trash_can_at(next(p for p in world.trash_can().positions
                                         if p != world.trash_can().position))  # fmt: skip
    assert map_digest(moved) != map_digest(world) == map_digest(load_world())
