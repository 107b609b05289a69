"""The ground-truth feature oracle on the built-in office map and on a tiny map."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.labels import FEATURE_INDEX, FEATURES
from core.perception.oracle import oracle_features, oracle_features_batch
from core.world import World, load_world, world_from_dict

EAST, NORTH, WEST, SOUTH = 0.0, np.pi / 2, np.pi, -np.pi / 2


@cache
def office() -> World:
    return load_world()


def names(features: np.ndarray) -> tuple[str, ...]:
    return tuple(FEATURES[i] for i in features)


@pytest.mark.parametrize(
    ("pose", "expected"),
    [
        # Node "1" in the south corridor facing along it: the paper's example.
        ((10.0, 4.0, EAST), ("opening", "wall", "opening", "wall")),
        ((10.0, 4.0, WEST), ("opening", "wall", "opening", "wall")),
        # Below the open door of room A (centre (11, 5)).
        ((11.0, 4.0, NORTH), ("door", "opening", "wall", "opening")),
        ((11.0, 4.0, EAST), ("opening", "door", "opening", "wall")),
        # Node "2", the east end of the south corridor: wall ahead, east corridor to the left.
        ((32.0, 4.0, EAST), ("wall", "opening", "opening", "wall")),
        # Node "3", the junction with the middle corridor.
        ((18.0, 4.0, EAST), ("opening", "opening", "opening", "wall")),
        ((18.0, 4.0, NORTH), ("opening", "opening", "wall", "opening")),
        # Node "6", the south-west corner.
        ((4.0, 4.0, NORTH), ("opening", "wall", "wall", "opening")),
        # The closed door of room A in the west corridor still counts as a door.
        ((4.0, 10.0, EAST), ("door", "opening", "wall", "opening")),
        # The middle corridor beside the Lab's west door (19, 10).
        ((18.0, 10.0, NORTH), ("opening", "wall", "opening", "door")),
    ],
)
def test_office_poses(pose, expected):
    features = oracle_features(office(), pose)
    assert features.shape == (4,) and features.dtype == np.int64
    assert names(features) == expected


def test_a_door_too_far_is_not_a_door():
    # At (11, 6.5) inside room A facing north the door (11, 5) is 1.5 m behind: a door.
    assert names(oracle_features(office(), (11.0, 6.5, NORTH)))[2] == "door"
    # At (11, 7.5) it is 2.5 m away: no longer reported.
    assert names(oracle_features(office(), (11.0, 7.5, NORTH)))[2] != "door"
    # A door along the robot's line of travel, in a wall parallel to it, is not ahead.
    assert names(oracle_features(office(), (9.5, 4.6, EAST)))[0] == "opening"


TINY_MAP = {
    "name": "tiny",
    "walls": [
        {"id": "south", "a": [0, 0], "b": [10, 0]},
        {"id": "east", "a": [10, 0], "b": [10, 2]},
        {"id": "north", "a": [10, 2], "b": [0, 2]},
        {"id": "west", "a": [0, 2], "b": [0, 0], "material": "rough"},
        {"id": "r_west", "a": [4, 2], "b": [4, 4]},
        {"id": "r_north", "a": [4, 4], "b": [6, 4]},
        {"id": "r_east", "a": [6, 4], "b": [6, 2]},
    ],
    "doors": [
        {
            "id": "d",
            "wall": "north",
            "center": [5, 2],
            "width": 0.9,
            "open": False,
            "leads_to": "R",
        },
    ],
    "rooms": [
        {"name": "C", "kind": "corridor", "polygon": [[0, 0], [10, 0], [10, 2], [0, 2]]},
        {"name": "R", "polygon": [[4, 2], [6, 2], [6, 4], [4, 4]]},
    ],
    "starts": {"home": {"x": 1, "y": 1, "theta": 0}},
}


def test_tiny_map():
    world = world_from_dict(TINY_MAP)
    # At the west end: corridor ahead, walls left, behind (1 m) and right.
    assert names(oracle_features(world, (1.0, 1.0, EAST))) == ("opening", "wall", "wall", "wall")
    # 2.5 m from the west wall: neither near enough for a wall nor far enough for an opening.
    assert names(oracle_features(world, (2.5, 1.0, WEST)))[0] == "undefined"
    assert names(oracle_features(world, (3.5, 1.0, WEST)))[0] == "opening"
    # Under the closed door, facing east: door on the left.
    assert names(oracle_features(world, (5.0, 1.0, EAST)))[1] == "door"
    # Without doors the same pose sees a wall there.
    doorless = world_from_dict({**TINY_MAP, "doors": []})
    assert names(oracle_features(doorless, (5.0, 1.0, EAST)))[1] == "wall"


def test_a_door_hidden_behind_a_screen_is_not_a_door():
    screen = {"id": "screen", "a": [4.5, 1.2], "b": [5.5, 1.2], "material": "rough"}
    world = world_from_dict({**TINY_MAP, "walls": [*TINY_MAP["walls"], screen]})
    assert names(oracle_features(world, (5.0, 0.4, NORTH)))[0] == "wall"
    assert names(oracle_features(world_from_dict(TINY_MAP), (5.0, 0.4, NORTH)))[0] == "door"


@settings(max_examples=50, deadline=None)
@given(
    st.floats(3.4, 32.6),
    st.floats(3.4, 4.6),
    st.floats(-np.pi, np.pi),
)
def test_turning_left_by_90_degrees_shifts_the_directions(x, y, theta):
    world = office()
    before = oracle_features(world, (x, y, theta))
    after = oracle_features(world, (x, y, theta + np.pi / 2))
    # The new front is the old left, the new left the old back, and so on.
    np.testing.assert_array_equal(after, np.roll(before, -1))


def test_batch_agrees_with_single_poses():
    rng = np.random.default_rng(3)
    poses = np.column_stack(
        [rng.uniform(3.5, 32.5, 40), rng.uniform(3.5, 4.5, 40), rng.uniform(-np.pi, np.pi, 40)]
    )
    batch = oracle_features_batch(office(), poses)
    assert batch.shape == (40, 4)
    for pose, row in zip(poses, batch, strict=True):
        np.testing.assert_array_equal(row, oracle_features(office(), pose))
    assert set(np.unique(batch).tolist()) <= set(FEATURE_INDEX.values())
