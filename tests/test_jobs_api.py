"""``/api/jobs`` and ``/api/models``: training runs in the live app (SQLite and PostgreSQL).

The grids are oracle-labelled ones collected in the simulator; training is kept to a few
epochs so that every job ends in well under a second.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from functools import cache

import numpy as np
import pytest
from fastapi.testclient import TestClient

from core.labels import DIRECTIONS, FEATURES
from core.learn import TrainConfig
from server.app import create_app
from server.jobs import INTERRUPTED_ERROR, current_detector
from server.schemas import JobConfigIn
from server.settings import Settings
from storage.db import transaction
from storage.models import CAMERA_LABELS, TrainedModel, TrainingEpoch, TrainingRun
from storage.repositories import (
    add_camera_example,
    add_grid_example,
    add_training_run,
    claim_training_run,
)

N_GRIDS = 40
TINY = {"epochs": 4, "patience": 0, "hidden": 8, "seed": 3}
"""A training config that finishes at once."""
ENDLESS = {"epochs": 100_000, "patience": 0, "hidden": 8}
"""A training config that runs until it is cancelled."""


@cache
def oracle_grids() -> tuple[np.ndarray, np.ndarray]:
    """(40, 32, 32) grids collected while wandering, and their (40, 4) oracle labels."""
    from core.experiments.datasets import collect_grids
    from core.world import load_world

    dataset = collect_grids(load_world(), seed=11, n_grids=N_GRIDS, every=5, warmup=10)
    return dataset.grids, dataset.labels


def make_client(db_url: str) -> TestClient:
    return TestClient(create_app(Settings(db_url=db_url, viser=False, start_sim=False)))


@pytest.fixture
def client(db_url: str) -> Iterator[TestClient]:
    with make_client(db_url) as test_client:
        yield test_client


def store_grids(client: TestClient, n: int = N_GRIDS, labelled: bool = True) -> list[int]:
    """Store ``n`` oracle-labelled (or unlabelled) grids; their ids."""
    grids, labels = oracle_grids()
    ids = []
    with transaction(client.app.state.sessions) as session:
        for grid, label in zip(grids[:n], labels[:n], strict=True):
            truth = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, label, strict=True)}
            row = add_grid_example(
                session=session, map_id=client.app.state.map_id, seed=11,
                occupancy_logodds=grid, true_pose=(0.0, 0.0, 0.0), odom_pose=(0.0, 0.0, 0.0),
                source="collect", oracle_labels=truth, labels=truth if labelled else None,
                labeller="oracle" if labelled else None,
            )  # fmt: skip
            ids.append(row.id)
    return ids


def start_job(client: TestClient, config: dict | None = None, **body: object) -> dict:
    response = client.post("/api/jobs", json={"kind": "features", "config": config, **body})
    assert response.status_code == 202, response.text
    return response.json()


def wait_finished(client: TestClient, job_id: int, timeout_s: float = 60.0) -> dict:
    """Poll the job until it has finished; its detail."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["status"] in ("completed", "failed", "cancelled"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish within {timeout_s} s: {job}")


def stored_run(client: TestClient, job_id: int) -> tuple[TrainingRun, list[TrainingEpoch]]:
    with transaction(client.app.state.sessions) as session:
        run = session.get(TrainingRun, job_id)
        assert run is not None
        _ = run.checkpoint  # deferred: load it while the session is open
        epochs = list(run.epochs)
        session.expunge_all()
        return run, epochs


def stored_model(client: TestClient, model_id: int) -> TrainedModel | None:
    with transaction(client.app.state.sessions) as session:
        row = session.get(TrainedModel, model_id)
        if row is not None:
            session.expunge(row)
        return row


# ---------------------------------------------------------------- a job that completes


