"""Training-job storage: migration 0002 and the job repositories (SQLite and PostgreSQL)."""

from __future__ import annotations

import numpy as np
import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import Engine, inspect
from sqlalchemy.orm import Session

from storage.db import make_engine
from storage.errors import NotFound
from storage.migrate import current_revision, downgrade, head_revision, upgrade
from storage.models import Base, MapRow
from storage.repositories import (
    add_camera_example,
    add_grid_example,
    add_trained_model,
    add_training_epoch,
    add_training_run,
    cancel_queued_run,
    claim_next_training_run,
    finish_training_run,
    get_training_run,
    labelled_example_ids,
    list_trained_models,
    list_training_epochs,
    list_training_runs,
    load_camera_dataset,
    promote_model,
    promoted_model,
    runs_with_status,
)

JOB_TABLES = {"training_runs", "training_epochs", "models"}
LABELS = {"front": "wall", "left": "door", "back": "opening", "right": "undefined"}
CAMERA = {
    "left": True,
    "front": False,
    "right": False,
    "far": True,
    "near": False,
    "very_near": False,
}


def _schema_diff(engine: Engine) -> list[object]:
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        return list(compare_metadata(context, Base.metadata))


def test_migration_0002_adds_the_job_tables_and_matches_the_models(db_url: str) -> None:
    engine = make_engine(db_url)
    try:
        upgrade(engine, "0001")
        assert not JOB_TABLES & set(inspect(engine).get_table_names())
        upgrade(engine, "0002")
        assert set(inspect(engine).get_table_names()) >= JOB_TABLES
        assert current_revision(engine) == "0002"
        upgrade(engine)
        assert current_revision(engine) == head_revision()
        assert _schema_diff(engine) == []
        downgrade(engine, "0001")
        assert not JOB_TABLES & set(inspect(engine).get_table_names())
        assert {"maps", "grid_examples", "camera_examples"} <= set(
            inspect(engine).get_table_names()
        )
    finally:
        engine.dispose()


@pytest.fixture
def map_id(db_session: Session) -> int:
    row = MapRow(name="test", sha256="0" * 64, map_json="{}")
    db_session.add(row)
    db_session.flush()
    return row.id


def _grid(session: Session, map_id: int, labelled: bool) -> int:
    row = add_grid_example(
        session=session,
        map_id=map_id,
        seed=0,
        occupancy_logodds=np.zeros((32, 32)),
        true_pose=(0, 0, 0),
        odom_pose=(0, 0, 0),
        source="collect",
        labels=LABELS if labelled else None,
        labeller="oracle" if labelled else None,
    )
    return row.id


def test_labelled_example_ids(db_session: Session, map_id: int) -> None:
    a, b, c = (_grid(db_session, map_id, labelled) for labelled in (True, False, True))
    assert labelled_example_ids(session=db_session, kind="features") == [a, c]
    assert labelled_example_ids(session=db_session, kind="features", ids=[c, b, a, c]) == [c, a]
    assert labelled_example_ids(session=db_session, kind="trashcan") == []
    with pytest.raises(NotFound) as caught:
        labelled_example_ids(session=db_session, kind="features", ids=[a, 999])
    assert (caught.value.table, caught.value.row_id) == ("grid_examples", 999)
    with pytest.raises(ValueError, match="unknown training kind"):
        labelled_example_ids(session=db_session, kind="sonar")


def test_load_camera_dataset(db_session: Session, map_id: int) -> None:
    image = np.arange(30000, dtype=np.uint8).reshape(100, 100, 3)
    kept = add_camera_example(
        session=db_session,
        map_id=map_id,
        seed=0,
        image_rgb=image,
        true_pose=(0, 0, 0),
        can_position=None,
        labels=CAMERA,
        labeller="human",
    ).id
    bare = add_camera_example(
        session=db_session,
        map_id=map_id,
        seed=0,
        image_rgb=image,
        true_pose=(0, 0, 0),
        can_position=None,
    ).id
    images, labels, ids = load_camera_dataset(session=db_session, ids=[bare, kept])
    assert ids == [kept]
    np.testing.assert_array_equal(images[0], image)
    np.testing.assert_array_equal(labels[0], [1, 0, 0, 1, 0, 0])
    assert labels.dtype == np.float32


