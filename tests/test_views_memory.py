"""The controller's trip memory: abandoned targets wait, and the robot does not search."""

from __future__ import annotations

import numpy as np
import pytest

from core.views.capture import CaptureSet
from core.views.memory import ABANDON_STEPS, TripMemory
from core.views.training import ViewWorld, greedy_success, reachable, target_candidates
from tests.test_views_controller import _line_world


def test_a_dropped_target_waits_its_cooldown():
    mem = TripMemory(3, 4, abandon_steps=3)
    # robot 0 drops view 1 for view 2; robot 1 keeps view 3; robot 2 had no target
    mem.decide(np.array([1, 3, -1]), np.array([2, 3, 0]))
    assert mem.avoid().tolist() == [
        [False, True, False, False],
        [False, False, False, False],
        [False, False, False, False],
    ]
    for _ in range(2):
        mem.step()
        assert mem.avoid()[0, 1]
    mem.step()
    assert not mem.avoid().any()
    mem.decide(np.array([0, -1, -1]), np.array([1, -1, -1]))
    mem.reset()
    assert not mem.avoid().any()


def test_negative_cooldown_is_refused():
    with pytest.raises(ValueError, match="abandon_steps must be >= 0"):
        TripMemory(1, 1, abandon_steps=-1)
    assert ABANDON_STEPS > 0


def test_avoided_views_are_left_out_unless_they_are_all_that_is_left():
    world = _line_world()
    avoid = np.array([[False, True, False], [True, True, False]])
    cand = target_candidates(world, np.array([0, 0]), avoid)
    # pose 0 stands at view 0, so view 1 is its only candidate: avoided but kept
    assert cand.tolist() == [[False, True, False], [False, True, False]]
    cand = target_candidates(world, np.array([3, 3]), np.array([[True, False, False]] * 2))
    assert cand.tolist() == [[False, False, True]] * 2  # view 1 stood at, view 0 avoided


def _tie_world() -> ViewWorld:
    """Poses 0..4 on a line, views A..D at poses 1..4; from B's pose the robot may go back
    to A or on to C (equal values), and only from C's pose is D (the goal) feasible."""
    n = 5
    poses = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    nb = np.array([[i - 1 if i > 0 else -1, i + 1 if i < n - 1 else -1] for i in range(n)])
    cap = CaptureSet(poses, np.zeros((n, 1, 1), np.uint8), nb, ("",) * n)
    views = np.array([1, 2, 3, 4])
    feas = np.zeros((n, 4), dtype=bool)
    for s, vs in enumerate([[0], [0, 1], [0, 1, 2], [1, 2, 3], [3]]):
        feas[s, vs] = True
    at = np.arange(n)[:, None] == views[None]
    move = np.clip(np.arange(n)[:, None] + np.sign(views[None] - np.arange(n)[:, None]), 0, n - 1)
    return ViewWorld(cap, views, tuple(np.flatnonzero(r) for r in feas), feas, move, at)


def test_memory_breaks_the_two_pose_cycle():
    world = _tie_world()
    values = np.array([1.0, 2.0, 1.0, 3.0])
    dest = np.array([False, False, False, False, True])
    # memoryless: from B's pose the tie goes back to A, from A's pose B is best again
    assert greedy_success(
        world, values, dest, np.random.default_rng(0), memory=False
    ) == pytest.approx(2 / 5)
    # with memory A waits after being dropped, so the robot takes C and sees the goal
    assert greedy_success(world, values, dest, np.random.default_rng(0), memory=True) == 1.0
    assert reachable(world, dest).all()


def test_memory_tries_the_second_choice_which_is_a_little_search():
    # values falling towards the goal: memoryless, the robots stay away from it; with memory
    # a robot that dropped view 0 at pose 3 takes view 2 next time and arrives. This is why
    # the teaching experiment compares with untrained values under the same controller.
    world = _line_world()
    dest = np.zeros(7, dtype=bool)
    dest[6] = True
    falling = np.array([2.0, 1.0, 0.0])
    assert greedy_success(
        world, falling, dest, np.random.default_rng(0), memory=False
    ) == pytest.approx(1 / 7)
    assert greedy_success(world, falling, dest, np.random.default_rng(0), memory=True) == 1.0


def test_memory_stays_within_the_bound():
    world = _tie_world()
    rng = np.random.default_rng(3)
    for dest_pose in range(5):
        dest = np.arange(5) == dest_pose
        bound = reachable(world, dest).mean()
        for _ in range(20):
            assert (
                greedy_success(world, rng.normal(size=4), dest, np.random.default_rng(0))
                <= bound + 1e-12
            )