def test_features_job_completes_with_epochs_checkpoint_and_model(client: TestClient) -> None:
    ids = store_grids(client)
    job = start_job(client, TINY)
    assert job["status"] in ("queued", "running")
    assert job["kind"] == "features"
    assert job["n_examples"] == N_GRIDS
    assert job["config"]["model"] == "shared_quadrant"
    assert job["config"]["val_fraction"] == 0.2
    assert job["config"]["epochs"] == 4

    done = wait_finished(client, job["id"])

    assert done["status"] == "completed", done["error"]
    assert done["example_ids"] == ids
    assert [epoch["epoch"] for epoch in done["epochs"]] == [1, 2, 3, 4]
    assert all(epoch["val_accuracy"] is not None for epoch in done["epochs"])
    assert done["epochs_run"] == 4
    assert done["stop_reason"] == "completed"
    assert 0.0 <= done["best_val_accuracy"] <= 1.0
    assert done["best_val_accuracy"] == max(epoch["val_accuracy"] for epoch in done["epochs"])
    assert done["checkpoint_nbytes"] > 0
    assert done["started_at"] <= done["finished_at"]

    run, epochs = stored_run(client, job["id"])
    assert run.status == "completed" and run.error is None
    assert run.checkpoint is not None and len(run.checkpoint) == done["checkpoint_nbytes"]
    assert len(run.dataset_digest or "") == 64
    assert [row.epoch for row in epochs] == [1, 2, 3, 4]
    assert epochs[-1].train_total_error == done["epochs"][-1]["train_total_error"]

    model = stored_model(client, done["model_id"])
    assert model is not None and model.run_id == job["id"] and model.kind == "features"
    assert not model.promoted
    confusion = np.array(model.confusion)
    assert confusion.shape == (4, 4)
    # 20% of 40 grids held out, four directions each
    assert confusion.sum() == round(0.2 * N_GRIDS) * 4
    assert model.val_accuracy == pytest.approx(np.trace(confusion) / confusion.sum())

    listed = client.get("/api/jobs").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == job["id"]
    models = client.get("/api/models").json()
    assert [item["id"] for item in models["items"]] == [done["model_id"]]
    assert models["items"][0]["confusion_order"] == list(FEATURES)


def test_job_on_chosen_examples_uses_only_the_labelled_ones(client: TestClient) -> None:
    labelled = store_grids(client, n=6)
    unlabelled = store_grids(client, n=2, labelled=False)
    job = start_job(client, TINY, example_ids=[labelled[3], unlabelled[0], *labelled[:3]])
    done = wait_finished(client, job["id"])
    assert done["status"] == "completed", done["error"]
    assert done["example_ids"] == [labelled[3], *labelled[:3]]


def test_trashcan_job_completes(client: TestClient) -> None:
    rng = np.random.default_rng(0)
    with transaction(client.app.state.sessions) as session:
        for _ in range(10):
            flags = rng.random(len(CAMERA_LABELS)) < 0.5
            add_camera_example(
                session=session, map_id=client.app.state.map_id, seed=0,
                image_rgb=rng.integers(0, 256, (100, 100, 3), dtype=np.uint8),
                true_pose=(0.0, 0.0, 0.0), can_position=None,
                labels={name: bool(flag) for name, flag in zip(CAMERA_LABELS, flags, strict=True)},
                labeller="oracle",
            )  # fmt: skip
    response = client.post("/api/jobs", json={"kind": "trashcan", "config": TINY})
    assert response.status_code == 202, response.text
    assert response.json()["config"]["model"] == "trashcan"
    done = wait_finished(client, response.json()["id"])
    assert done["status"] == "completed", done["error"]
    model = client.get(f"/api/models/{done['model_id']}").json()
    assert np.array(model["confusion"]).shape == (6, 2, 2)
    assert model["confusion_order"] == list(CAMERA_LABELS)


# ---------------------------------------------------------------- live progress


def read_events(client: TestClient, job_id: int) -> list[dict]:
    with client.stream("GET", f"/api/jobs/{job_id}/events") as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        lines = [line for line in response.iter_lines() if line.startswith("data: ")]
    return [json.loads(line.removeprefix("data: ")) for line in lines]


def test_events_stream_yields_each_epoch_then_the_final_status(client: TestClient) -> None:
    store_grids(client)
    job = start_job(client, {**TINY, "epochs": 6})
    events = read_events(client, job["id"])  # live, or replayed if the job was quicker
    epochs = [event for event in events if event["type"] == "epoch"]
    assert [event["epoch"] for event in epochs] == [1, 2, 3, 4, 5, 6]
    assert all(event["run_id"] == job["id"] for event in events)
    final = events[-1]
    assert final["type"] == "status" and final["status"] == "completed"
    assert final["epochs_run"] == 6 and final["model_id"] is not None
    # after the run, the stream replays the stored epochs
    assert read_events(client, job["id"])[-7:] == [*epochs, final]


def test_events_stream_live_epochs_of_a_running_job_until_it_is_cancelled(
    client: TestClient,
) -> None:
    store_grids(client)
    job = start_job(client, ENDLESS)
    events = []
    with client.stream("GET", f"/api/jobs/{job['id']}/events") as response:
        for line in response.iter_lines():
            if not line.startswith("data: "):
                continue
            events.append(json.loads(line.removeprefix("data: ")))
            if len(events) == 5:
                assert client.post(f"/api/jobs/{job['id']}/cancel").status_code == 202
    epochs = [event["epoch"] for event in events if event["type"] == "epoch"]
    assert epochs == list(range(1, len(epochs) + 1))
    assert len(epochs) >= 4
    assert events[-1]["type"] == "status" and events[-1]["status"] == "cancelled"
    assert events[-1]["epochs_run"] == len(epochs)


