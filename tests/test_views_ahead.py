"""Views ahead: a stored view wherever the robot, going one way along a corridor, has none."""

from __future__ import annotations

import numpy as np
import pytest

from core.geometry import line_of_sight
from core.views.ahead import corridor_steps, views_ahead
from core.views.capture import (
    CaptureSet,
    capture_grid,
    doorway_poses,
    junction_poses,
    step_towards,
    stored_view_layout,
    travel_distances,
)
from core.views.posediff import PoseDiff
from core.world import load_world


def _line(n: int = 10) -> CaptureSet:
    """``n`` poses 1 m apart on the x axis, each linked to the next."""
    xy = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    nb = np.full((n, 2), -1)
    for i in range(n):
        links = [j for j in (i - 1, i + 1) if 0 <= j < n]
        nb[i, : len(links)] = links
    return CaptureSet(np.column_stack([xy, np.zeros(n)]), np.zeros((n, 1, 1), np.uint8), nb,
                      ("corridor",) * n)  # fmt: skip


def _within(capture: CaptureSet, reach: float):
    """An estimate feasible within ``reach`` metres, at the view within 0.5 m."""
    xy = capture.poses[:, :2]

    def estimate(s: int, v: int) -> PoseDiff:
        d = float(np.linalg.norm(xy[s] - xy[v]))
        return PoseDiff(0.0, 0.0, 1, 1, 1.0, 0.0, d < 0.5, d <= reach, d)

    return estimate


def _covered(capture: CaptureSet, links: np.ndarray, views, estimate) -> np.ndarray:
    """(E,) bool: some view is a candidate at the link's start and the step goes its way."""
    xy, nb = capture.poses[:, :2], capture.neighbors
    out = np.zeros(len(links), dtype=bool)
    for k, (s, c) in enumerate(links):
        cand = [v for v in views if v != s and estimate(s, v).feasible
                and not estimate(s, v).at_view]  # fmt: skip
        out[k] = bool(cand) and c in step_towards(xy, nb, int(s), xy[cand])
    return out


def test_step_towards_is_the_neighbour_nearest_the_target():
    cap = _line(5)
    xy = cap.poses[:, :2]
    steps = step_towards(xy, cap.neighbors, 2, np.array([[4.0, 0.0], [0.0, 0.0], [2.0, 3.0]]))
    assert steps.tolist() == [3, 1, 1]  # ahead, behind, and a tie broken by the first link
    lonely = np.full((5, 2), -1)
    assert step_towards(xy, lonely, 2, xy[[0, 4]]).tolist() == [2, 2]


def test_corridor_steps_go_both_ways_between_the_given_poses():
    cap = _line(5)
    links = {tuple(e) for e in corridor_steps(cap, np.array([1, 2, 3])).tolist()}
    assert links == {(1, 2), (2, 1), (2, 3), (3, 2)}


def test_views_ahead_cover_every_link_of_a_corridor_both_ways():
    cap = _line(10)
    walk = np.arange(10)
    estimate = _within(cap, 2.0)
    dist = travel_distances(cap.poses[:, :2], cap.neighbors)
    added = views_ahead(cap, walk, estimate, [0], dist)
    views = [0, *added]
    links = corridor_steps(cap, walk)
    assert _covered(cap, links, views, estimate).all()
    assert not _covered(cap, links, [0], estimate).all()  # the first view alone does not
    # each view covers at most 4 of the 18 links: the cover is near the fewest possible
    assert 5 <= len(views) <= 7
    assert len(set(views)) == len(views)


def test_views_ahead_add_nothing_where_no_view_is_feasible():
    cap = _line(6)
    dist = travel_distances(cap.poses[:, :2], cap.neighbors)
    assert views_ahead(cap, np.arange(6), _within(cap, 0.1), [0], dist) == []


def test_views_farther_than_the_radius_are_not_tried():
    cap = _line(10)
    dist = travel_distances(cap.poses[:, :2], cap.neighbors)
    tried: set[tuple[int, int]] = set()
    inner = _within(cap, 20.0)

    def estimate(s: int, v: int) -> PoseDiff:
        tried.add((s, v))
        return inner(s, v)

    views_ahead(cap, np.arange(10), estimate, [0], dist, radius=3.0)
    assert tried and max(abs(s - v) for s, v in tried) == 3


def test_the_built_in_layout_covers_every_corridor_link_with_views_ahead():
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    xy = cap.poses[:, :2]
    sight = line_of_sight(xy, xy, world.segments.a, world.segments.b)

    def estimate(s: int, v: int) -> PoseDiff:  # ideal perception within 4 m
        d = float(np.linalg.norm(xy[s] - xy[v]))
        return PoseDiff(0.0, 0.0, 1, 1, 1.0, 0.0, d < 0.5, bool(sight[s, v]) and d <= 4.0, d)

    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    doors = doorway_poses(world, xy)
    walk = np.array(sorted({*[s for s, r in enumerate(cap.rooms) if r in corridors],
                            *doors.tolist()}))  # fmt: skip
    links = corridor_steps(cap, walk)
    views = stored_view_layout(world, cap, 80, np.random.default_rng(1), estimate)
    first = [*doors.tolist(), *junction_poses(cap, corridors).tolist()]
    assert views[: len(first)].tolist() == first  # doorways and junctions still come first
    assert _covered(cap, links, views.tolist(), estimate).all()
    plain = stored_view_layout(world, cap, 80, np.random.default_rng(1))
    assert not _covered(cap, links, plain.tolist(), estimate).all()
    with pytest.raises(ValueError, match="n_views"):
        stored_view_layout(world, cap, 0, np.random.default_rng(1), estimate)


def test_views_ahead_start_from_nothing_when_nothing_is_stored():
    cap = _line(6)
    dist = travel_distances(cap.poses[:, :2], cap.neighbors)
    estimate = _within(cap, 2.0)
    added = views_ahead(cap, np.arange(6), estimate, [], dist)
    assert _covered(cap, corridor_steps(cap, np.arange(6)), added, estimate).all()
