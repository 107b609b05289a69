"""Quadrant decomposition of the local grid."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels import DIRECTION_INDEX
from core.perception.grid import OccupancyGrid
from core.perception.quadrants import quadrants

LEFT, FRONT, BACK, RIGHT = (DIRECTION_INDEX[k] for k in ("left", "front", "back", "right"))


def _where(q: np.ndarray) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in rc) for rc in np.argwhere(q > 0)]


def test_cell_far_on_the_left_appears_at_the_top_of_the_left_quadrant():
    grid = np.zeros((32, 32), dtype=np.float32)
    grid[10, 1] = 1.0  # near the left edge, a little ahead of the robot
    q = quadrants(grid)
    assert q.shape == (4, 16, 32) and q.dtype == np.float32
    # Facing left, the cell is 1 row from the far edge and ahead of the robot,
    # which is on the right-hand side when facing left.
    assert _where(q[LEFT]) == [(1, 21)]
    assert _where(q[FRONT]) == [(10, 1)]  # front quadrant: left-hand side
    assert _where(q[BACK]) == [] and _where(q[RIGHT]) == []


def test_cells_far_right_and_behind():
    grid = np.zeros((32, 32))
    grid[20, 30] = 1.0  # behind the robot, near the right edge
    q = quadrants(grid)
    assert _where(q[RIGHT]) == [(1, 20)]  # facing right, "behind" is on the right-hand side
    assert _where(q[BACK]) == [(11, 1)]  # facing back, the robot's right is on the left
    assert _where(q[FRONT]) == [] and _where(q[LEFT]) == []


def test_turning_left_makes_the_left_quadrant_the_front():
    rng = np.random.default_rng(1)
    grid = OccupancyGrid()
    grid.logodds[:] = rng.uniform(-3, 3, (32, 32)).astype(np.float32)
    before = quadrants(grid.logodds)
    grid.move((0.0, 0.0, np.pi / 2))
    after = quadrants(grid.logodds)
    np.testing.assert_allclose(after[FRONT], before[LEFT], atol=1e-4)
    np.testing.assert_allclose(after[BACK], before[RIGHT], atol=1e-4)


def test_batch_matches_single_and_bad_shapes_raise():
    rng = np.random.default_rng(2)
    grids = rng.normal(size=(5, 32, 32))
    batch = quadrants(grids)
    assert batch.shape == (5, 4, 16, 32) and batch.flags.c_contiguous
    for b in range(5):
        np.testing.assert_array_equal(batch[b], quadrants(grids[b]))
    with pytest.raises(ValueError):
        quadrants(np.zeros((16, 32)))
