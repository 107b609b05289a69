"""What the areas X_i allow, whatever the teacher does.

For the teaching experiment's stored views this compares the image areas with ideal ones
(line of sight within a radius, from the hidden poses) and with ideal areas that lose or gain
a part the images differ in. For each it gives, per task, the *homing bound* (the fraction of
capture poses from which some sequence of feasible targets reaches the destination:
:func:`core.views.training.reachable` without wandering), the *bound* (the same where robots
with no feasible view may also step to any neighbour, as the controller's random steps do:
no policy and no values do better) and the *planner's success* (the greedy policy with each
view valued by minus its path length to the destination:
:func:`core.views.training.planner_values`). A variant whose homing bound is low leaves the
robot to chance, so this separates what perception must supply from what the learning must
find.

Variants (all over the same stored views and the same motion):

- ``images``: the pose difference's feasibility;
- ``ideal``: line of sight within the radius;
- ``ideal_without_door_links``: ideal, less the pairs more than :data:`DOOR_LINK_M` apart
  whose poses lie in different rooms (the links the images mostly miss);
- ``ideal_where_images_agree``: the pairs both call feasible (the images' recall, none of
  their false areas);
- ``ideal_plus_images_false``: ideal, plus the image-feasible pairs without line of sight;
- ``images_in_sight``: the images, less their feasible pairs without line of sight (a
  reliability test that never links through a wall);
- ``images_plus_links_between_places``: the images, plus the ideal pairs whose poses lie in
  different places (a room and a corridor, or two corridors: the door and junction links
  the images mostly miss);
- ``images_in_sight_plus_links_between_places``: both changes at once.

The last three answer what an estimator change must bring; teaching on them
(``pavlov experiment teach --areas``) reads the hidden poses and is a diagnosis only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from core.views.training import ViewWorld, greedy_success, planner_values, reachable

__all__ = ["DOOR_LINK_M", "VARIANTS", "area_report", "area_variants"]

DOOR_LINK_M = 1.5
"""Pairs in different rooms at most this far apart stay in ``ideal_without_door_links``
(the grid neighbours on either side of a doorway)."""


VARIANTS: tuple[str, ...] = (
    "images",
    "ideal",
    "ideal_without_door_links",
    "ideal_where_images_agree",
    "ideal_plus_images_false",
    "images_in_sight",
    "images_plus_links_between_places",
    "images_in_sight_plus_links_between_places",
)
"""The variants of :func:`area_variants`, in its order."""


def _with_mask(
    world: ViewWorld, mask: np.ndarray, at_view: np.ndarray, move: np.ndarray | None = None
) -> ViewWorld:
    mask = np.asarray(mask, dtype=bool)
    return replace(
        world,
        feasible=tuple(np.flatnonzero(row) for row in mask),
        feasible_mask=mask,
        at_view=np.asarray(at_view, dtype=bool) & mask,
        move=world.move if move is None else move,
    )


def area_variants(
    images: ViewWorld, ideal: ViewWorld, line_of_sight: np.ndarray
) -> dict[str, ViewWorld]:
    """The variants of the module docstring.

    Args:
        images: the view world with the image areas.
        ideal: the same views and motion with the ideal areas.
        line_of_sight: (N, V) bool, a clear line from each capture pose to each view.
    """
    capture, views = images.capture, images.views
    xy = capture.poses[:, :2]
    rooms = np.asarray(capture.rooms, dtype=object)
    far = np.linalg.norm(xy[:, None] - xy[views][None], axis=2) > DOOR_LINK_M
    other_place = rooms[:, None] != rooms[views][None, :]
    door_link = far & other_place
    img, ok = images.feasible_mask, ideal.feasible_mask
    in_sight = img & (line_of_sight | images.at_view)
    between = ok & other_place & ~img
    at_between = images.at_view | (ideal.at_view & between)
    move_between = np.where(between, ideal.move, images.move)  # the added pairs move as ideal
    return {
        "images": images,
        "ideal": ideal,
        "ideal_without_door_links": _with_mask(ideal, ok & ~door_link, ideal.at_view),
        "ideal_where_images_agree": _with_mask(ideal, ok & img, ideal.at_view),
        "ideal_plus_images_false": _with_mask(
            ideal, ok | (img & ~line_of_sight), ideal.at_view | (images.at_view & ~ok)
        ),
        "images_in_sight": _with_mask(images, in_sight, images.at_view),
        "images_plus_links_between_places": _with_mask(
            images, img | between, at_between, move_between
        ),
        "images_in_sight_plus_links_between_places": _with_mask(
            images, in_sight | between, at_between, move_between
        ),
    }


def area_report(
    variants: dict[str, ViewWorld],
    destinations: dict[str, np.ndarray],
    seed: int,
    *,
    memory: bool = True,
) -> dict[str, dict[str, object]]:
    """Per variant: feasible views per pose and, per task, the bound, the homing bound and
    the planner's success.

    Args:
        variants: from :func:`area_variants`.
        destinations: task -> (N,) bool poses inside its destination.
        seed: the random steps of the planner's robots where no view is feasible (the same
            draws for every variant and task).
        memory: whether the planner's controller remembers its trip
            (:func:`~core.views.training.greedy_success`).
    """
    out: dict[str, dict[str, object]] = {}
    for name, world in variants.items():
        tasks = {
            task: {
                "bound": float(reachable(world, dest).mean()),
                "homing_bound": float(reachable(world, dest, wander=False).mean()),
                "planner_success": greedy_success(
                    world,
                    planner_values(world, dest),
                    dest,
                    np.random.default_rng(seed),
                    memory=memory,
                ),
            }
            for task, dest in destinations.items()
        }
        out[name] = {
            "feasible_per_pose": float(world.feasible_mask.sum(axis=1).mean()),
            "tasks": tasks,
        }
    return out
