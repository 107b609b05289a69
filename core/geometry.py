"""Planar geometry on arrays: ray casting against segments, distances, polygon tests.

Frames and units, written down once for the whole project: the world frame is
right-handed with +x east, +y north and +Z up; lengths are metres, angles are
radians measured counter-clockwise from +x. A robot pose is ``(x, y, theta)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-12


@dataclass(frozen=True)
class RayHits:
    """Nearest hit of each ray.

    Attributes:
        distance: (R,) float64, metres along the ray to the hit, ``inf`` for no hit.
        segment: (R,) int64, index of the segment hit, -1 for no hit.
        u: (R,) float64, position of the hit along the segment, 0 at ``a`` and 1 at ``b``.
    """

    distance: np.ndarray
    segment: np.ndarray
    u: np.ndarray


def ray_segment_params(
    rx: np.ndarray,
    ry: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    ex: np.ndarray,
    ey: np.ndarray,
    max_range: float | np.ndarray = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where rays meet segments, for every (ray, segment) pair at once (the core of casting).

    A ray ``origin + t * d`` meets a segment ``a + u * e`` where ``r = a - origin``
    satisfies ``t = (r x e) / (d x e)`` and ``u = (r x d) / (d x e)`` (Cramer's rule).
    Every argument broadcasts against the others, so callers can share work: rays
    that leave one origin pass ``rx, ry`` with a length-1 ray axis, and the
    ``r x e`` numerator is then formed once per origin.

    Args:
        rx, ry: segment start minus ray origin, metres, broadcastable to ``(..., W)``.
        dx, dy: ray unit directions, broadcastable to ``(..., 1)``.
        ex, ey: segment edge vectors ``b - a``, metres, e.g. (W,) (or (W, 1) with
            rays along the last axis).
        max_range: hits farther than this are ignored (metres); a scalar, or an
            array that broadcasts along the rays for a range per ray.

    Returns:
        t: ``(..., W)`` float64 metres along each ray to each segment, ``inf`` where
            it misses (parallel, behind the origin, off the segment's ends, too far).
        u_num, denom: ``(..., W)``; where ``t`` is finite the hit lies at
            ``u = u_num / denom`` along the segment (``denom > 0`` there).
    """
    # Kept as numerators over a positive denominator so that the tests need no
    # division (and no warnings); np.sign is 0 only where denom is 0, which the
    # first test rejects anyway.
    denom = dx * ey - dy * ex
    sign = np.sign(denom)
    t_num = (rx * ey - ry * ex) * sign
    u_num = (rx * dy - ry * dx) * sign
    denom = np.abs(denom)
    valid = (denom > _EPS) & (t_num > 1e-9 * denom) & (u_num >= 0.0) & (u_num <= denom)
    if isinstance(max_range, np.ndarray) or np.isfinite(max_range):
        valid &= t_num <= max_range * denom
    # inf / denom stays inf, also where denom is 0: no masked division needed.
    t = np.where(valid, t_num, np.inf) / denom
    return t, u_num, denom


def cast_rays(
    origins: np.ndarray,
    directions: np.ndarray,
    seg_a: np.ndarray,
    seg_b: np.ndarray,
    max_range: float = np.inf,
) -> RayHits:
    """Cast every ray against every segment at once and keep the nearest hit.

    Args:
        origins: (R, 2) or (2,) ray origins, metres.
        directions: (R, 2) unit direction vectors.
        seg_a, seg_b: (W, 2) segment end points, metres.
        max_range: hits farther than this are ignored (metres).

    Returns:
        The nearest hit per ray (see :class:`RayHits`).
    """
    directions = np.asarray(directions, dtype=np.float64)
    origins = np.asarray(origins, dtype=np.float64)
    if origins.ndim == 1:
        origins = origins[None]
    n_rays = directions.shape[0]
    if seg_a.shape[0] == 0:
        return RayHits(np.full(n_rays, np.inf), np.full(n_rays, -1, np.int64), np.zeros(n_rays))
    ex, ey = seg_b[:, 0] - seg_a[:, 0], seg_b[:, 1] - seg_a[:, 1]  # (W,)
    t, u_num, denom = ray_segment_params(
        seg_a[:, 0] - origins[:, 0:1],
        seg_a[:, 1] - origins[:, 1:2],
        directions[:, 0:1],
        directions[:, 1:2],
        ex,
        ey,
        max_range,
    )  # (R, W)
    nearest = np.argmin(t, axis=1)
    rows = np.arange(n_rays)
    distance = t[rows, nearest]
    hit = distance < np.inf
    return RayHits(
        distance=distance,
        segment=np.where(hit, nearest, -1).astype(np.int64),
        u=np.where(hit, u_num[rows, nearest], 0.0) / np.where(hit, denom[rows, nearest], 1.0),
    )


def line_of_sight(
    sources: np.ndarray, targets: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray
) -> np.ndarray:
    """Whether the straight line from each source to each target crosses no segment.

    Args:
        sources: (N, 2) points, metres.
        targets: (V, 2) points, metres.
        seg_a, seg_b: (W, 2) segment end points.

    Returns:
        (N, V) bool; True also where a target coincides with its source.
    """
    sources = np.asarray(sources, dtype=np.float64)
    targets = np.asarray(targets, dtype=np.float64)
    clear = np.ones((len(sources), len(targets)), dtype=bool)
    for i, p in enumerate(sources):
        delta = targets - p[None]
        dist = np.hypot(delta[:, 0], delta[:, 1])
        far = dist >= 1e-9
        hits = cast_rays(p, delta[far] / dist[far, None], seg_a, seg_b, max_range=dist[far, None])
        clear[i, far] = ~np.isfinite(hits.distance)
    return clear


def point_segment_distance(points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> np.ndarray:
    """Distance from each point to each segment.

    Args:
        points: (P, 2) metres.
        seg_a, seg_b: (W, 2) segment end points.

    Returns:
        (P, W) distances in metres.
    """
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    edge = seg_b - seg_a
    length_sq = np.maximum(np.einsum("ij,ij->i", edge, edge), _EPS)
    rel = points[:, None, :] - seg_a[None, :, :]
    s = np.clip(np.einsum("pwk,wk->pw", rel, edge) / length_sq, 0.0, 1.0)
    closest = seg_a[None] + s[..., None] * edge[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1)


def segments_intersect(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Whether the closed segments p1-p2 and q1-q2 properly cross (touching ends excluded)."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return (d1 * d2 < -_EPS) and (d3 * d4 < -_EPS)


def polygon_self_intersects(polygon: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges of a closed polygon that cross, or None.

    Args:
        polygon: (V, 2) vertices in order; the last edge closes back to vertex 0.
    """
    n = len(polygon)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if segments_intersect(
                polygon[i], polygon[(i + 1) % n], polygon[j], polygon[(j + 1) % n]
            ):
                return i, j
    return None


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule point-in-polygon test.

    Args:
        points: (P, 2).
        polygon: (V, 2) closed implicitly.

    Returns:
        (P,) bool.
    """
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x, y = points[:, 0:1], points[:, 1:2]
    vx, vy = polygon[:, 0][None], polygon[:, 1][None]
    nx, ny = np.roll(polygon[:, 0], -1)[None], np.roll(polygon[:, 1], -1)[None]
    crosses = (vy > y) != (ny > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = vx + (y - vy) * (nx - vx) / (ny - vy)
    inside = crosses & (x < x_at)
    return (np.count_nonzero(inside, axis=1) % 2) == 1


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi
