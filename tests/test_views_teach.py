"""Teaching with ideal areas (line of sight within 8 m) reaches the room from nearly everywhere."""

from __future__ import annotations

import numpy as np

from core.geometry import cast_rays
from core.views.capture import capture_grid, choose_stored_views, doorway_poses
from core.views.posediff import PoseDiff
from core.views.td import TDParams
from core.views.teacher import EmulatedTeacher
from core.views.training import build_view_world, destination_mask, greedy_success, train_task
from core.views.values import init_values
from core.world import load_world


def test_teaching_with_ideal_areas_reaches_the_room():
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    doors = doorway_poses(world, cap.poses[:, :2])
    views = choose_stored_views(cap.poses[:, :2], 43, np.random.default_rng(1), include=doors)
    p = cap.poses

    def oracle(s: int, v: int) -> PoseDiff:  # areas X_i: visible within 8 m
        delta = p[views[v], :2] - p[s, :2]
        dist = float(np.hypot(*delta))
        if dist < 1e-9:
            return PoseDiff(0.0, float("nan"), 1, 1, 1.0, 0.0, True, True)
        hit = cast_rays(
            p[s, :2], (delta / dist)[None], world.segments.a, world.segments.b, max_range=dist
        )
        ok = not np.isfinite(hit.distance[0]) and dist <= 8.0
        return PoseDiff(
            0.0, float(np.arctan2(delta[1], delta[0]) - p[s, 2]), 1, 1, 1.0, 0.0, False, ok
        )

    vw = build_view_world(cap, views, oracle)
    teacher = EmulatedTeacher(world, "A")
    dest = destination_mask(vw, teacher)
    before = greedy_success(vw, init_values(1, len(views), np.random.default_rng(9))[0], dest)
    run = train_task(vw, teacher, np.random.default_rng(0), params=TDParams())
    assert run.signals > 0 and len(run.success) == 50
    assert before < 0.5 and run.success[-1] >= 0.9
