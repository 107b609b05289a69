"""Ray casting against a brute-force reference, and the polygon helpers."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geometry import cast_rays, line_of_sight, points_in_polygon, polygon_self_intersects

coord = st.floats(-10, 10, allow_nan=False, allow_infinity=False)


def brute_force_hit(origin, angle, seg_a, seg_b) -> float:
    """Nearest intersection by solving each ray-segment pair separately in plain Python."""
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    for (ax, ay), (bx, by) in zip(seg_a.tolist(), seg_b.tolist(), strict=True):
        ex, ey = bx - ax, by - ay
        det = dx * (-ey) - dy * (-ex)
        if abs(det) < 1e-12:
            continue
        rx, ry = ax - origin[0], ay - origin[1]
        t = (rx * (-ey) - ry * (-ex)) / det
        u = (dx * ry - dy * rx) / det
        if t > 1e-9 and 0.0 <= u <= 1.0:
            best = min(best, t)
    return best


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=12),
    st.tuples(coord, coord),
    st.floats(-math.pi, math.pi),
)
def test_cast_rays_matches_brute_force(segments, origin, angle):
    seg = np.array(segments, dtype=np.float64)
    seg_a, seg_b = seg[:, :2], seg[:, 2:]
    direction = np.array([[math.cos(angle), math.sin(angle)]])
    hits = cast_rays(np.array(origin), direction, seg_a, seg_b)
    expected = brute_force_hit(origin, angle, seg_a, seg_b)
    if math.isinf(expected):
        assert hits.segment[0] == -1 and math.isinf(hits.distance[0])
    else:
        assert hits.segment[0] >= 0
        assert math.isclose(hits.distance[0], expected, rel_tol=1e-7, abs_tol=1e-7)


def test_cast_rays_reports_segment_and_position():
    seg_a = np.array([[2.0, -1.0], [5.0, -1.0]])
    seg_b = np.array([[2.0, 1.0], [5.0, 1.0]])
    hits = cast_rays(np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), seg_a, seg_b)
    assert hits.segment.tolist() == [0, -1]
    assert hits.distance[0] == 2.0 and hits.u[0] == 0.5
    limited = cast_rays(np.zeros(2), np.array([[1.0, 0.0]]), seg_a, seg_b, max_range=1.5)
    assert limited.segment[0] == -1


def test_polygon_helpers():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    bowtie = np.array([[0, 0], [2, 2], [2, 0], [0, 2]], dtype=float)
    assert polygon_self_intersects(square) is None
    assert polygon_self_intersects(bowtie) == (0, 2)
    inside = points_in_polygon(np.array([[1, 1], [3, 1], [-0.1, 1]]), square)
    assert inside.tolist() == [True, False, False]


def test_line_of_sight_is_blocked_by_a_wall_between_the_points():
    wall_a, wall_b = np.array([[1.0, -1.0]]), np.array([[1.0, 1.0]])  # x = 1, y in [-1, 1]
    sources = np.array([[0.0, 0.0]])
    targets = np.array([[2.0, 0.0], [0.5, 0.0], [2.0, 3.0], [0.0, 0.0]])
    clear = line_of_sight(sources, targets, wall_a, wall_b)
    assert clear.tolist() == [[False, True, True, True]]  # behind, short of it, past its end, here