def test_run_life_cycle(db_session: Session) -> None:
    first = add_training_run(
        session=db_session, kind="features", config={"epochs": 3}, example_ids=[3, 1]
    )
    second = add_training_run(session=db_session, kind="trashcan", config={}, example_ids=[])
    assert (first.status, first.config, first.example_ids) == ("queued", {"epochs": 3}, [3, 1])
    assert first.created_at.tzinfo is not None

    assert claim_next_training_run(session=db_session) == first.id
    assert claim_next_training_run(session=db_session) == second.id
    assert claim_next_training_run(session=db_session) is None
    assert not cancel_queued_run(session=db_session, id=first.id)  # running, not queued

    for epoch in (1, 2):
        add_training_epoch(
            session=db_session,
            run_id=first.id,
            epoch=epoch,
            train_loss=1.0 / epoch,
            train_total_error=2.0,
            train_accuracy=0.5,
            val_accuracy=0.25,
        )
    run = finish_training_run(
        session=db_session,
        id=first.id,
        status="completed",
        stop_reason="completed",
        best_val_accuracy=0.25,
        dataset_digest="a" * 64,
        checkpoint=b"weights",
    )
    assert (run.status, run.epochs_run, run.checkpoint, run.checkpoint_nbytes) == (
        "completed",
        2,
        b"weights",
        7,
    )
    assert run.finished_at is not None and run.started_at is not None
    assert [row.epoch for row in list_training_epochs(session=db_session, run_id=first.id)] == [
        1,
        2,
    ]
    rows, total = list_training_runs(session=db_session)
    assert total == 2 and [row.id for row in rows] == [second.id, first.id]
    assert [r.id for r in runs_with_status(session=db_session, statuses=["running"])] == [second.id]
    with pytest.raises(NotFound):
        finish_training_run(session=db_session, id=999, status="failed")
    with pytest.raises(ValueError, match="finished status"):
        finish_training_run(session=db_session, id=first.id, status="running")


def test_cancel_queued_run(db_session: Session) -> None:
    run = add_training_run(session=db_session, kind="features", config={}, example_ids=[])
    assert cancel_queued_run(session=db_session, id=run.id)
    stored = get_training_run(session=db_session, id=run.id)
    assert stored is not None and stored.status == "cancelled" and stored.finished_at is not None
    assert claim_next_training_run(session=db_session) is None
    assert not cancel_queued_run(session=db_session, id=999)


def test_promote_keeps_one_promoted_model_per_kind(db_session: Session) -> None:
    runs = [
        add_training_run(session=db_session, kind=kind, config={}, example_ids=[])
        for kind in ("features", "features", "trashcan")
    ]
    models = [
        add_trained_model(
            session=db_session,
            run_id=run.id,
            kind=run.kind,
            val_accuracy=0.5,
            confusion=[[1, 0], [0, 1]],
        )
        for run in runs
    ]
    assert promoted_model(session=db_session, kind="features") is None
    promote_model(session=db_session, id=models[2].id)
    promote_model(session=db_session, id=models[0].id)
    promote_model(session=db_session, id=models[1].id)
    assert promoted_model(session=db_session, kind="features").id == models[1].id
    assert promoted_model(session=db_session, kind="trashcan").id == models[2].id
    rows, total = list_trained_models(session=db_session, kind="features")
    assert total == 2 and [(row.id, row.promoted) for row in rows] == [
        (models[1].id, True),
        (models[0].id, False),
    ]
    assert rows[1].promoted_at is None and rows[0].promoted_at is not None
    assert rows[0].confusion == [[1, 0], [0, 1]]
    with pytest.raises(NotFound):
        promote_model(session=db_session, id=999)
