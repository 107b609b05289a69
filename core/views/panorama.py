"""The panorama's geometry: size, vertical focal length and the angle of one column.

Panoramas are (HEIGHT, WIDTH) grey images, 360 degrees wide, column 0 along the heading and
counter-clockwise, the horizon between rows HEIGHT / 2 - 1 and HEIGHT / 2
(:func:`core.sim.camera.render_panorama`).
"""

from __future__ import annotations

import numpy as np

from core.sim.camera import PANORAMA_SHAPE, PANORAMA_VFOV_DEG

__all__ = ["COLUMN_COS", "COLUMN_RAD", "COLUMN_SIN", "FOCAL_PX", "HEIGHT", "WIDTH"]

HEIGHT, WIDTH = PANORAMA_SHAPE
FOCAL_PX = 0.5 * HEIGHT / np.tan(np.radians(PANORAMA_VFOV_DEG) / 2.0)
"""Vertical focal length of the panorama, pixels (103.9 at the 60 degree field of view)."""
COLUMN_RAD = 2.0 * np.pi / WIDTH
"""Bearing step of one column, radians."""
COLUMN_COS = np.cos(np.arange(WIDTH) * COLUMN_RAD)
COLUMN_SIN = np.sin(np.arange(WIDTH) * COLUMN_RAD)
"""(W,) the cosine and sine of each column's bearing in the robot frame."""
