"""The column-profile pose difference on rendered panoramas with known poses."""

from __future__ import annotations

import numpy as np
import pytest

from core.geometry import cast_rays
from core.sim.camera import render_panorama
from core.sim.lighting import Lighting
from core.views.columns import ColumnEstimate, column_features, column_pose_difference
from core.views.posediff import column_ranges
from core.world import load_world


@pytest.fixture(scope="module")
def world():
    return load_world()


def _columns(world, pose):
    pan = render_panorama(world, pose, Lighting.neutral())
    return column_features(pan, column_ranges(pan))


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _in_sight(world, a, b) -> bool:
    d = np.asarray(b[:2]) - np.asarray(a[:2])
    dist = float(np.hypot(*d))
    hit = cast_rays(np.asarray(a[:2]), (d / dist)[None], world.segments.a, world.segments.b,
                    max_range=dist)  # fmt: skip
    return not np.isfinite(hit.distance[0])


def test_recovers_rotation_direction_and_distance_in_a_room(world):
    """4 m apart in room A, turned by 1 rad: the stored view's position and
    heading come back from the columns alone."""
    stored, current = (12.5, 9.0, 0.5), (8.7, 7.8, -0.5)
    est = column_pose_difference(_columns(world, stored), _columns(world, current))
    assert isinstance(est, ColumnEstimate) and est.feasible
    d = np.subtract(stored[:2], current[:2])
    assert abs(_wrap(est.rotation - (stored[2] - current[2]))) < np.radians(6)
    truth = np.arctan2(d[1], d[0]) - current[2]
    direction = np.arctan2(est.translation[1], est.translation[0])
    assert abs(_wrap(direction - truth)) < np.radians(10)
    # camera heights: the camera is 1 m above the floor in render_panorama
    assert np.hypot(*est.translation) == pytest.approx(np.hypot(*d), rel=0.15)


def test_feasible_pairs_are_in_sight_and_point_the_right_way(world):
    """Over random pose pairs up to 8 m apart, most pairs in sight 1-5 m apart are feasible,
    and nearly every feasible pair is in sight with a direction within 45 degrees."""
    rng = np.random.default_rng(3)
    xy = np.asarray(world.nodes.xy, dtype=np.float64)
    feasible = wrong = near_sight = near_found = 0
    for _ in range(160):
        i, j = rng.integers(len(xy), size=2)
        dist = float(np.hypot(*(xy[j] - xy[i])))
        if not 1.0 <= dist <= 8.0:
            continue
        a = (*xy[i], rng.uniform(-np.pi, np.pi))
        b = (*xy[j], rng.uniform(-np.pi, np.pi))
        sight = _in_sight(world, a, b)
        est = column_pose_difference(_columns(world, b), _columns(world, a))
        ok = est is not None and est.feasible
        if sight and dist <= 5.0:
            near_sight += 1
            near_found += ok
        if ok:
            feasible += 1
            truth = np.arctan2(b[1] - a[1], b[0] - a[0]) - a[2]
            got = np.arctan2(est.translation[1], est.translation[0])
            wrong += (not sight) or abs(_wrap(got - truth)) > np.radians(45)
    assert near_sight >= 10 and near_found / near_sight >= 0.5
    assert feasible >= 10 and wrong / feasible <= 0.1


@pytest.mark.parametrize(
    ("current", "stored"),
    [((8.0, 8.0, 1.3266), (11.0, 20.0, -0.939)), ((8.0, 8.0, 1.3266), (10.0, 20.0, 3.1228))],
)
def test_a_smaller_room_seen_from_a_larger_one_puts_walls_in_free_floor(world, current, stored):
    """From room A, views in room B (no line of sight; poses of the teaching experiment's
    capture grid): a corner of B fits A's walls well enough for the column check's counts,
    but B's other walls then stand inside the floor A shows free, so the pair is rejected."""
    assert not _in_sight(world, current, stored)
    est = column_pose_difference(_columns(world, stored), _columns(world, current))
    assert est is not None
    assert est.agreeing >= 70 and est.geometric >= 200  # the counts alone would accept it
    assert est.conflicting > 100 and not est.consistent and not est.feasible


def test_true_pairs_rarely_put_walls_in_free_floor(world):
    """Over random pairs in line of sight 1-5 m apart that the counts accept, the stored walls
    stand in free floor in few columns."""
    rng = np.random.default_rng(5)
    nodes = np.asarray(world.nodes.xy, dtype=float)
    conflicts = []
    while len(conflicts) < 25:
        i, j = rng.integers(len(nodes), size=2)
        d = float(np.hypot(*(nodes[i] - nodes[j])))
        if not 1.0 <= d <= 5.0 or not _in_sight(world, nodes[i], nodes[j]):
            continue
        a = (*nodes[i], rng.uniform(-np.pi, np.pi))
        b = (*nodes[j], rng.uniform(-np.pi, np.pi))
        est = column_pose_difference(_columns(world, b), _columns(world, a))
        if est is not None and est.agreeing >= 70 and est.geometric >= 200:
            conflicts.append(est.conflicting)
    assert np.mean(np.array(conflicts) <= 30) >= 0.9


def test_one_vote_per_column_and_cell_equals_the_unique_of_the_encoded_votes():
    from core.views.columns import _one_vote_per_column

    rng = np.random.default_rng(4)
    for _ in range(50):
        n_cols = int(rng.integers(1, 40))
        per_col = rng.integers(1, 4, size=n_cols)  # each current column has 1-3 pairs
        ia = np.repeat(np.arange(n_cols), per_col)
        # each row (a rotation) has its own 6 cells, as the vote grid's index holds the
        # rotation; few of them, so that repeats within and across columns are common
        cell = rng.integers(0, 6, size=(7, len(ia))) + 6 * np.arange(7)[:, None]
        cell[rng.random(cell.shape) < 0.2] = -1  # outside the grid
        want = np.unique((cell * n_cols + ia[None])[cell >= 0]) // n_cols
        got = _one_vote_per_column(cell, ia, 3)
        assert np.array_equal(np.sort(got), np.sort(want))


def test_distinct_columns_counts_as_unique_does():
    from core.views.columns import _distinct_columns

    rng = np.random.default_rng(5)
    for size in (0, 1, 5, 700, 3000):
        cols = rng.integers(0, 720, size=size)
        assert _distinct_columns(cols) == len(np.unique(cols))
