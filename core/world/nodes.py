"""Topological nodes: a lattice over the free floor, linked along the four compass headings.

Nodes sit every ``spacing`` metres on a lattice aligned with the world axes, inside
the rooms and corridors, at least ``clearance`` from every wall. Two lattice
neighbours are linked when the straight line between them stays clear of walls.
"""

from __future__ import annotations

import numpy as np

from core.geometry import cast_rays, point_segment_distance, points_in_polygon
from core.world.model import Nodes, Room, SegmentArrays

# Compass steps for headings east, north, west, south.
_STEPS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)


def derive_nodes(
    rooms: tuple[Room, ...], segments: SegmentArrays, spacing: float, clearance: float
) -> Nodes:
    """Lattice nodes over all room polygons (corridors are rooms too).

    The lattice is anchored at multiples of ``spacing`` plus half a spacing, so a
    2 m corridor between walls at integer coordinates gets a node row on its axis.
    """
    points = np.concatenate([np.asarray(r.polygon) for r in rooms])
    lo = np.floor(points.min(axis=0) / spacing) * spacing
    hi = np.ceil(points.max(axis=0) / spacing) * spacing
    xs = np.arange(lo[0], hi[0] + 1e-9, spacing)
    ys = np.arange(lo[1], hi[1] + 1e-9, spacing)
    grid = np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1).reshape(-1, 2)
    # Lattice points often lie exactly on the shared edge of two regions (a corridor
    # meeting a room); nudging the test point puts such a point in one of them.
    probe = grid + 1e-6
    inside = np.zeros(len(grid), dtype=bool)
    for room in rooms:
        inside |= points_in_polygon(probe, np.asarray(room.polygon))
    grid = grid[inside]
    if len(grid) == 0:
        return Nodes(np.zeros((0, 2)), np.zeros((0, 4), dtype=np.int64))
    clear = point_segment_distance(grid, segments.a, segments.b).min(axis=1) >= clearance
    return nodes_from_list(grid[clear], spacing, segments)


def nodes_from_list(xy: np.ndarray, spacing: float, segments: SegmentArrays) -> Nodes:
    """Link given node positions to their compass neighbours ``spacing`` metres away."""
    xy = np.asarray(xy, dtype=np.float64)
    keys = {tuple(np.round(p / spacing).astype(np.int64)): i for i, p in enumerate(xy)}
    neighbors = np.full((len(xy), 4), -1, dtype=np.int64)
    for i, p in enumerate(xy):
        key = np.round(p / spacing).astype(np.int64)
        for heading, step in enumerate(_STEPS):
            j = keys.get(tuple(key + step))
            if j is not None:
                neighbors[i, heading] = j
    # Drop links that pass through a wall.
    src, heading = np.nonzero(neighbors >= 0)
    if len(src):
        dst = neighbors[src, heading]
        delta = xy[dst] - xy[src]
        length = np.linalg.norm(delta, axis=1)
        hits = cast_rays(xy[src], delta / length[:, None], segments.a, segments.b)
        blocked = hits.distance < length
        neighbors[src[blocked], heading[blocked]] = -1
    return Nodes(xy, neighbors)
