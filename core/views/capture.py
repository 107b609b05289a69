"""Capturing views: panoramas on a dense grid of poses, and the subset that is stored.

As in the paper's experiment (its Figure 3), the robot is placed on a dense grid over the
corridors and rooms and a panorama is taken at every grid pose. A subset of them becomes the
database of *stored views* (43 by default); the others only emulate the robot's motion in
experiments, so that every task is learned under identical conditions.

The capture positions are the world's topological nodes (a 1 m lattice, door openings
included); each gets one heading drawn from an ``rng`` (headings do not matter: the pose
difference aligns the panoramas' rotation first). Poses are kept for plots, tests and the
motion emulator only -- nothing that learns or navigates reads them.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from core.geometry import cast_rays
from core.sim.camera import render_panorama
from core.sim.lighting import Lighting
from core.world.model import World, map_digest

if TYPE_CHECKING:
    from core.views.posediff import PoseDiff

__all__ = [
    "CaptureSet",
    "capture_digest",
    "capture_grid",
    "choose_stored_views",
    "corridor_walk",
    "doorway_poses",
    "junction_poses",
    "lattice_neighbors",
    "room_centre_poses",
    "step_towards",
    "stored_view_layout",
    "travel_distances",
]

CORRIDOR_WEIGHT = 3.0
"""Factor on a corridor pose's distance when :func:`stored_view_layout` spreads the views:
corridors get about three times as many views per metre as rooms. Along a corridor the pose
difference is judged feasible less far than in a room (its walls are too near to range, its
far end shows little parallax): on the built-in map, half the corridor pairs 3-5 m apart are
feasible."""
NEIGHBOR_RADIUS_M = 1.5
"""Grid poses at most this far apart (with a clear line between them) are neighbours:
the 8-neighbourhood of the 1 m lattice."""


@dataclass(frozen=True)
class CaptureSet:
    """Panoramas taken on a grid of poses.

    Attributes:
        poses: (N, 3) float64 ``x, y`` (m), ``theta`` (rad) -- hidden truth, for plots,
            tests and the motion emulator only.
        panoramas: (N, 120, 720) uint8 grey panoramas (see :func:`render_panorama`).
        neighbors: (N, K) int64 indices of the neighbouring grid poses, -1 padded.
        rooms: (N,) room (or corridor) name of each pose, ``""`` where none.
    """

    poses: np.ndarray
    panoramas: np.ndarray
    neighbors: np.ndarray
    rooms: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.poses.shape[0])


def capture_digest(world: World, capture: CaptureSet) -> str:
    """sha256 (hex) of what decides a capture grid's panoramas: the map
    (:func:`core.world.model.map_digest`) and the capture poses."""
    digest = hashlib.sha256(map_digest(world).encode())
    digest.update(np.ascontiguousarray(capture.poses, dtype=np.float64).tobytes())
    return digest.hexdigest()


def lattice_neighbors(
    world: World, xy: np.ndarray, radius: float = NEIGHBOR_RADIUS_M
) -> np.ndarray:
    """Neighbouring grid positions: within ``radius`` metres and no wall on the line between.

    Args:
        world: the floor plan (its solid segments block a move).
        xy: (N, 2) positions, metres.
        radius: neighbour radius, metres.

    Returns:
        (N, K) int64 neighbour indices, sorted by distance, -1 padded.
    """
    xy = np.asarray(xy, dtype=np.float64)
    seg = world.segments
    rows: list[list[int]] = []
    for i, p in enumerate(xy):
        d = np.linalg.norm(xy - p[None], axis=1)
        cand = np.flatnonzero((d > 1e-9) & (d <= radius + 1e-9))
        cand = cand[np.argsort(d[cand], kind="stable")]
        keep: list[int] = []
        if cand.size:
            dirs = (xy[cand] - p[None]) / d[cand, None]
            hits = cast_rays(p, dirs, seg.a, seg.b, max_range=float(radius) + 0.1)
            keep = [int(c) for c, h in zip(cand, hits.distance, strict=True) if h > d[c] + 1e-6]
        del i
        rows.append(keep)
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), max(width, 1)), -1, dtype=np.int64)
    for i, r in enumerate(rows):
        out[i, : len(r)] = r
    return out


def step_towards(xy: np.ndarray, neighbors: np.ndarray, s: int, targets: np.ndarray) -> np.ndarray:
    """(T,) int64: the grid pose one step from ``s`` towards each target -- the neighbour of
    ``s`` nearest it, as in the paper's emulation (``s`` itself when it has no neighbour).

    Args:
        xy: (N, 2) capture positions, metres.
        neighbors: (N, K) neighbour indices, -1 padded.
        s: the current capture index.
        targets: (T, 2) target positions, metres.
    """
    cand = neighbors[s][neighbors[s] >= 0]
    if len(cand) == 0:
        return np.full(len(targets), s, dtype=np.int64)
    dist = np.linalg.norm(xy[cand][:, None] - np.asarray(targets)[None], axis=2)  # (C, T)
    return cand[np.argmin(dist, axis=0)]


def capture_grid(
    world: World,
    rng: np.random.Generator,
    *,
    lighting: Lighting | None = None,
    vary_lighting: bool = False,
) -> CaptureSet:
    """Render a panorama at every topological node of ``world`` with a random heading.

    Args:
        world: the floor plan.
        rng: draws the headings (uniform on [-pi, pi)) and, with ``vary_lighting``, the
            lighting of each capture.
        lighting: the lighting of every capture (default :meth:`Lighting.neutral`).
        vary_lighting: draw a fresh :meth:`Lighting.sample` for each capture instead.

    Returns:
        The capture set (about 3 ms of rendering per pose).
    """
    xy = np.asarray(world.nodes.xy, dtype=np.float64)
    theta = rng.uniform(-np.pi, np.pi, size=len(xy))
    poses = np.column_stack([xy, theta])
    base = lighting if lighting is not None else Lighting.neutral()
    panoramas = np.empty((len(xy), 120, 720), dtype=np.uint8)
    for k, pose in enumerate(poses):
        light = Lighting.sample(rng) if vary_lighting else base
        panoramas[k] = render_panorama(world, pose, light)
    rooms = tuple(world.room_at(p + 1e-6) or "" for p in xy)
    return CaptureSet(poses, panoramas, lattice_neighbors(world, xy), rooms)


def choose_stored_views(
    xy: np.ndarray,
    n_views: int,
    rng: np.random.Generator,
    include: np.ndarray | list[int] | None = None,
    *,
    distances: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """Spread ``n_views`` stored views over the capture positions by farthest-point sampling.

    The views in ``include`` come first (a person walking the robot around stores a view in
    every doorway); without them the first view is drawn at random. Each next one is the
    capture position farthest from all chosen so far (ties broken by the lowest index),
    its distance multiplied by its weight.

    Args:
        xy: (N, 2) capture positions, metres (used only to spread the views, as a person
            walking the robot around would).
        n_views: how many to choose (at most N).
        rng: draws the first view when ``include`` is empty.
        include: capture indices that are always stored views.
        distances: (N, N) metres between the positions (:func:`travel_distances`); None:
            straight lines.
        weights: (N,) positive factors on each position's distance (more views where it is
            larger); None: all 1.

    Returns:
        (n_views,) int64 capture indices, in the order chosen.
    """
    xy = np.asarray(xy, dtype=np.float64)
    n = len(xy)
    if not 0 < n_views <= n:
        raise ValueError(f"n_views must be in 1..{n}, got {n_views}")
    if distances is None:
        distances = np.linalg.norm(xy[None] - xy[:, None], axis=2)
    elif distances.shape != (n, n):
        raise ValueError(f"distances must be ({n}, {n}), got {distances.shape}")
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (n,) or not np.all(w > 0):
        raise ValueError(f"weights must be {n} positive factors")
    chosen = list(dict.fromkeys(int(i) for i in (include if include is not None else [])))
    if len(chosen) > n_views:
        raise ValueError(f"{len(chosen)} included views exceed n_views={n_views}")
    if not chosen:
        chosen = [int(rng.integers(n))]
    dist = np.min(distances[chosen], axis=0) * w
    while len(chosen) < n_views:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, distances[nxt] * w)
    return np.array(chosen, dtype=np.int64)


def travel_distances(xy: np.ndarray, neighbors: np.ndarray) -> np.ndarray:
    """(N, N) float64 shortest path lengths (metres) over the lattice's neighbour links
    (``inf`` between positions no path joins).

    Args:
        xy: (N, 2) positions, metres.
        neighbors: (N, K) neighbour indices, -1 padded (:func:`lattice_neighbors`).
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    xy = np.asarray(xy, dtype=np.float64)
    n = len(xy)
    src, dst = np.nonzero(neighbors >= 0)
    nbr = neighbors[src, dst]
    length = np.linalg.norm(xy[src] - xy[nbr], axis=1)
    graph = csr_matrix((length, (src, nbr)), shape=(n, n))
    return shortest_path(graph, directed=False)


