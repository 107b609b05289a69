"""Teaching with ideal areas (line of sight within 8 m) reaches the room from nearly everywhere."""

from __future__ import annotations

import numpy as np

from core.experiments.teach import oracle_estimates
from core.views.capture import capture_grid, choose_stored_views, doorway_poses
from core.views.td import TDParams
from core.views.teacher import EmulatedTeacher
from core.views.training import (
    build_view_world,
    destination_mask,
    greedy_reached,
    greedy_success,
    train_task,
)
from core.views.values import init_values
from core.world import load_world


def test_oracle_areas_are_line_of_sight_within_the_radius():
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    xy = cap.poses[:, :2]

    def at(x: float, y: float) -> int:
        return int(np.argmin(np.linalg.norm(xy - np.array([x, y]), axis=1)))

    views = np.array([at(10, 4)])  # in the south corridor
    estimate = oracle_estimates(world, cap, views, 8.0)
    assert estimate(at(16, 4), 0).feasible  # 6 m along the corridor
    assert not estimate(at(20, 4), 0).feasible  # 10 m: beyond the radius
    assert not estimate(at(10, 8), 0).feasible  # in room A, behind its south wall
    assert estimate(at(10, 4), 0).at_view


def test_teaching_with_ideal_areas_reaches_the_room():
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    doors = doorway_poses(world, cap.poses[:, :2])
    views = choose_stored_views(cap.poses[:, :2], 43, np.random.default_rng(1), include=doors)
    vw = build_view_world(cap, views, oracle_estimates(world, cap, views, 8.0))
    teacher = EmulatedTeacher(world, "A")
    dest = destination_mask(vw, teacher)
    untrained = init_values(1, len(views), np.random.default_rng(9))[0]
    before = greedy_success(vw, untrained, dest, np.random.default_rng(0))
    run = train_task(vw, teacher, np.random.default_rng(0), params=TDParams())
    assert run.signals > 0 and len(run.success) == 50
    assert before < 0.5 and run.success[-1] >= 0.9
    # the success is the share of the poses the greedy policy reaches it from: which ones
    untrained_reached = greedy_reached(vw, untrained, dest, np.random.default_rng(0))
    assert untrained_reached.shape == dest.shape and untrained_reached.mean() == before
    assert untrained_reached[dest].all()  # a robot starting inside is there
    assert run.reached is not None and run.reached.mean() == run.success[-1]
    assert run.reached[dest].all() and run.reached.sum() > untrained_reached.sum()
