"""Views ahead: stored views so that a robot can go both ways along every corridor.

A robot homes in on stored views, so it can only go where some feasible view lies ahead of
it. In a room that is easy (the areas X_i reach across it), but along a corridor the pose
difference is judged feasible only a few metres far (its walls are too near to range, its
far end shows little parallax), and a view spread by distance alone can leave a stretch
where the robot, going one way, sees no view ahead: it reaches the last view and turns back
(on the built-in map the middle corridor's south end, 3 m between two views, trapped most
robots bound for room A).

So a person walking the robot along the corridors stores a view wherever, going one way,
the robot would have none ahead -- as visual teach-and-repeat stores a new key frame where
the last one stops matching. In the emulation "ahead" is a *step*: a directed link ``s -> c``
of the capture lattice is covered by view ``v`` when ``v`` is a target candidate at ``s``
(feasible, and the robot is not at it, by the pose difference of the two panoramas) and the
controller's step towards ``v`` from ``s`` is ``c`` (:func:`core.views.capture.step_towards`,
the emulator's move). :func:`views_ahead` covers the corridors' links greedily, the view
that covers most uncovered links first.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from core.views.capture import CaptureSet, step_towards
from core.views.posediff import PoseDiff

__all__ = ["AHEAD_RADIUS_M", "ahead_pairs", "corridor_steps", "views_ahead"]

AHEAD_RADIUS_M = 5.0
"""Views farther than this (straight line) from a link's start are not tried as views ahead:
along a corridor the pose difference is rarely feasible beyond it, and a view that seems
feasible from farther is more often a false link (at 8 m the cover chose views that way and
cost twice the pose differences, for no higher bound)."""


def corridor_steps(capture: CaptureSet, poses: np.ndarray) -> np.ndarray:
    """(E, 2) int64 directed lattice links ``(s, c)`` with both ends among ``poses``.

    Args:
        capture: the capture grid.
        poses: capture indices (the corridors' poses and the doorways').
    """
    inside = np.zeros(len(capture), dtype=bool)
    inside[np.asarray(poses, dtype=np.int64)] = True
    nb = capture.neighbors
    return np.array(
        [(s, int(c)) for s in np.flatnonzero(inside) for c in nb[s] if c >= 0 and inside[c]],
        dtype=np.int64,
    ).reshape(-1, 2)


def ahead_pairs(
    capture: CaptureSet, walk: np.ndarray, radius: float = AHEAD_RADIUS_M
) -> list[tuple[int, int]]:
    """The ``(s, v)`` capture-index pairs whose pose difference :func:`views_ahead` reads:
    each link start ``s`` among the ``walk`` poses with every other pose within ``radius``
    metres, in the order it reads them (so that a caller may compute them beforehand)."""
    xy = capture.poses[:, :2]
    links = corridor_steps(capture, walk)
    return [(int(s), int(v)) for s in np.unique(links[:, 0])
            for v in np.flatnonzero(np.linalg.norm(xy - xy[s], axis=1) <= radius)
            if v != s]  # fmt: skip


def views_ahead(
    capture: CaptureSet,
    walk: np.ndarray,
    estimate: Callable[[int, int], PoseDiff],
    chosen: list[int] | np.ndarray,
    distances: np.ndarray,
    *,
    radius: float = AHEAD_RADIUS_M,
    prefetch: Callable[[list[tuple[int, int]]], object] | None = None,
) -> list[int]:
    """Views that cover the directed links among the ``walk`` poses (the module docstring).

    Any capture pose within ``radius`` of a link's start may be a view ahead. Starting from
    the views already ``chosen``, each next view is the pose that covers the most links
    still uncovered, of those the farthest (travel distance) from every view chosen so far,
    until no pose covers another. Links that no view covers stay uncovered.

    Args:
        capture: the capture grid (positions for the step and the radius only).
        walk: (P,) capture indices of the corridor and doorway poses.
        estimate: ``estimate(s, v)``: the pose difference of the view at capture pose ``v``
            seen from capture pose ``s`` (about 5 ms each; about 3,500 pairs on the built-in
            map).
        chosen: capture indices already stored.
        distances: (N, N) travel distances, metres
            (:func:`core.views.capture.travel_distances`).
        radius: metres, see :data:`AHEAD_RADIUS_M`.
        prefetch: called once with the pairs :func:`ahead_pairs` names, before any of them
            is read (a caller may compute them at once, in parallel), or None.

    Returns:
        The added capture indices, in the order chosen.
    """
    xy, nb = capture.poses[:, :2], capture.neighbors
    links = corridor_steps(capture, walk)
    covers = np.zeros((len(links), len(capture)), dtype=bool)  # (E, N)
    by_start: dict[int, list[int]] = {}
    pairs = ahead_pairs(capture, walk, radius)
    if prefetch is not None:
        prefetch(pairs)
    for s, v in pairs:
        if _candidate(estimate(s, v)):
            by_start.setdefault(s, []).append(v)
    for s, cand in by_start.items():
        step = step_towards(xy, nb, s, xy[cand])
        rows = np.flatnonzero(links[:, 0] == s)
        for v, c in zip(cand, step, strict=True):
            covers[rows[links[rows, 1] == c], v] = True
    taken = [int(c) for c in chosen]
    done = covers[:, taken].any(axis=1)
    far = distances[taken].min(axis=0) if taken else np.full(len(capture), np.inf)
    added: list[int] = []
    while True:
        gain = covers[~done].sum(axis=0)
        gain[taken] = 0
        if gain.max() == 0:
            return added
        best = int(np.lexsort((-far, -gain))[0])  # most links, then the farthest
        added.append(best)
        taken.append(best)
        done |= covers[:, best]
        far = np.minimum(far, distances[best])


def _candidate(d: PoseDiff) -> bool:
    """A view the robot may home in on: feasible, and it does not stand at it."""
    return bool(d.feasible and not d.at_view)
