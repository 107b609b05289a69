"""The bound on what any policy can reach, and the planner's values, on a hand-made line."""

from __future__ import annotations

import numpy as np

from core.views.capture import CaptureSet
from core.views.training import ViewWorld, greedy_success, planner_values, reachable


def _line(feasible: list[list[int]]) -> ViewWorld:
    """Five grid poses on a line 1 m apart, stored views at poses 1 and 4, the destination
    at pose 4; ``feasible[s]`` lists the views feasible from pose ``s``."""
    n = 5
    poses = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    neighbors = np.array([[1, -1], [0, 2], [1, 3], [2, 4], [3, -1]])
    capture = CaptureSet(poses, np.zeros((n, 1, 1), np.uint8), neighbors, ("",) * n)
    views = np.array([1, 4])
    mask = np.zeros((n, 2), dtype=bool)
    for s, vs in enumerate(feasible):
        mask[s, vs] = True
    # one step towards each view's position (staying put when on it)
    move = np.array([[min(max(s + np.sign(v - s), 0), n - 1) for v in views] for s in range(n)])
    return ViewWorld(capture, views, tuple(np.flatnonzero(r) for r in mask), mask, move)


DEST = np.array([False, False, False, False, True])


def test_poses_linked_by_overlapping_areas_all_reach_the_destination():
    world = _line([[0], [0, 1], [0, 1], [1], [1]])
    assert reachable(world, DEST).tolist() == [True] * 5


def test_a_gap_between_the_areas_cuts_off_the_poses_behind_it():
    # pose 2 no longer sees view 1 (at pose 4): from 0..2 the only target is view 0 at
    # pose 1, and moving towards it never leaves 0..2
    world = _line([[0], [0], [0], [1], [1]])
    assert reachable(world, DEST).tolist() == [False, False, False, True, True]
    rng = np.random.default_rng(0)
    for _ in range(20):  # no values do better than the bound
        values = rng.normal(size=2)
        assert (
            greedy_success(world, values, DEST, np.random.default_rng(0))
            <= reachable(world, DEST).mean()
        )


def test_planner_values_are_minus_the_path_length_to_the_destination():
    world = _line([[0], [0, 1], [0, 1], [1], [1]])
    np.testing.assert_allclose(planner_values(world, DEST), [-3.0, 0.0])
    assert greedy_success(world, planner_values(world, DEST), DEST, np.random.default_rng(0)) == 1.0
