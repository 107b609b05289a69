"""Arrays as bytes: the stored layouts of occupancy grids and camera images.

Occupancy grid: ``(32, 32) float32`` log-odds, row-major (C order), little-endian
IEEE-754 float32, 4096 bytes. Row ``i`` and column ``j`` follow the grid's own
convention as produced by the perception code; storage does not reinterpret them.

Camera image: ``(100, 100, 3) uint8`` RGB, row-major (C order), rows top to
bottom, channels R, G, B interleaved, 30000 bytes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

GRID_SHAPE: tuple[int, int] = (32, 32)
GRID_DTYPE = np.dtype("<f4")
GRID_NBYTES = GRID_SHAPE[0] * GRID_SHAPE[1] * GRID_DTYPE.itemsize

IMAGE_SHAPE: tuple[int, int, int] = (100, 100, 3)
IMAGE_DTYPE = np.dtype("u1")
IMAGE_NBYTES = IMAGE_SHAPE[0] * IMAGE_SHAPE[1] * IMAGE_SHAPE[2]


def encode_grid(occupancy_logodds: npt.ArrayLike) -> bytes:
    """``(32, 32)`` log-odds (any float dtype) to 4096 little-endian float32 bytes."""
    grid = np.asarray(occupancy_logodds)
    if grid.shape != GRID_SHAPE:
        raise ValueError(f"occupancy grid must have shape {GRID_SHAPE}, got {grid.shape}")
    if not np.issubdtype(grid.dtype, np.number):
        raise ValueError(f"occupancy grid must be numeric, got dtype {grid.dtype}")
    if not np.all(np.isfinite(grid)):
        raise ValueError("occupancy grid contains NaN or infinite log-odds")
    return np.ascontiguousarray(grid, dtype=GRID_DTYPE).tobytes()


def decode_grid(blob: bytes) -> npt.NDArray[np.float32]:
    """4096 stored bytes to a writable ``(32, 32) float32`` array (native byte order)."""
    if len(blob) != GRID_NBYTES:
        raise ValueError(f"occupancy grid blob must be {GRID_NBYTES} bytes, got {len(blob)}")
    return np.frombuffer(blob, dtype=GRID_DTYPE).reshape(GRID_SHAPE).astype(np.float32)


def encode_image(image_rgb: npt.ArrayLike) -> bytes:
    """``(100, 100, 3) uint8`` RGB to 30000 bytes; other dtypes are refused, not cast."""
    image = np.asarray(image_rgb)
    if image.shape != IMAGE_SHAPE:
        raise ValueError(f"camera image must have shape {IMAGE_SHAPE}, got {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(f"camera image must be uint8, got dtype {image.dtype}")
    return np.ascontiguousarray(image).tobytes()


def decode_image(blob: bytes) -> npt.NDArray[np.uint8]:
    """30000 stored bytes to a writable ``(100, 100, 3) uint8`` RGB array."""
    if len(blob) != IMAGE_NBYTES:
        raise ValueError(f"camera image blob must be {IMAGE_NBYTES} bytes, got {len(blob)}")
    return np.frombuffer(blob, dtype=IMAGE_DTYPE).reshape(IMAGE_SHAPE).copy()