def junction_poses(capture: CaptureSet, corridors: set[str]) -> np.ndarray:
    """Capture indices of the corridor poses where corridors meet or turn: a neighbour 1 m
    away in a corridor both along x and along y (a pose inside a straight corridor has them
    along one axis only). Assumes the capture grid's 1 m lattice along x and y (the world's
    topological nodes).

    Args:
        capture: the capture grid.
        corridors: the names of the corridors (rooms of kind ``"corridor"``).
    """
    xy = capture.poses[:, :2]
    out = []
    for s, row in enumerate(capture.neighbors):
        if capture.rooms[s] not in corridors:
            continue
        steps = [xy[c] - xy[s] for c in row[row >= 0] if capture.rooms[c] in corridors]
        steps = [d for d in steps if np.linalg.norm(d) < 1.0 + 1e-6]
        along_x = any(abs(d[1]) < 1e-6 for d in steps)
        along_y = any(abs(d[0]) < 1e-6 for d in steps)
        if along_x and along_y:
            out.append(s)
    return np.array(out, dtype=np.int64)


def doorway_poses(world: World, xy: np.ndarray) -> np.ndarray:
    """Capture indices of the grid poses in the open doorways of ``world`` (one per door,
    the nearest within 0.5 m of its centre)."""
    xy = np.asarray(xy, dtype=np.float64)
    out = []
    for door in world.doors:
        if not door.open:
            continue
        d = np.linalg.norm(xy - np.asarray(door.center, dtype=np.float64)[None], axis=1)
        if d.min() <= 0.5:
            out.append(int(np.argmin(d)))
    return np.array(sorted(set(out)), dtype=np.int64)


