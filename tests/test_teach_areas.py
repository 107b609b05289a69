"""What the areas allow: the variants of ideal areas, on the built-in map."""

from __future__ import annotations

import numpy as np
import pytest

from core.experiments.teach import oracle_estimates
from core.experiments.teach_areas import area_report, area_variants
from core.views.capture import capture_grid, choose_stored_views, doorway_poses
from core.views.teacher import EmulatedTeacher
from core.views.training import build_view_world, destination_mask
from core.world import load_world


@pytest.fixture(scope="module")
def report() -> dict:
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    doors = doorway_poses(world, cap.poses[:, :2])
    views = choose_stored_views(cap.poses[:, :2], 43, np.random.default_rng(1), include=doors)

    def areas(radius: float):
        return build_view_world(cap, views, oracle_estimates(world, cap, views, radius))

    # 3 m areas stand in for the images: inside the ideal ones, with no false area
    small, ideal, sight = areas(3.0), areas(8.0), areas(np.inf)
    dests = {t: destination_mask(ideal, EmulatedTeacher(world, t)) for t in ("A", "B", "Lab")}
    return area_report(area_variants(small, ideal, sight.feasible_mask), dests, 0)


def test_ideal_areas_let_every_pose_reach_every_room(report: dict) -> None:
    for task in report["ideal"]["tasks"].values():
        assert task["bound"] == task["homing_bound"] == 1.0
        assert task["planner_success"] >= 0.95


def test_without_the_links_through_doors_most_poses_are_cut_off(report: dict) -> None:
    for name, task in report["ideal_without_door_links"]["tasks"].items():
        assert task["homing_bound"] < 0.5, name  # measured 0.40, 0.13, 0.33
        # every pose still has some view, so no random step gets round the cut
        assert task["bound"] == task["homing_bound"], name


def test_combining_with_areas_inside_the_ideal_ones(report: dict) -> None:
    assert report["ideal_where_images_agree"] == report["images"]  # the smaller areas
    assert report["ideal_plus_images_false"] == report["ideal"]  # nothing false to add
    assert report["images"]["feasible_per_pose"] < report["ideal"]["feasible_per_pose"]
