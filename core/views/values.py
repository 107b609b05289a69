"""Task values: one value per stored view per task (the paper's vectors v)."""

from __future__ import annotations

import numpy as np

__all__ = ["INIT_SCALE", "init_values"]

INIT_SCALE = 1e-7
"""Initial values are drawn from U(-INIT_SCALE, INIT_SCALE), as in the paper."""


def init_values(
    n_tasks: int, n_views: int, rng: np.random.Generator, scale: float = INIT_SCALE
) -> np.ndarray:
    """Fresh values.

    Returns:
        (n_tasks, n_views) float64 values, uniform on [-scale, scale).
    """
    return rng.uniform(-scale, scale, size=(n_tasks, n_views))
