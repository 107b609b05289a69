"""Where the stored views go: travel distances, weights, doorways and corridor junctions."""

from __future__ import annotations

import numpy as np
import pytest

from core.views.capture import (
    CaptureSet,
    choose_stored_views,
    junction_poses,
    lattice_neighbors,
    travel_distances,
)
from core.world import load_world


def _u_shape() -> tuple[np.ndarray, np.ndarray]:
    """Poses on a U: up x = 0 (y 0..4), across y = 4, down x = 2 (y 4..0): 11 poses, the
    arms 2 m apart in a straight line but 10 m apart along the U."""
    pts = [(0, y) for y in range(5)] + [(1, 4)] + [(2, y) for y in range(4, -1, -1)]
    xy = np.array(pts, dtype=float)
    nb = np.full((len(xy), 2), -1)
    for i in range(len(xy)):
        links = [j for j in (i - 1, i + 1) if 0 <= j < len(xy)]
        nb[i, : len(links)] = links
    return xy, nb


def test_travel_distances_follow_the_links():
    xy, nb = _u_shape()
    d = travel_distances(xy, nb)
    assert d[0, 10] == pytest.approx(10.0)  # around the U, not the 2 m across
    assert d[4, 6] == pytest.approx(2.0)
    np.testing.assert_allclose(d, d.T)
    nb[5] = -1  # cut the U at its middle pose
    nb[4, 1] = nb[6, 0] = -1
    assert np.isinf(travel_distances(xy, nb)[0, 10])


def test_farthest_point_sampling_over_travel_distance_and_weights():
    xy, nb = _u_shape()
    rng = np.random.default_rng(0)
    straight = choose_stored_views(xy, 2, rng, include=[0])
    travel = choose_stored_views(xy, 2, rng, include=[0], distances=travel_distances(xy, nb))
    assert straight.tolist() == [0, 6] and travel.tolist() == [0, 10]
    # weights count a pose's distance more: the heavy arm x = 2 gets the views
    w = np.where(xy[:, 0] == 2, 3.0, 1.0)
    chosen = choose_stored_views(
        xy, 4, rng, include=[5], distances=travel_distances(xy, nb), weights=w
    )
    assert sum(xy[c, 0] == 2 for c in chosen[1:]) >= 2
    with pytest.raises(ValueError, match="positive"):
        choose_stored_views(xy, 3, rng, weights=np.zeros(len(xy)))
    with pytest.raises(ValueError, match="distances must be"):
        choose_stored_views(xy, 3, rng, distances=np.zeros((3, 3)))


def test_junctions_of_the_built_in_map_are_its_corridor_corners_and_crossings():
    world = load_world()
    xy = np.asarray(world.nodes.xy, dtype=float)
    rooms = tuple(world.room_at(p + 1e-6) or "" for p in xy)
    cap = CaptureSet(
        np.column_stack([xy, np.zeros(len(xy))]),
        np.zeros((len(xy), 1, 1), np.uint8),
        lattice_neighbors(world, xy),
        rooms,
    )
    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    found = {tuple(np.round(xy[j]).astype(int)) for j in junction_poses(cap, corridors)}
    # the four corners, the middle corridor's two ends, and (25, 16) outside the Lab's north
    # door (whose doorway pose (25, 15) lies inside the corridor's rectangle)
    assert found == {(4, 4), (18, 4), (32, 4), (4, 16), (18, 16), (25, 16), (32, 16)}


def test_room_centres_are_one_pose_in_the_middle_of_each_room():
    from core.views.capture import capture_grid, room_centre_poses

    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    centres = room_centre_poses(world, cap)
    xy = cap.poses[:, :2]
    # rooms A, B and the Lab, in the world's order; the corridors get none
    assert [cap.rooms[c] for c in centres] == [r.name for r in world.rooms if r.kind == "room"]
    for c in centres:
        inside = xy[[r == cap.rooms[c] for r in cap.rooms]]
        mid = inside.mean(axis=0)
        assert np.linalg.norm(xy[c] - mid) == pytest.approx(
            np.linalg.norm(inside - mid, axis=1).min()
        )
        assert np.linalg.norm(xy[c] - mid) < 1.0  # the lattice is 1 m


def test_the_layout_stores_doorways_then_junctions_then_spreads_the_rest():
    from core.views.capture import (
        capture_grid,
        doorway_poses,
        room_centre_poses,
        stored_view_layout,
    )

    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    doors = doorway_poses(world, cap.poses[:, :2])
    centres = room_centre_poses(world, cap)
    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    junctions = junction_poses(cap, corridors)
    # too few views for the rooms' centres after the doorways: the doorways stay
    few = stored_view_layout(world, cap, len(doors) + 1, np.random.default_rng(1))
    assert few[: len(doors)].tolist() == doors.tolist() and few[-1] == centres[0]
    # one place more: the first junction keeps its place and the centres take the rest
    n = len(doors) + len(centres) + 1
    some = stored_view_layout(world, cap, n, np.random.default_rng(1))
    assert some.tolist() == [*doors, junctions[0], *centres]
    views = stored_view_layout(world, cap, 43, np.random.default_rng(1))
    assert len(set(views.tolist())) == 43
    assert set(doors.tolist()) | set(junctions.tolist()) <= set(views.tolist())
    in_corridor = np.array([cap.rooms[v] in corridors for v in views])
    share = np.mean([r in corridors for r in cap.rooms])  # 0.28 of the poses
    assert in_corridor.mean() > 2 * share  # corridors count three times
    # every room holds a view besides its doorways (B's doorway view alone cannot teach B)
    for room in (r.name for r in world.rooms if r.kind == "room"):
        assert any(cap.rooms[v] == room and v not in doors for v in views)


def test_inner_views_stand_two_metres_inside_every_open_doorway():
    from core.views.capture import (
        capture_grid,
        doorway_poses,
        inner_door_poses,
        junction_poses,
        stored_view_layout,
    )

    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    xy = cap.poses[:, :2]
    inner = inner_door_poses(world, cap)
    # the four open doors into rooms, in the world's order (A's west door is closed)
    assert xy[inner].tolist() == [[11, 7], [12, 19], [25, 13], [21, 10]]
    doors = [d for d in world.doors if d.open]
    for pose, door in zip(inner, doors, strict=True):
        assert cap.rooms[pose] == door.leads_to
        assert np.linalg.norm(xy[pose] - np.asarray(door.center)) == pytest.approx(2.0)
    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    first = [*doorway_poses(world, xy), *junction_poses(cap, corridors)]
    views = stored_view_layout(world, cap, 43, np.random.default_rng(1), inner_views=True)
    assert views[len(first) : len(first) + len(inner)].tolist() == inner.tolist()
    without = stored_view_layout(world, cap, 43, np.random.default_rng(1))
    assert not set(inner.tolist()) <= set(without.tolist())  # the option adds them
