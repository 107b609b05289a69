"""Spatial decomposition of the local grid into four virtual-sensor inputs (paper section 3.1).

The 32 x 32 grid (see :mod:`core.perception.grid`: row 0 front edge, column 0
left edge) is cut into four overlapping 16 x 32 half-grids, one per direction of
:data:`core.labels.DIRECTIONS`, each rotated so that it looks like the front
half-grid of a robot facing that direction: row 0 is the far edge in that
direction, row 15 runs through the robot, and column 0 is on the left when
facing that way::

    front = grid[0:16, :]
    left  = np.rot90(grid, k=-1)[0:16, :]   # column 0 of the grid becomes row 0
    back  = np.rot90(grid, k=2)[0:16, :]
    right = np.rot90(grid, k=1)[0:16, :]    # column 31 of the grid becomes row 0

So one detector can serve all four directions, and every grid gives four
examples of 512 inputs instead of one of 1,024.
"""

from __future__ import annotations

import numpy as np

HALF = 16
"""Rows in one quadrant (half of the 32-row grid)."""

_ROT90_K: tuple[int, ...] = (0, -1, 2, 1)
"""np.rot90 turns that bring each direction of :data:`core.labels.DIRECTIONS` to the front."""


QUADRANT_CELLS = np.stack(
    [np.rot90(np.arange(4 * HALF * HALF).reshape(2 * HALF, 2 * HALF), k=k)[:HALF] for k in _ROT90_K]
)
"""(4, 16, 32) int64: flat grid index of each quadrant cell, so the cut is one gather."""


def quadrants(logodds: np.ndarray) -> np.ndarray:
    """The four half-grids in DIRECTIONS order, each turned to face forward.

    Args:
        logodds: (32, 32) or (B, 32, 32) grids (any dtype; log-odds or probabilities).

    Returns:
        (4, 16, 32) or (B, 4, 16, 32), a new contiguous array of the same dtype;
        index 1 of the direction axis is ``DIRECTIONS.index("left")``, and so on.
    """
    grid = np.asarray(logodds)
    if grid.ndim not in (2, 3) or grid.shape[-2] != grid.shape[-1] or grid.shape[-1] != 2 * HALF:
        raise ValueError(f"expected (32, 32) or (B, 32, 32) grids, got shape {grid.shape}")
    flat = grid.reshape(*grid.shape[:-2], 4 * HALF * HALF)
    return np.take(flat, QUADRANT_CELLS, axis=-1)
