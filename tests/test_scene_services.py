"""The app's services for the teacher scene: start a job, follow it, promote, predict.

Real app, real SQLite database, real job runner and viser scene; only the browser is
absent. The Training panel calls exactly these callables.
"""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.scene_services import SceneServices
from server.settings import Settings

TINY = {"epochs": 4, "patience": 0, "hidden": 8, "seed": 3}


def wait_for(predicate, timeout_s: float = 60.0):
    """Poll ``predicate`` until it returns a truthy value (the job runs on its own thread)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError("timed out waiting for the job")


def test_scene_starts_a_job_follows_it_and_promotes_the_model(tmp_path):
    settings = Settings(db_url=f"sqlite:///{tmp_path / 'db.sqlite'}", start_sim=False)
    with TestClient(create_app(settings)) as client:
        app = client.app
        live, scene = app.state.live, app.state.scene
        assert scene is not None
        services = SceneServices(app, app.state.sessions, app.state.jobs)
        with pytest.raises(ValueError, match="label some first"):
            services.start_job("features", TINY)
        oracle = ("wall", "opening", "door", "undefined")
        for _ in range(6):
            for _ in range(5):
                live.call(lambda s: s.step_once())
            state = live.snapshot()
            labels = dict(
                zip(
                    ("front", "left", "back", "right"),
                    (oracle[i] for i in state.oracle),
                    strict=True,
                )
            )
            app.state.save_grid(state, labels, "oracle")
        with pytest.raises(ValueError, match="epochs"):
            services.start_job("features", {"epochs": -1})
        run_id = services.start_job("features", TINY)
        status = wait_for(
            lambda: (s := services.job_status(run_id))["status"] in ("completed", "failed") and s
        )
        assert status["status"] == "completed", status["error"]
        assert [e["epoch"] for e in status["epochs"]] == [1, 2, 3, 4]
        assert services.get_detector() is None
        services.promote(status["model_id"])
        assert services.get_detector_id() == status["model_id"]
        assert services.get_detector() is not None
        listed = client.get("/api/models").json()
        promoted = [m for m in listed["items"] if m["id"] == status["model_id"]]
        assert promoted and promoted[0]["promoted"]
        with pytest.raises(LookupError):
            services.job_status(10_000)