def room_centre_poses(world: World, capture: CaptureSet) -> np.ndarray:
    """Capture indices of one pose in the middle of every room (rooms of kind ``"room"``,
    in the world's order): the room's capture pose nearest the mean of its capture
    positions (ties to the lowest index). Rooms without a capture pose get none.

    A doorway's view is seen from both sides, so its value mixes the room's rewards with
    the corridor's; a view inside the room is what a robot at the doorway homes in on to
    enter it.
    """
    xy = capture.poses[:, :2]
    out = []
    for room in world.rooms:
        if room.kind != "room":
            continue
        idx = np.flatnonzero([r == room.name for r in capture.rooms])
        if len(idx):
            centre = xy[idx].mean(axis=0)
            out.append(int(idx[np.argmin(np.linalg.norm(xy[idx] - centre, axis=1))]))
    return np.array(out, dtype=np.int64)


def corridor_walk(world: World, capture: CaptureSet) -> np.ndarray:
    """(P,) int64 sorted capture indices of the poses in the corridors (rooms of kind
    ``"corridor"``) and in the doorways: where :func:`stored_view_layout` places the views
    ahead."""
    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    walk = {s for s, r in enumerate(capture.rooms) if r in corridors}
    return np.array(sorted(walk | set(doorway_poses(world, capture.poses[:, :2]).tolist())),
                    dtype=np.int64)  # fmt: skip


INNER_DEPTH = 2.0
"""Metres inside a room, straight in from an open doorway, of its inner view
(:func:`inner_door_poses`)."""


def inner_door_poses(world: World, capture: CaptureSet, depth: float = INNER_DEPTH) -> np.ndarray:
    """Capture indices of one pose ``depth`` metres inside every room (kind ``"room"``)
    straight in from each of its open doorways: the room's capture pose nearest
    ``centre + depth u``, ``u`` the unit vector from the door's centre to the room's capture
    pose nearest it (the doorway's own pose, within 0.5 m, left out). In the world's order
    of doors; rooms without a capture pose get none.

    A room's own view deep inside it (as farthest-point sampling places one in a big room)
    is not feasible from the doorway: a robot that enters homes in on the doorway's view and
    walks out again, the room's view is never active, and the doorway's view, valued from
    both sides, can end below the corridor's. A view near the doorway is seen from the
    doorway and from the room's middle (``docs/results/teach/inner_views/``).
    """
    xy = capture.poses[:, :2]
    kinds = {r.name: r.kind for r in world.rooms}
    out: list[int] = []
    for door in world.doors:
        if not door.open or kinds.get(door.leads_to) != "room":
            continue
        idx = np.flatnonzero([r == door.leads_to for r in capture.rooms])
        if not len(idx):
            continue
        centre = np.asarray(door.center, dtype=np.float64)
        off = np.linalg.norm(xy[idx] - centre, axis=1)
        off = np.where(off > 0.5, off, np.inf)  # not the doorway's own pose
        if not np.isfinite(off).any():
            continue
        first = xy[idx[np.argmin(off)]]
        aim = centre + depth * (first - centre) / np.linalg.norm(first - centre)
        out.append(int(idx[np.argmin(np.linalg.norm(xy[idx] - aim, axis=1))]))
    return np.array(list(dict.fromkeys(out)), dtype=np.int64)


