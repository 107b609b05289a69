"""Repositories: round trips, labels, counts, paging and training arrays."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from core.labels import DIRECTIONS, FEATURES
from storage.blobs import GRID_NBYTES, decode_grid, encode_grid
from storage.models import CAMERA_LABELS, GridExample, MapRow
from storage.repositories import (
    InvalidLabel,
    MapConflict,
    NotFound,
    add_camera_example,
    add_grid_example,
    count_labels,
    get_camera_example,
    get_grid_example,
    get_or_create_map,
    list_camera_examples,
    list_grid_examples,
    load_grid_dataset,
    map_digest,
    set_camera_labels,
    set_grid_labels,
)

ALL_WALLS = dict.fromkeys(DIRECTIONS, "wall")
MIXED = {"front": "opening", "left": "wall", "back": "door", "right": "undefined"}


@pytest.fixture
def office(db_session: Session) -> MapRow:
    return get_or_create_map(session=db_session, name="office", map_json='{"walls": []}')


def _grid(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, 2.0, size=(32, 32)).astype(np.float32)


def _add_grids(session: Session, map_row: MapRow, count: int) -> list[GridExample]:
    return [
        add_grid_example(
            session=session,
            map_id=map_row.id,
            seed=seed,
            occupancy_logodds=_grid(seed),
            true_pose=(1.0 + seed, 2.0, 0.5),
            odom_pose=(1.1 + seed, 1.9, 0.45),
            source="collect",
        )
        for seed in range(count)
    ]


# -- maps ---------------------------------------------------------------------


def test_get_or_create_map_is_idempotent(db_session: Session) -> None:
    first = get_or_create_map(session=db_session, name="office", map_json="{}")
    again = get_or_create_map(session=db_session, name="office", map_json="{}")
    assert again.id == first.id
    assert first.sha256 == map_digest("{}") and len(first.sha256) == 64
    assert db_session.scalar(text("SELECT count(*) FROM maps")) == 1


def test_get_or_create_map_refuses_changed_content_or_renamed_file(db_session: Session) -> None:
    get_or_create_map(session=db_session, name="office", map_json="{}")
    with pytest.raises(MapConflict, match="different content"):
        get_or_create_map(session=db_session, name="office", map_json='{"edited": true}')
    with pytest.raises(MapConflict, match="already stored as 'office'"):
        get_or_create_map(session=db_session, name="copy", map_json="{}")


# -- grid examples ------------------------------------------------------------


def test_grid_example_round_trip(db_session: Session, office: MapRow) -> None:
    grid = _grid(7)
    row = add_grid_example(
        session=db_session,
        map_id=office.id,
        seed=7,
        occupancy_logodds=grid,
        true_pose=(1.5, -2.25, 3.0),
        odom_pose=(1.4, -2.2, 2.9),
        source="live",
        oracle_labels=MIXED,
    )
    db_session.expire_all()

    loaded = get_grid_example(session=db_session, id=row.id)
    assert loaded is not None
    assert loaded.grid.dtype == np.float32 and loaded.grid.shape == (32, 32)
    np.testing.assert_array_equal(loaded.grid, grid)
    assert loaded.true_pose == (1.5, -2.25, 3.0)
    assert loaded.odom_pose == (1.4, -2.2, 2.9)
    assert loaded.oracle_labels == MIXED
    assert loaded.labels == dict.fromkeys(DIRECTIONS)
    assert loaded.labeller is None and loaded.labelled_at is None
    assert loaded.source == "live" and loaded.seed == 7 and loaded.map.name == "office"
    assert loaded.created_at.tzinfo is not None


def test_grid_blob_is_little_endian_float32_row_major() -> None:
    grid = np.arange(1024, dtype=np.float64).reshape(32, 32)
    blob = encode_grid(grid)
    assert len(blob) == GRID_NBYTES == 4096
    assert blob[4:8] == np.float32(1.0).astype("<f4").tobytes()  # element [0, 1]
    assert blob[32 * 4 : 32 * 4 + 4] == np.float32(32.0).astype("<f4").tobytes()  # [1, 0]
    np.testing.assert_array_equal(decode_grid(blob), grid.astype(np.float32))


@pytest.mark.parametrize(
    "bad", [np.zeros((32, 31)), np.full((32, 32), np.nan), np.zeros((32, 32, 1))]
)
def test_bad_grids_are_refused(db_session: Session, office: MapRow, bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="occupancy grid"):
        add_grid_example(
            session=db_session,
            map_id=office.id,
            seed=0,
            occupancy_logodds=bad,
            true_pose=(0, 0, 0),
            odom_pose=(0, 0, 0),
            source="live",
        )


def test_unknown_map_is_refused_by_the_foreign_key(db_session: Session) -> None:
    with pytest.raises(IntegrityError):
        add_grid_example(
            session=db_session,
            map_id=999_999,
            seed=0,
            occupancy_logodds=_grid(0),
            true_pose=(0, 0, 0),
            odom_pose=(0, 0, 0),
            source="live",
        )


def test_check_constraint_refuses_unknown_feature_in_sql(
    db_session: Session, office: MapRow
) -> None:
    row = _add_grids(db_session, office, 1)[0]
    with pytest.raises(IntegrityError), db_session.begin_nested():
        db_session.execute(
            text("UPDATE grid_examples SET label_front = 'window' WHERE id = :id"), {"id": row.id}
        )


def test_labels_set_and_counted(db_session: Session, office: MapRow) -> None:
    rows = _add_grids(db_session, office, 4)
    set_grid_labels(session=db_session, id=rows[0].id, labels=ALL_WALLS, labeller="human")
    set_grid_labels(session=db_session, id=rows[1].id, labels=MIXED, labeller="oracle")
    set_grid_labels(session=db_session, id=rows[2].id, labels=MIXED, labeller="human")
    db_session.expire_all()

    labelled = get_grid_example(session=db_session, id=rows[1].id)
    assert labelled is not None
    assert labelled.labels == MIXED and labelled.labeller == "oracle"
    assert labelled.labelled_at is not None and labelled.labelled_at.tzinfo is not None

    counts = count_labels(session=db_session)
    assert counts.labelled_grids == 3
    assert list(counts.by_direction) == list(DIRECTIONS)
    assert counts.by_direction["front"] == {"wall": 1, "opening": 2, "door": 0, "undefined": 0}
    assert counts.by_direction["back"] == {"wall": 1, "opening": 0, "door": 2, "undefined": 0}
    for direction in DIRECTIONS:
        assert list(counts.by_direction[direction]) == list(FEATURES)
        assert sum(counts.by_direction[direction].values()) == 3


def test_count_labels_on_an_empty_database(db_session: Session) -> None:
    counts = count_labels(session=db_session)
    assert counts.labelled_grids == 0
    assert counts.by_direction == {d: dict.fromkeys(FEATURES, 0) for d in DIRECTIONS}


def test_relabelling_replaces_the_labels(db_session: Session, office: MapRow) -> None:
    row = _add_grids(db_session, office, 1)[0]
    set_grid_labels(session=db_session, id=row.id, labels=ALL_WALLS, labeller="oracle")
    set_grid_labels(session=db_session, id=row.id, labels=MIXED, labeller="human")
    assert row.labels == MIXED and row.labeller == "human"
    assert count_labels(session=db_session).labelled_grids == 1


@pytest.mark.parametrize(
    ("labels", "labeller", "message"),
    [
        ({**ALL_WALLS, "up": "wall"}, "human", "unknown direction 'up'"),
        ({**ALL_WALLS, "left": "window"}, "human", "unknown feature 'window' for direction 'left'"),
        (dict.fromkeys(DIRECTIONS[:3], "wall"), "human", r"miss direction\(s\) \['right'\]"),
        (ALL_WALLS, "robot", "unknown labeller 'robot'"),
    ],
)  # fmt: skip
def test_bad_label_raises_and_leaves_the_row_unchanged(
    db_session: Session, office: MapRow, labels: dict[str, str], labeller: str, message: str
) -> None:
    row = _add_grids(db_session, office, 1)[0]
    set_grid_labels(session=db_session, id=row.id, labels=MIXED, labeller="oracle")
    db_session.flush()

    with pytest.raises(InvalidLabel, match=message):
        set_grid_labels(session=db_session, id=row.id, labels=labels, labeller=labeller)

    assert not db_session.dirty
    db_session.expire_all()
    reloaded = get_grid_example(session=db_session, id=row.id)
    assert reloaded is not None
    assert reloaded.labels == MIXED and reloaded.labeller == "oracle"


def test_invalid_label_is_a_value_error() -> None:
    assert issubclass(InvalidLabel, ValueError)


def test_labelling_an_unknown_id_raises_not_found(db_session: Session) -> None:
    with pytest.raises(NotFound, match="grid_examples has no row with id 12345"):
        set_grid_labels(session=db_session, id=12345, labels=ALL_WALLS, labeller="human")
    assert get_grid_example(session=db_session, id=12345) is None


def test_paging_and_the_labelled_filter(db_session: Session, office: MapRow) -> None:
    rows = _add_grids(db_session, office, 7)
    ids = [row.id for row in rows]
    for row in rows[::2]:  # ids[0], ids[2], ids[4], ids[6]
        set_grid_labels(session=db_session, id=row.id, labels=ALL_WALLS, labeller="human")

    page, total = list_grid_examples(session=db_session, offset=0, limit=3)
    assert [row.id for row in page] == ids[:3] and total == 7
    page, total = list_grid_examples(session=db_session, offset=6, limit=3)
    assert [row.id for row in page] == ids[6:] and total == 7
    page, total = list_grid_examples(session=db_session, offset=10, limit=3)
    assert page == [] and total == 7

    page, total = list_grid_examples(session=db_session, labelled=True, offset=1, limit=2)
    assert [row.id for row in page] == [ids[2], ids[4]] and total == 4
    page, total = list_grid_examples(session=db_session, labelled=False, limit=10)
    assert [row.id for row in page] == [ids[1], ids[3], ids[5]] and total == 3

    other = get_or_create_map(session=db_session, name="corridor", map_json="[]")
    page, total = list_grid_examples(session=db_session, map_id=other.id)
    assert page == [] and total == 0


@pytest.mark.parametrize(("offset", "limit"), [(-1, 10), (0, 0), (0, 1001)])
def test_bad_pages_are_refused(db_session: Session, offset: int, limit: int) -> None:
    with pytest.raises(ValueError, match="offset|limit"):
        list_grid_examples(session=db_session, offset=offset, limit=limit)


def test_load_grid_dataset(db_session: Session, office: MapRow) -> None:
    rows = _add_grids(db_session, office, 4)
    set_grid_labels(session=db_session, id=rows[0].id, labels=ALL_WALLS, labeller="human")
    set_grid_labels(session=db_session, id=rows[2].id, labels=MIXED, labeller="oracle")

    grids, labels, ids = load_grid_dataset(session=db_session)
    assert ids == [rows[0].id, rows[2].id]
    assert grids.shape == (2, 32, 32) and grids.dtype == np.float32
    assert labels.dtype == np.int64
    np.testing.assert_array_equal(grids[1], _grid(2))
    np.testing.assert_array_equal(labels, [[0, 0, 0, 0], [1, 0, 2, 3]])

    grids, labels, ids = load_grid_dataset(
        session=db_session, ids=[rows[3].id, rows[0].id], labelled_only=False
    )
    assert ids == [rows[3].id, rows[0].id]
    np.testing.assert_array_equal(grids[0], _grid(3))
    np.testing.assert_array_equal(labels, [[-1, -1, -1, -1], [0, 0, 0, 0]])

    with pytest.raises(NotFound):
        load_grid_dataset(session=db_session, ids=[rows[0].id, 999_999])

    other = get_or_create_map(session=db_session, name="corridor", map_json="[]")
    grids, labels, ids = load_grid_dataset(session=db_session, map_id=other.id)
    assert grids.shape == (0, 32, 32) and labels.shape == (0, 4) and ids == []


# -- camera examples ----------------------------------------------------------


def test_camera_example_round_trip_and_labels(db_session: Session, office: MapRow) -> None:
    image = np.random.default_rng(3).integers(0, 256, size=(100, 100, 3), dtype=np.uint8)
    row = add_camera_example(
        session=db_session,
        map_id=office.id,
        seed=3,
        image_rgb=image,
        true_pose=(0.5, 0.25, -1.0),
        can_position="by_the_door",
        can_bearing_rad=0.3,
        can_distance_m=1.75,
    )
    assert row.labels == dict.fromkeys(CAMERA_LABELS)
    flags = {"left": False, "front": True, "right": False, "far": False, "near": True,
             "very_near": False}  # fmt: skip
    set_camera_labels(session=db_session, id=row.id, labels=flags, labeller="human")
    db_session.expire_all()

    loaded = get_camera_example(session=db_session, id=row.id)
    assert loaded is not None
    np.testing.assert_array_equal(loaded.image_rgb, image)
    assert loaded.image_rgb.dtype == np.uint8
    assert loaded.labels == flags and loaded.labeller == "human"
    assert loaded.can_position == "by_the_door"
    assert (loaded.can_bearing_rad, loaded.can_distance_m) == (0.3, 1.75)
    assert loaded.true_pose == (0.5, 0.25, -1.0)

    page, total = list_camera_examples(session=db_session, labelled=True)
    assert [r.id for r in page] == [row.id] and total == 1
    assert list_camera_examples(session=db_session, labelled=False) == ([], 0)

    with pytest.raises(InvalidLabel, match="very_near"):
        set_camera_labels(session=db_session, id=row.id, labels={"left": True}, labeller="human")
    with pytest.raises(NotFound):
        set_camera_labels(session=db_session, id=999_999, labels=flags, labeller="human")


def test_camera_image_must_be_uint8(db_session: Session, office: MapRow) -> None:
    with pytest.raises(ValueError, match="uint8"):
        add_camera_example(
            session=db_session,
            map_id=office.id,
            seed=0,
            image_rgb=np.zeros((100, 100, 3), dtype=np.float32),
            true_pose=(0, 0, 0),
            can_position=None,
        )
