"""Synthetic, structured training sets for tests, benchmarks and demos without a simulator.

They are cartoons of the real data -- enough structure for a net to learn and for a test to
demand a fixed accuracy, not a model of sonar physics. Every draw comes from the given
``numpy.random.Generator``.
"""

from __future__ import annotations

import numpy as np

from core.labels import FEATURE_INDEX
from core.learn.hsi import trashcan_labels
from core.learn.networks import N_DIRECTIONS, N_FEATURES, QUADRANT_SHAPE

CAMERA_FIELD_OF_VIEW_RAD: float = np.radians(60.0)
"""Horizontal field of view assumed by :func:`synthetic_camera_inputs`."""


def synthetic_quadrant(
    feature: int,
    rng: np.random.Generator,
    noise: float = 1.0,
    specular_probability: float = 0.3,
) -> np.ndarray:
    """One (16, 32) float32 log-odds quadrant showing ``feature`` (a FEATURES index).

    Row 0 is next to the robot. wall: a 2-cell occupied band at a random distance, free in
    front of it, unknown behind; door: the same band with a free gap of 6-10 cells; opening:
    free near the robot, unknown far away; undefined: patchy random evidence. Then Gaussian
    noise (standard deviation ``noise``, log-odds), and a fraction ``specular_probability``
    of the occupied cells turned free (a crude specular reflection).
    """
    depth, width = QUADRANT_SHAPE
    confidence = rng.uniform(1.5, 4.0)
    grid = np.zeros(QUADRANT_SHAPE, dtype=np.float32)
    if feature in (FEATURE_INDEX["wall"], FEATURE_INDEX["door"]):
        row = int(rng.integers(2, 9))
        grid[:row] = -confidence
        grid[row : row + 2] = confidence
        if feature == FEATURE_INDEX["door"]:
            gap = int(rng.integers(6, 11))
            start = int(rng.integers(width // 2 - gap // 2 - 4, width // 2 - gap // 2 + 5))
            grid[row:, start : start + gap] = -confidence
    elif feature == FEATURE_INDEX["opening"]:
        grid[: int(rng.integers(10, depth + 1))] = -confidence
    else:
        evidence = rng.uniform(-confidence, confidence, size=QUADRANT_SHAPE)
        grid = np.where(rng.random(QUADRANT_SHAPE) < 0.5, evidence, 0.0).astype(np.float32)
    grid += rng.normal(0.0, noise, size=QUADRANT_SHAPE).astype(np.float32)
    specular = (grid > 0) & (rng.random(QUADRANT_SHAPE) < specular_probability)
    grid[specular] = -1.0
    return grid


def synthetic_quadrants(
    n_grids: int,
    rng: np.random.Generator,
    noise: float = 1.0,
    specular_probability: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """A labelled feature set: independent quadrants with uniformly drawn features
    (``noise`` and ``specular_probability`` as in :func:`synthetic_quadrant`).

    Returns:
        quadrants: (n_grids, 4, 16, 32) float32 log-odds; labels: (n_grids, 4) int64.
    """
    labels = rng.integers(0, N_FEATURES, size=(n_grids, N_DIRECTIONS))
    quadrants = np.stack(
        [
            np.stack([synthetic_quadrant(int(f), rng, noise, specular_probability) for f in row])
            for row in labels
        ]
    )
    return quadrants.astype(np.float32), labels.astype(np.int64)


def synthetic_camera_inputs(
    n_images: int, rng: np.random.Generator, flip_probability: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """A labelled trash-can set: a yellow rectangle in a 20 x 20 mask.

    The can's bearing sets the rectangle's column (+ = left of centre), its distance the
    size (about 6 / distance cells wide); one image in ten has no can. Labels come from
    :func:`core.learn.hsi.trashcan_labels`.

    Returns:
        inputs: (n_images, 400) float32 in {0, 1}; labels: (n_images, 6) float32 in {0, 1}.
    """
    side = 20
    inputs = np.zeros((n_images, side, side), dtype=np.float32)
    labels = np.zeros((n_images, 6), dtype=np.float32)
    for k in range(n_images):
        if rng.random() < 0.1:
            labels[k] = trashcan_labels(None, None)
            continue
        bearing = rng.uniform(-0.5, 0.5) * CAMERA_FIELD_OF_VIEW_RAD
        distance = rng.uniform(0.5, 4.0)
        centre = side / 2 - bearing / CAMERA_FIELD_OF_VIEW_RAD * side
        half_width = max(0.5, 3.0 / distance)
        low, high = round(centre - half_width), round(centre + half_width)
        inputs[k, 12 - round(half_width) : 12 + round(2 * half_width), max(0, low) : high] = 1.0
        labels[k] = trashcan_labels(bearing, distance)
    flips = rng.random(inputs.shape) < flip_probability
    inputs[flips] = 1.0 - inputs[flips]
    return inputs.reshape(n_images, -1), labels