def _with_room_views(
    views: np.ndarray, centres: np.ndarray, rooms: tuple[str, ...], doors: set[int]
) -> np.ndarray:
    """``views`` where the centre of every room none of them lies in (doorways do not count:
    they are seen from both sides) replaces the last view that is neither a doorway nor a
    room's only view inside it; the centres go last, in order. A room stays without one when
    no view can give up its place."""
    out = [int(v) for v in views]
    room_names = {rooms[int(c)] for c in centres}

    def inside(room: str) -> int:
        return sum(rooms[u] == room and u not in doors for u in out)

    for c in (int(c) for c in centres):
        if inside(rooms[c]):
            continue
        for k in range(len(out) - 1, -1, -1):
            v = out[k]
            if v not in doors and not (rooms[v] in room_names and inside(rooms[v]) == 1):
                out.pop(k)
                out.append(c)
                break
    return np.array(out, dtype=np.int64)


def stored_view_layout(
    world: World,
    capture: CaptureSet,
    n_views: int,
    rng: np.random.Generator,
    estimate: Callable[[int, int], PoseDiff] | None = None,
    prefetch: Callable[[list[tuple[int, int]]], object] | None = None,
    *,
    inner_views: bool = False,
) -> np.ndarray:
    """Where a person walking the robot around stores ``n_views`` views: in every open
    doorway and at every corridor junction first (the places where the way branches; as many
    as ``n_views`` allows, doorways first); then, with ``estimate``, the views ahead that
    let the robot go both ways along every corridor
    (:func:`core.views.ahead.views_ahead`); the rest spread by farthest-point sampling
    over the travel distance on the capture grid, a corridor pose's distance counting
    :data:`CORRIDOR_WEIGHT` times. Every room gets a view inside it besides its doorways:
    where none of those lies in a room, its centre (:func:`room_centre_poses`) takes the
    place of the last one chosen (not a doorway's). A doorway's view alone cannot teach its
    room: on the built-in map, room B had only its doorway among the 43 views, and with
    ideal areas epsilon-greedy taught B to 0.26 of the poses; with B's centre, to 0.999.

    Args:
        world: the floor plan (its doors and its rooms of kind ``"corridor"``).
        capture: its capture grid.
        n_views: how many views (1 .. len(capture)).
        rng: draws the first view when the map has neither doorway nor junction.
        estimate: ``estimate(s, v)``, the pose difference of the panorama at capture pose
            ``v`` seen from capture pose ``s``; None: no views ahead.
        prefetch: given the pairs the views ahead will read, before they read them
            (:func:`core.views.ahead.views_ahead`); only after ``n_views`` was checked.
        inner_views: also a view just inside every room's open doorways
            (:func:`inner_door_poses`), right after the doorways and junctions.

    Returns:
        (n_views,) int64 capture indices, in the order chosen.
    """
    from core.views.ahead import views_ahead  # here: core.views.ahead imports this module

    if not 0 < n_views <= len(capture):  # before the views ahead's pose differences
        raise ValueError(f"n_views must be in 1..{len(capture)}, got {n_views}")
    xy = capture.poses[:, :2]
    corridors = {r.name for r in world.rooms if r.kind == "corridor"}
    doorways = doorway_poses(world, xy)
    include = [*doorways, *junction_poses(capture, corridors)]
    if inner_views:
        include += inner_door_poses(world, capture).tolist()
    include = list(dict.fromkeys(int(i) for i in include))
    distances = travel_distances(xy, capture.neighbors)
    if estimate is not None:
        include += views_ahead(capture, corridor_walk(world, capture), estimate, include,
                               distances, prefetch=prefetch)  # fmt: skip
    include = include[: max(n_views, 0)]
    weights = np.where([r in corridors for r in capture.rooms], CORRIDOR_WEIGHT, 1.0)
    views = choose_stored_views(
        xy, n_views, rng, include=include, distances=distances, weights=weights
    )
    return _with_room_views(views, room_centre_poses(world, capture), capture.rooms,
                            set(doorways.tolist()))  # fmt: skip