def test_events_of_unknown_job_is_404(client: TestClient) -> None:
    response = client.get("/api/jobs/999/events")
    assert response.status_code == 404
    assert response.json() == {"detail": "no training run with id 999"}


# ---------------------------------------------------------------- error paths


def test_unknown_kind_is_422_naming_the_kinds(client: TestClient) -> None:
    store_grids(client, n=4)
    response = client.post("/api/jobs", json={"kind": "sonar"})
    assert response.status_code == 422
    assert "kind" in response.json()["detail"]
    assert "'features' or 'trashcan'" in response.json()["detail"]
    assert client.get("/api/jobs").json()["total"] == 0


@pytest.mark.parametrize(
    ("config", "field"),
    [({"epochs": 0}, "config.epochs"), ({"learning_rate": 0.1}, "config.learning_rate"),
     ({"optimizer": "sgd"}, "config.optimizer"), ({"model": "trashcan"}, "config.model")],
)  # fmt: skip
def test_bad_config_field_is_422_naming_it(client: TestClient, config: dict, field: str) -> None:
    store_grids(client, n=4)
    response = client.post("/api/jobs", json={"kind": "features", "config": config})
    assert response.status_code == 422
    assert field in response.json()["detail"]
    assert client.get("/api/jobs").json()["total"] == 0


def test_config_trainconfig_refuses_is_422(client: TestClient) -> None:
    store_grids(client, n=4)
    config = {"optimizer": "rprop", "weight_decay": 0.1}
    response = client.post("/api/jobs", json={"kind": "features", "config": config})
    assert response.status_code == 422
    assert response.json()["detail"].startswith("config: ")
    assert "Rprop" in response.json()["detail"]


def test_no_labelled_examples_is_409_saying_where_they_come_from(client: TestClient) -> None:
    store_grids(client, n=3, labelled=False)
    response = client.post("/api/jobs", json={"kind": "features"})
    assert response.status_code == 409
    assert response.json()["detail"] == (
        "a features job needs at least 2 labelled grid examples, found 0; label some first "
        "(the scene's 'Label this grid' folder, or `pavlov collect --n 200 --labeller oracle`)"
    )
    camera = client.post("/api/jobs", json={"kind": "trashcan"})
    assert camera.status_code == 409
    assert camera.json()["detail"].endswith(
        "found 0; collect some first with `pavlov collect --kind camera --n 200 --labeller "
        "oracle` (the scene labels sonar grids only)"
    )
    assert client.get("/api/jobs").json()["total"] == 0


def test_the_examples_each_kind_would_train_on_are_counted(client: TestClient) -> None:
    store_grids(client, n=3)
    store_grids(client, n=2, labelled=False)
    response = client.get("/api/jobs/examples")
    assert response.status_code == 200
    body = {item["kind"]: item for item in response.json()}
    assert set(body) == {"features", "trashcan"}
    assert (body["features"]["labelled"], body["features"]["needed"]) == (3, 2)
    assert body["trashcan"]["labelled"] == 0
    assert "pavlov collect --kind camera" in body["trashcan"]["how_to_label"]


def test_unknown_example_id_is_422(client: TestClient) -> None:
    ids = store_grids(client, n=3)
    response = client.post("/api/jobs", json={"kind": "features", "example_ids": [ids[0], 999]})
    assert response.status_code == 422
    assert response.json() == {"detail": "example_ids: no grid example with id 999"}


@pytest.mark.parametrize(("method", "path"), [("GET", "/api/jobs/7"),
                                              ("POST", "/api/jobs/7/cancel")])  # fmt: skip
def test_unknown_job_is_404(client: TestClient, method: str, path: str) -> None:
    response = client.request(method, path)
    assert response.status_code == 404
    assert response.json() == {"detail": "no training run with id 7"}


def test_cancel_of_a_finished_job_is_409(client: TestClient) -> None:
    store_grids(client)
    job = start_job(client, TINY)
    assert wait_finished(client, job["id"])["status"] == "completed"
    response = client.post(f"/api/jobs/{job['id']}/cancel")
    assert response.status_code == 409
    assert response.json() == {
        "detail": f"job {job['id']} is already completed; "
        "only queued or running jobs can be cancelled"
    }
    assert stored_run(client, job["id"])[0].status == "completed"


