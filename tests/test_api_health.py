"""The app's frame: health, docs, the lifespan, JSON errors."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from server.app import WEB_DIR, create_app
from server.settings import Settings
from storage.db import DatabaseUnavailable, make_engine

UNREACHABLE_DB = "postgresql+psycopg://postgres@127.0.0.1:1/none"


@pytest.fixture
def client(db_url: str) -> Iterator[TestClient]:
    """A client of an API-only app whose live session steps only when told to."""
    app = create_app(Settings(db_url=db_url, viser=False, start_sim=False))
    with TestClient(app) as test_client:
        yield test_client


def test_health_reports_database_and_sim(client: TestClient) -> None:
    response = client.get("/api/health")
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok"
    assert body["database"] == "ok"
    assert body["sim_running"] is False
    assert body["step"] == 0
    assert body["version"]


def test_health_after_the_database_goes_away_is_503(client: TestClient) -> None:
    client.app.state.engine.dispose()
    client.app.state.engine = make_engine(UNREACHABLE_DB)
    response = client.get("/api/health")
    assert response.status_code == 503
    assert "127.0.0.1:1" in response.json()["detail"]


def test_docs_and_openapi_are_served(client: TestClient) -> None:
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    for path in ("/api/health", "/api/robot", "/api/robot/command", "/api/grids",
                 "/api/grids/{grid_id}", "/api/grids/{grid_id}.png",
                 "/api/grids/{grid_id}/labels", "/api/grids/counts"):  # fmt: skip
        assert path in paths


def test_index_page_is_served(client: TestClient) -> None:
    if not (WEB_DIR / "index.html").is_file():
        pytest.skip("web/index.html is not there yet")
    response = client.get("/")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")


def test_the_dashboards_and_their_assets_are_served(client: TestClient) -> None:
    page = client.get("/teach")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert 'src="/static/teach.js"' in page.text and 'id="plan"' in page.text
    script = client.get("/static/teach.js")
    assert script.status_code == 200 and "/api/map" in script.text
    page = client.get("/training")
    assert page.status_code == 200 and 'src="/static/training.js"' in page.text
    assert "/api/jobs" in client.get("/static/training.js").text
    assert "function apiWithHeaders" in client.get("/static/common.js").text


def test_map_is_the_live_maps_file(client: TestClient) -> None:
    from core.world import load_world

    world = load_world()
    body = client.get("/api/map").json()
    assert body["name"] == world.name == "office"
    assert [w["id"] for w in body["walls"]] == [w.id for w in world.walls]
    assert [d["id"] for d in body["doors"]] == [d.id for d in world.doors]
    assert {r["name"] for r in body["rooms"]} >= {"A", "B", "Lab"}


BEYOND = 2**31  # one more than any id a 32-bit integer column holds
LABELS = {"front": "door", "left": "wall", "back": "wall", "right": "wall"}


@pytest.mark.parametrize(
    ("method", "path", "param"),
    [
        ("get", f"/api/grids/{BEYOND}", "path.grid_id"),
        ("get", f"/api/grids/{BEYOND}.png", "path.grid_id"),
        ("put", f"/api/grids/{BEYOND}/labels", "path.grid_id"),
        ("get", f"/api/jobs/{BEYOND}", "path.job_id"),
        ("post", f"/api/jobs/{BEYOND}/cancel", "path.job_id"),
        ("get", f"/api/jobs/{BEYOND}/events", "path.job_id"),
        ("get", f"/api/models/{BEYOND}", "path.model_id"),
        ("post", f"/api/models/{BEYOND}/promote", "path.model_id"),
        ("get", f"/api/views/{BEYOND}.png", "path.view_id"),
        ("get", f"/api/grids?offset={10**20}", "query.offset"),
        ("get", f"/api/jobs?offset={10**20}", "query.offset"),
        ("get", f"/api/models?offset={10**20}", "query.offset"),
    ],
)
def test_an_id_or_offset_beyond_any_row_is_422_naming_it(
    client: TestClient, method: str, path: str, param: str
) -> None:
    """Not a 500 from the database's integer overflow (PostgreSQL raises above 2**31 - 1,
    SQLite's driver above 2**63 - 1; the offsets here are above both)."""
    body = {"json": LABELS} if method == "put" else {}
    response = client.request(method.upper(), path, **body)
    assert response.status_code == 422
    expected = f"{param}: Input should be less than or equal to {BEYOND - 1}"
    assert response.json()["detail"] == expected


def test_the_largest_id_reaches_the_database_and_is_404(client: TestClient) -> None:
    response = client.get(f"/api/jobs/{BEYOND - 1}")
    assert response.status_code == 404 and str(BEYOND - 1) in response.json()["detail"]


def test_example_ids_beyond_any_row_are_422(client: TestClient) -> None:
    response = client.post("/api/jobs", json={"kind": "features", "example_ids": [1, BEYOND]})
    assert response.status_code == 422
    assert response.json()["detail"].startswith("body.example_ids.1: Input should be less")
    assert client.get("/api/jobs").json()["total"] == 0


def test_unknown_route_is_json_404(client: TestClient) -> None:
    response = client.get("/api/nothing-here")
    assert response.status_code == 404
    assert response.json() == {"detail": "Not Found"}


def test_create_app_connects_to_nothing() -> None:
    app = create_app(Settings(db_url=UNREACHABLE_DB, viser=False))
    assert app.title == "Pavlov"
    with pytest.raises(DatabaseUnavailable, match="127.0.0.1:1"), TestClient(app):
        pass


def test_lifespan_starts_and_stops_the_sim_thread(tmp_path) -> None:
    settings = Settings(db_url=f"sqlite:///{tmp_path / 'p.sqlite'}", viser=False, rate_hz=50.0)
    app = create_app(settings)
    with TestClient(app) as client:
        live = app.state.live
        assert live.running
        assert client.get("/api/health").json()["sim_running"] is True
        # A command goes through the sim thread's queue and is answered.
        body = client.post("/api/robot/command", json={"action": "step"}).json()
        assert body["step"] >= 1
    assert not live.running


def test_scene_starts_and_stops_with_the_app(tmp_path) -> None:
    pytest.importorskip("server.scene.proxy", reason="the viser scene is not there yet")
    settings = Settings(db_url=f"sqlite:///{tmp_path / 'p.sqlite'}", start_sim=False)
    app = create_app(settings)
    with TestClient(app) as client:
        scene = app.state.scene
        assert scene is not None and isinstance(scene.port, int) and scene.port > 0
        response = client.get("/viser/")
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/html")
    assert app.state.scene is None
