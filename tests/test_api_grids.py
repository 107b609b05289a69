"""``/api/grids``: capture, page, show, label, draw and count grids (SQLite and PostgreSQL).

Each test checks the reply and the stored row (read back through its own session).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from core.labels import DIRECTIONS, FEATURES
from server.app import create_app
from server.live import LiveSession
from server.routes.grid_picture import PICTURE_PX
from server.settings import Settings
from storage.db import transaction
from storage.models import GridExample

LABELS = {"front": "wall", "left": "door", "back": "opening", "right": "undefined"}


@pytest.fixture
def client(db_url: str) -> Iterator[TestClient]:
    app = create_app(Settings(db_url=db_url, viser=False, start_sim=False))
    with TestClient(app) as test_client:
        yield test_client


def live_of(client: TestClient) -> LiveSession:
    return client.app.state.live


def stored(client: TestClient, grid_id: int) -> GridExample | None:
    """The row as the database holds it now."""
    with transaction(client.app.state.sessions) as session:
        row = session.get(GridExample, grid_id)
        if row is not None:
            session.expunge(row)
        return row


def stored_count(client: TestClient) -> int:
    with transaction(client.app.state.sessions) as session:
        return session.query(GridExample).count()


def capture(client: TestClient, labels: dict[str, str] | None = None) -> dict:
    response = client.post("/api/grids", json={"labels": labels} if labels else None)
    assert response.status_code == 201, response.text
    return response.json()


def drive_a_little(client: TestClient, n: int = 5) -> None:
    client.post("/api/robot/command", json={"action": "wander"})
    for _ in range(n):
        assert client.post("/api/robot/command", json={"action": "step"}).status_code == 200


def assert_still_steps(client: TestClient) -> None:
    before = live_of(client).snapshot().step
    response = client.post("/api/robot/command", json={"action": "step"})
    assert response.json()["step"] == before + 1


def test_capture_stores_the_live_grid(client: TestClient) -> None:
    drive_a_little(client)
    state = live_of(client).snapshot()
    body = capture(client)
    assert body["source"] == "live" and body["labelled"] is False and body["labeller"] is None
    assert body["labels"] == dict.fromkeys(DIRECTIONS)
    oracle = {d: FEATURES[k] for d, k in zip(DIRECTIONS, state.oracle, strict=True)}
    assert body["oracle_labels"] == oracle
    assert body["seed"] == state.seed
    assert body["map_id"] == client.app.state.map_id
    assert [body["true_pose"][k] for k in ("x", "y", "theta")] == pytest.approx(state.true_pose)
    assert [body["odom_pose"][k] for k in ("x", "y", "theta")] == pytest.approx(
        state.odometric_pose
    )
    values = np.array(body["values"], dtype=np.float32)
    assert values.shape == (32, 32)
    np.testing.assert_array_equal(values, state.grid)
    row = stored(client, body["id"])
    assert row is not None
    np.testing.assert_array_equal(row.grid, state.grid)
    assert row.oracle_labels == oracle and row.labelled_at is None


def test_capture_with_labels_stores_them(client: TestClient) -> None:
    body = capture(client, LABELS)
    assert body["labelled"] is True and body["labeller"] == "human"
    assert body["labels"] == LABELS
    row = stored(client, body["id"])
    assert row is not None and row.labels == LABELS and row.labeller == "human"


def test_capture_with_a_bad_label_is_422_and_stores_nothing(client: TestClient) -> None:
    response = client.post("/api/grids", json={"labels": {**LABELS, "left": "window"}})
    assert response.status_code == 422
    assert "left" in response.json()["detail"] and "'door'" in response.json()["detail"]
    assert stored_count(client) == 0
    assert_still_steps(client)


def test_get_grid_returns_values_labels_and_times(client: TestClient) -> None:
    created = capture(client, LABELS)
    response = client.get(f"/api/grids/{created['id']}")
    assert response.status_code == 200
    body = response.json()
    assert body == created
    assert body["created_at"].endswith("Z") or "+00:00" in body["created_at"]
    assert body["labelled_at"] is not None


@pytest.mark.parametrize("suffix", ["", ".png"])
def test_unknown_id_is_404(client: TestClient, suffix: str) -> None:
    response = client.get(f"/api/grids/999{suffix}")
    assert response.status_code == 404
    assert response.json() == {"detail": "no grid example with id 999"}
    assert_still_steps(client)


def test_put_labels_on_unknown_id_is_404(client: TestClient) -> None:
    response = client.put("/api/grids/999/labels", json=LABELS)
    assert response.status_code == 404
    assert "999" in response.json()["detail"]
    assert stored_count(client) == 0
    assert_still_steps(client)


def test_non_integer_id_is_422(client: TestClient) -> None:
    response = client.get("/api/grids/first")
    assert response.status_code == 422
    assert "grid_id" in response.json()["detail"]


def test_put_labels_labels_the_row(client: TestClient) -> None:
    grid_id = capture(client)["id"]
    response = client.put(f"/api/grids/{grid_id}/labels", json=LABELS)
    assert response.status_code == 200
    body = response.json()
    assert body["labels"] == LABELS and body["labelled"] is True and body["labeller"] == "human"
    row = stored(client, grid_id)
    assert row is not None and row.labels == LABELS and row.labelled_at is not None


def test_put_labels_replaces_earlier_labels(client: TestClient) -> None:
    grid_id = capture(client, LABELS)["id"]
    relabelled = dict.fromkeys(DIRECTIONS, "wall")
    response = client.put(f"/api/grids/{grid_id}/labels", json={**relabelled, "labeller": "oracle"})
    assert response.status_code == 200
    row = stored(client, grid_id)
    assert row is not None and row.labels == relabelled and row.labeller == "oracle"


@pytest.mark.parametrize(
    ("labels", "words"),
    [
        ({**LABELS, "back": "window"}, ["back", "'wall'", "'opening'", "'door'", "'undefined'"]),
        ({**LABELS, "front": "WALL"}, ["front"]),
        ({k: v for k, v in LABELS.items() if k != "right"}, ["right", "Field required"]),
        ({**LABELS, "up": "wall"}, ["up"]),
        ({**LABELS, "labeller": "robot"}, ["labeller", "'human'"]),
    ],
)
def test_bad_labels_are_422_and_leave_the_row_unchanged(
    client: TestClient, labels: dict, words: list[str]
) -> None:
    grid_id = capture(client, LABELS)["id"]
    before = stored(client, grid_id)
    response = client.put(f"/api/grids/{grid_id}/labels", json=labels)
    assert response.status_code == 422
    detail = response.json()["detail"]
    for word in words:
        assert word in detail
    after = stored(client, grid_id)
    assert before is not None and after is not None
    assert after.labels == LABELS == before.labels
    assert after.labeller == before.labeller and after.labelled_at == before.labelled_at
    assert_still_steps(client)


def test_list_pages_and_filters_by_labelled(client: TestClient) -> None:
    ids = []
    for n in range(5):
        drive_a_little(client, 1)
        ids.append(capture(client, LABELS if n % 2 == 0 else None)["id"])
    page = client.get("/api/grids", params={"offset": 1, "limit": 2}).json()
    assert page["total"] == 5 and page["offset"] == 1 and page["limit"] == 2
    assert [item["id"] for item in page["items"]] == ids[1:3]
    assert "values" not in page["items"][0]
    labelled = client.get("/api/grids", params={"labelled": "true"}).json()
    assert labelled["total"] == 3
    assert [item["id"] for item in labelled["items"]] == [ids[0], ids[2], ids[4]]
    assert all(item["labelled"] for item in labelled["items"])
    unlabelled = client.get("/api/grids", params={"labelled": "false", "limit": 1}).json()
    assert unlabelled["total"] == 2 and [item["id"] for item in unlabelled["items"]] == [ids[1]]
    beyond = client.get("/api/grids", params={"offset": 10}).json()
    assert beyond["items"] == [] and beyond["total"] == 5


@pytest.mark.parametrize(
    ("params", "word"),
    [
        ({"limit": 0}, "limit"),
        ({"limit": 100000}, "limit"),
        ({"offset": -1}, "offset"),
        ({"labelled": "maybe"}, "labelled"),
    ],  # fmt: skip
)
def test_bad_paging_is_422(client: TestClient, params: dict, word: str) -> None:
    response = client.get("/api/grids", params=params)
    assert response.status_code == 422
    assert word in response.json()["detail"]


def test_counts_by_direction_and_class(client: TestClient) -> None:
    capture(client, LABELS)
    capture(client, dict.fromkeys(DIRECTIONS, "wall"))
    capture(client)
    response = client.get("/api/grids/counts")
    assert response.status_code == 200
    body = response.json()
    assert body["labelled_grids"] == 2 and body["total_grids"] == 3
    assert list(body["by_direction"]) == list(DIRECTIONS)
    assert body["by_direction"]["front"] == {"wall": 2, "opening": 0, "door": 0, "undefined": 0}
    assert body["by_direction"]["left"] == {"wall": 1, "opening": 0, "door": 1, "undefined": 0}
    assert body["by_direction"]["right"]["undefined"] == 1


def test_png_is_a_picture_of_the_right_size(client: TestClient) -> None:
    drive_a_little(client)
    grid_id = capture(client, LABELS)["id"]
    response = client.get(f"/api/grids/{grid_id}.png")
    assert response.status_code == 200
    assert response.headers["content-type"] == "image/png"
    png = response.content
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert (width, height) == (PICTURE_PX, PICTURE_PX)
    unlabelled = client.get(f"/api/grids/{capture(client)['id']}.png")
    assert unlabelled.status_code == 200 and unlabelled.content[:4] == b"\x89PNG"
