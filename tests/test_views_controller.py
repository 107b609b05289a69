"""The homing controller on a hand-made line of views (no images)."""

from __future__ import annotations

import numpy as np

from core.views.capture import CaptureSet, choose_stored_views
from core.views.training import (
    ViewWorld,
    decision_due,
    greedy_success,
    reachable,
    target_candidates,
)


def _line_world(n: int = 7) -> ViewWorld:
    """Poses 0..n-1 on a line, views at poses 0, 3 and 6; each view feasible within 3 poses,
    ``at_view`` on its own pose; one step moves one pose towards the view."""
    xy = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    poses = np.column_stack([xy, np.zeros(n)])
    nb = np.array([[i - 1 if i > 0 else -1, i + 1 if i < n - 1 else -1] for i in range(n)])
    cap = CaptureSet(poses, np.zeros((n, 120, 720), np.uint8), nb, ("",) * n)
    views = np.array([0, 3, 6])
    feas = np.abs(np.arange(n)[:, None] - views[None]) <= 3
    at = np.arange(n)[:, None] == views[None]
    move = np.clip(np.arange(n)[:, None] + np.sign(views[None] - np.arange(n)[:, None]), 0, n - 1)
    move = np.where(at, np.arange(n)[:, None], move)
    return ViewWorld(cap, views, tuple(np.flatnonzero(r) for r in feas), feas, move, at)


def test_decides_at_area_borders_and_at_the_target():
    world = _line_world()
    values = np.array([0.0, 1.0, 2.0])  # view 2 (pose 6) is best but infeasible from 0
    pose, previous, target = np.array([0]), np.array([0]), np.array([-1])
    path, targets = [0], []
    for _ in range(10):
        cand = target_candidates(world, pose)
        best = np.argmax(np.where(cand, values[None], -np.inf), axis=1)
        target = np.where(decision_due(world, pose, previous, target), best, target)
        targets.append(int(target[0]))
        previous, pose = pose, world.move[pose, target]
        path.append(int(pose[0]))
    # towards view 1 until view 2 becomes feasible at pose 3 (a border), on to view 2; at
    # view 2 only view 1 is left, and the robot keeps that target inside the area it is in
    # (poses 5 and 4) until it crosses the next border at pose 3 and turns back to view 2
    assert path == [0, 1, 2, 3, 4, 5, 6, 5, 4, 3, 4]
    assert targets == [1, 1, 1, 2, 2, 2, 1, 1, 1, 2]


def test_candidates_leave_out_the_view_stood_at():
    world = _line_world()
    cand = target_candidates(world, np.array([0, 1, 3]))
    assert cand.tolist() == [[False, True, False], [True, True, False], [True, False, True]]


def test_greedy_success_line():
    world = _line_world()
    dest = np.zeros(7, dtype=bool)
    dest[6] = True
    assert greedy_success(world, np.array([0.0, 1.0, 2.0]), dest, np.random.default_rng(0)) == 1.0
    # values falling towards the goal send every robot away from it: without memory the
    # rate measures the values, not a search by the controller (with memory, see
    # tests/test_views_memory.py)
    falling = np.array([2.0, 1.0, 0.0])
    assert np.isclose(
        greedy_success(world, falling, dest, np.random.default_rng(0), memory=False), 1 / 7
    )


def test_with_no_feasible_view_the_robots_step_to_random_neighbours():
    world = _line_world()
    dest = np.zeros(7, dtype=bool)
    dest[6] = True
    blind = ViewWorld(
        world.capture,
        world.views,
        tuple(np.zeros(0, np.int64) for _ in range(7)),
        np.zeros((7, 3), dtype=bool),
        world.move,
        np.zeros((7, 3), dtype=bool),
    )
    values = np.array([0.0, 1.0, 2.0])
    # one step: the goal pose, and the robot at pose 5 when it draws 6 of its neighbours 4
    # and 6 (each with probability 1/2): 400 seeds, within 4 sigma of (1 + 1/2) / 7
    once = [greedy_success(blind, values, dest, np.random.default_rng(k), 1) for k in range(400)]
    assert set(np.round(np.multiply(once, 7)).tolist()) == {1.0, 2.0}
    assert abs(np.mean(once) * 7 - 1.5) < 4 * 0.5 / np.sqrt(400)
    # the same seed, the same draws
    assert greedy_success(blind, values, dest, np.random.default_rng(3)) == greedy_success(
        blind, values, dest, np.random.default_rng(3)
    )
    # a random walk on seven poses mostly arrives within 100 steps (a 1-D walk from the far
    # end takes 36 steps on average); no values steer it, so any values give the same rate
    many = greedy_success(blind, values, dest, np.random.default_rng(1))
    assert many > 0.7
    assert greedy_success(blind, -values, dest, np.random.default_rng(1)) == many
    # and the bound counts those steps: every pose may reach the goal by chance, none by
    # homing on a view
    assert reachable(blind, dest).all()
    assert reachable(blind, dest, wander=False).tolist() == dest.tolist()


def test_choose_stored_views_includes_doorways():
    xy = np.column_stack([np.arange(20, dtype=float), np.zeros(20)])
    chosen = choose_stored_views(xy, 5, np.random.default_rng(0), include=[7, 12])
    assert list(chosen[:2]) == [7, 12] and len(set(chosen.tolist())) == 5


def _pocket_world() -> ViewWorld:
    """Poses 0..3 on a line, one view at pose 1 feasible from poses 0 and 1 only: at pose 1
    the only feasible view is the one the robot stands at (towards it, the grid's nearest
    neighbour, pose 0). The destination is pose 3, which no view sees."""
    n = 4
    poses = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    nb = np.array([[i - 1 if i > 0 else -1, i + 1 if i < n - 1 else -1] for i in range(n)])
    cap = CaptureSet(poses, np.zeros((n, 120, 720), np.uint8), nb, ("",) * n)
    feas = np.array([[True], [True], [False], [False]])
    at = np.array([[False], [True], [False], [False]])
    move = np.array([[1], [0], [1], [2]])
    return ViewWorld(cap, np.array([1]), tuple(np.flatnonzero(r) for r in feas), feas, move, at)


def test_a_robot_standing_at_its_only_feasible_view_steps_at_random():
    """As the live controller does: a view stood at has no direction, so it is never the
    target; a robot left with no other candidate wanders. Before, the emulated robot chose
    the view it stood at and went back and forth between poses 0 and 1 (success and bound
    0.5)."""
    world = _pocket_world()
    dest = np.array([False, False, False, True])
    assert target_candidates(world, np.array([0, 1])).tolist() == [[True], [False]]
    assert reachable(world, dest).tolist() == [True, True, True, True]
    assert greedy_success(world, np.array([1.0]), dest, np.random.default_rng(0)) == 1.0
