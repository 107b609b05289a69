"""What the areas allow: the variants of ideal areas, on the built-in map."""

from __future__ import annotations

import numpy as np
import pytest

from core.experiments.teach import oracle_estimates
from core.experiments.teach_areas import VARIANTS, area_report, area_variants
from core.views.capture import capture_grid, choose_stored_views, doorway_poses
from core.views.posediff import PoseDiff
from core.views.teacher import EmulatedTeacher
from core.views.training import build_view_world, destination_mask
from core.world import load_world


@pytest.fixture(scope="module")
def layout():
    """The built-in map's capture grid, 43 views spread from its doorways, and their ideal
    areas of 3 m, 8 m and any reach."""
    world = load_world()
    cap = capture_grid(world, np.random.default_rng(0))
    doors = doorway_poses(world, cap.poses[:, :2])
    views = choose_stored_views(cap.poses[:, :2], 43, np.random.default_rng(1), include=doors)

    def areas(radius: float):
        return build_view_world(cap, views, oracle_estimates(world, cap, views, radius))

    return world, cap, views, areas(3.0), areas(8.0), areas(np.inf)


@pytest.fixture(scope="module")
def report(layout) -> dict:
    world, _, _, small, ideal, sight = layout
    # 3 m areas stand in for the images: inside the ideal ones, with no false area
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


def test_the_image_areas_less_their_pairs_through_walls_and_plus_the_links_between_places(
    layout,
) -> None:
    _, cap, views, small, ideal, sight = layout
    # one false pair through a wall: a pose in room B sees a view in room A
    rooms = np.asarray(cap.rooms)
    s = int(np.flatnonzero(rooms == "B")[0])
    v = int(np.flatnonzero(rooms[views] == "A")[0])
    assert not sight.feasible_mask[s, v]
    mask = small.feasible_mask.copy()
    mask[s, v] = True
    images = build_view_world(
        cap, views, lambda i, j: PoseDiff(0.0, 0.0, 1, 1, 1.0, 0.0, False, bool(mask[i, j]))
    )
    variants = area_variants(images, ideal, sight.feasible_mask)
    assert tuple(variants) == VARIANTS
    in_sight = variants["images_in_sight"].feasible_mask
    assert not in_sight[s, v] and (in_sight == small.feasible_mask).all()
    plus = variants["images_plus_links_between_places"].feasible_mask
    between = rooms[:, None] != rooms[views][None, :]
    # the ideal pairs between places are added, nothing else changes
    assert (plus == (mask | (ideal.feasible_mask & between))).all()
    assert (plus & ~mask).any()
    both = variants["images_in_sight_plus_links_between_places"].feasible_mask
    assert (both == (small.feasible_mask | (ideal.feasible_mask & between))).all()
    assert len(variants["images_in_sight"].feasible[s]) == len(images.feasible[s]) - 1