def test_cancel_of_a_running_job_ends_cancelled(client: TestClient) -> None:
    store_grids(client)
    job = start_job(client, ENDLESS)
    deadline = time.monotonic() + 30
    while client.get(f"/api/jobs/{job['id']}").json()["epochs_run"] < 2:
        assert time.monotonic() < deadline, "the job never started training"
        time.sleep(0.02)
    response = client.post(f"/api/jobs/{job['id']}/cancel")
    assert response.status_code == 202, response.text
    done = wait_finished(client, job["id"])
    assert done["status"] == "cancelled"
    assert done["stop_reason"] == "cancelled"
    assert done["error"] == "cancelled on request"
    assert done["model_id"] is None
    assert 2 <= done["epochs_run"] < 100_000
    run, epochs = stored_run(client, job["id"])
    assert run.status == "cancelled" and len(epochs) == done["epochs_run"]
    assert client.get("/api/models").json()["total"] == 0


def test_cancel_of_a_queued_job_cancels_it_at_once(client: TestClient) -> None:
    store_grids(client, n=4)
    client.app.state.jobs.stop()  # nothing picks the job up
    job = start_job(client, TINY)
    assert job["status"] == "queued"
    response = client.post(f"/api/jobs/{job['id']}/cancel")
    assert response.status_code == 202
    assert response.json()["status"] == "cancelled"
    assert stored_run(client, job["id"])[0].status == "cancelled"
    assert read_events(client, job["id"])[-1]["status"] == "cancelled"


def test_job_that_raises_is_failed_and_the_server_goes_on(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    from server import jobs

    def explode(self: object) -> None:
        raise RuntimeError("the net caught fire")

    store_grids(client, n=6)
    monkeypatch.setattr(jobs.Trainer, "run", explode)
    job = start_job(client, TINY)
    done = wait_finished(client, job["id"])
    assert done["status"] == "failed"
    assert done["error"] == "RuntimeError: the net caught fire"
    assert stored_run(client, job["id"])[0].error == "RuntimeError: the net caught fire"
    assert client.get("/api/health").status_code == 200
    assert client.get("/api/models").json()["total"] == 0

    monkeypatch.undo()  # the worker survived: the next job trains
    assert wait_finished(client, start_job(client, TINY)["id"])["status"] == "completed"


# ---------------------------------------------------------------- models


def test_promote_makes_the_model_the_live_detector(db_url: str) -> None:
    with make_client(db_url) as client:
        store_grids(client)
        first = wait_finished(client, start_job(client, TINY)["id"])["model_id"]
        second = wait_finished(client, start_job(client, {**TINY, "seed": 4})["id"])["model_id"]
        assert current_detector(client.app) is None

        response = client.post(f"/api/models/{first}/promote")
        assert response.status_code == 200, response.text
        assert response.json()["promoted"] and response.json()["live"]
        live = current_detector(client.app)
        assert live is not None and live[0] == first
        labels = live[1](torch_quadrants(oracle_grids()[0][:2])).argmax(dim=-1)
        assert tuple(labels.shape) == (2, 4)

        assert client.post(f"/api/models/{second}/promote").status_code == 200
        assert current_detector(client.app)[0] == second
        assert not stored_model(client, first).promoted
        assert stored_model(client, second).promoted
        assert stored_model(client, second).promoted_at is not None

    with make_client(db_url) as restarted:  # the promoted model is live again after a restart
        live = current_detector(restarted.app)
        assert live is not None and live[0] == second


def torch_quadrants(grids: np.ndarray):  # noqa: ANN201 - a torch tensor
    import torch

    from core.learn import quadrants_from_grid

    return quadrants_from_grid(torch.from_numpy(grids))


def test_promote_unknown_model_is_404(client: TestClient) -> None:
    response = client.post("/api/models/5/promote")
    assert response.status_code == 404
    assert response.json() == {"detail": "no model with id 5"}
    assert current_detector(client.app) is None


def test_a_run_left_running_is_failed_at_start_up(db_url: str) -> None:
    with make_client(db_url) as client:
        client.app.state.jobs.stop()
        with transaction(client.app.state.sessions) as session:
            run = add_training_run(session=session, kind="features", config={}, example_ids=[])
            assert claim_training_run(session=session, id=run.id)
            run_id = run.id
    with make_client(db_url) as restarted:
        job = restarted.get(f"/api/jobs/{run_id}").json()
        assert job["status"] == "failed" and job["error"] == INTERRUPTED_ERROR


def test_job_config_schema_lists_every_trainconfig_field() -> None:
    assert set(JobConfigIn.model_fields) == set(TrainConfig.__dataclass_fields__)
