"""The floor outline of a panorama: ranges from the floor edge, and sliding one outline over
another.

The floor is flat and every wall, door or can stands on it, so in each column the *floor
edge* (the first pixel above the image bottom that is not its row's floor grey) lies
``v = f c / rho`` pixels below the horizon: ``rho = f / v`` is the column's horizontal range
in camera heights (:func:`column_ranges`). The ranges make a 2-D outline of the visible
floor; :func:`score_fields` turns one outline into fields that score where another outline's
points land (:func:`gather`), and :func:`slide_outline` finds the distance along a direction
at which a stored outline fits the current one best.
"""

from __future__ import annotations

import cv2
import numpy as np

from core.views.panorama import COLUMN_COS, COLUMN_SIN, FOCAL_PX, HEIGHT

__all__ = [
    "CELL",
    "FIELD_HALF",
    "column_ranges",
    "free_ranges",
    "known_ranges",
    "gather",
    "outline_points",
    "rotate_points",
    "score_fields",
    "slide_outline",
]

FLOOR_TOL = 0
"""Grey levels within which a pixel counts as its row's floor colour. The captures are
noise-free and the floor has one exact grey per row, while the skirting can come within
2 levels of it; so exact equality."""
FLOOR_STEP = 4
"""Most grey levels the floor's grey changes from one row to the next (it darkens slowly
with distance; about 2 levels a row near the horizon)."""
RHO_MAX = 12.0
"""Ranges beyond this (floor edge < ~9 px, +-6% per pixel) are not used."""
CELL = 0.1
"""Score-field cell, camera heights."""
FIELD_HALF = 128
"""The score field covers +-FIELD_HALF cells (+-12.8 camera heights) around the pose."""
COARSE_TOL = 0.6
FINE_TOL = 0.22
FREE_MARGIN = 0.35
CONFLICT_WEIGHT = 1.5
SCALES = np.arange(0.3, 10.01, 0.1, dtype=np.float32)
"""Distances (camera heights) tried along the estimated direction."""


def column_ranges(panorama: np.ndarray, tol: int = FLOOR_TOL) -> np.ndarray:
    """Range per column from the floor edge, camera heights; NaN where the floor's edge is
    below the image (a near wall) or the range exceeds :data:`RHO_MAX`.

    The rows are read from the image bottom up. A row's floor grey is the most common grey
    among the columns that still show floor (not among all: near the horizon most columns
    show walls, and a wall's grey would pass for the floor's); it must stay within
    :data:`FLOOR_STEP` of the row below, or the floor has ended in every column left.

    Args:
        panorama: (120, 720) uint8 grey panorama.
        tol: grey levels within which a pixel matches its row's floor colour.
    """
    return known_ranges(free_ranges(panorama, tol))


def known_ranges(free: np.ndarray) -> np.ndarray:
    """(W,) float32 the ranges of :func:`column_ranges` from the free ranges ``free`` of
    :func:`free_ranges`: NaN where those are 0 or infinite."""
    return np.where((free > 0) & np.isfinite(free), free, np.nan).astype(np.float32)


def free_ranges(panorama: np.ndarray, tol: int = FLOOR_TOL) -> np.ndarray:
    """(W,) float32 how far the floor is seen free in each column, camera heights: the
    floor edge's range (:func:`column_ranges`), 0 where the edge is below the image (a wall
    nearer than the image shows) and infinite where the floor reaches the horizon or the
    range exceeds :data:`RHO_MAX` (nothing seen to stand in the way)."""
    run = _floor_run(panorama, tol)
    rho = _edge_range(run)
    rho[rho > RHO_MAX] = np.inf
    rho[run == 0] = 0.0
    return rho.astype(np.float32)


def _floor_run(panorama: np.ndarray, tol: int) -> np.ndarray:
    """(W,) int64 rows of floor above the image bottom in each column (HEIGHT // 2 where
    the floor reaches the horizon); see :func:`column_ranges`."""
    half = HEIGHT // 2
    up = panorama[half:][::-1].astype(np.int16)  # (60, W), row 0 = image bottom
    run = np.full(up.shape[1], half, dtype=np.int64)  # floor rows above the bottom
    cols = np.arange(up.shape[1])
    grey_below = None
    for i in range(half):
        row = up[i, cols]
        grey = int(np.bincount(row, minlength=256).argmax())
        if grey_below is not None and abs(grey - grey_below) > FLOOR_STEP:
            run[cols] = i
            break
        ended = np.abs(row - grey) > tol
        run[cols[ended]] = i
        cols = cols[~ended]
        if len(cols) == 0:
            break
        grey_below = grey
    return run


def _edge_range(run: np.ndarray) -> np.ndarray:
    """(W,) float64 ``f / v`` for the floor edge ``v = HEIGHT // 2 - run`` pixels below the
    horizon; infinite where the floor reaches the horizon (``v = 0``)."""
    v = (HEIGHT // 2 - run).astype(np.float64)  # edge offset below the horizon, pixels
    with np.errstate(divide="ignore"):
        return FOCAL_PX / v


def outline_points(rho: np.ndarray) -> np.ndarray:
    """(M, 2) float32 the floor outline in the robot frame, camera heights: the columns of
    (W,) ranges ``rho`` whose range is known."""
    ok = np.isfinite(rho)
    return np.column_stack([rho[ok] * COLUMN_COS[ok], rho[ok] * COLUMN_SIN[ok]]).astype(np.float32)


def score_fields(rho: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coarse and fine score fields of a scan on a (2F, 2F) grid of CELL-sized cells, each
    inside a border of zeros one cell wide: (2F + 2, 2F + 2) float32.

    Score = closeness to the outline (1 on it, falling to 0 at the tolerance) minus
    CONFLICT_WEIGHT where the cell lies more than FREE_MARGIN inside the seen free floor.
    The closeness is evaluated only over the outline's bounding box grown by :data:`_REACH`
    cells: farther cells are beyond both tolerances, where it is 0. (The distance transform
    itself runs over the whole grid: OpenCV's float chamfer sums round differently in a
    cropped image.)
    """
    n = 2 * FIELD_HALF
    ok = np.isfinite(rho)
    conflict = _free_floor_conflict(rho, ok)
    coarse = np.zeros((n + 2, n + 2), np.float32)
    fine = np.zeros((n + 2, n + 2), np.float32)
    inner_coarse, inner_fine = coarse[1:-1, 1:-1], fine[1:-1, 1:-1]
    np.subtract(0.0, conflict, out=inner_coarse)  # closeness 0 out of the outline's reach
    np.subtract(0.0, conflict, out=inner_fine)
    px = np.rint(rho[ok] * COLUMN_COS[ok] / CELL + FIELD_HALF).astype(np.int64)
    py = np.rint(rho[ok] * COLUMN_SIN[ok] / CELL + FIELD_HALF).astype(np.int64)
    inside = (px >= 0) & (px < n) & (py >= 0) & (py < n)
    px, py = px[inside], py[inside]
    if len(px) == 0:
        return coarse, fine
    occ = np.full((n, n), 255, np.uint8)
    occ[py, px] = 0
    x0, x1 = max(int(px.min()) - _REACH, 0), min(int(px.max()) + _REACH + 1, n)
    y0, y1 = max(int(py.min()) - _REACH, 0), min(int(py.max()) + _REACH + 1, n)
    box = (slice(y0, y1), slice(x0, x1))
    dist = cv2.distanceTransform(occ, cv2.DIST_L2, 3)[box] * CELL
    np.subtract(np.clip(1.0 - dist / COARSE_TOL, 0.0, None), conflict[box], out=inner_coarse[box])
    np.subtract(
        np.clip(1.0 - (dist / FINE_TOL) ** 2, 0.0, None), conflict[box], out=inner_fine[box]
    )
    return coarse, fine


_CHAMFER_STEP = 0.955
"""OpenCV's distance per horizontal or vertical step of ``DIST_L2`` with the 3x3 mask (the
diagonal step is 1.3693), cells."""
_REACH = int(np.ceil(max(COARSE_TOL, FINE_TOL) / CELL / _CHAMFER_STEP))
"""Cells beyond which the outline's closeness is 0 in both fields: a cell this many steps
(or more) from every outline cell has a distance of at least the larger tolerance."""


def _free_floor_conflict(rho: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(2F, 2F) float32: CONFLICT_WEIGHT where a cell lies more than FREE_MARGIN inside the
    free floor seen (the polygon through the outline; near-wall columns claim nothing), else
    0.

    "More than FREE_MARGIN from every cell outside the polygon" (the 3x3 chamfer distance
    transform, thresholded) is an erosion by the cells within FREE_MARGIN of one cell
    (:func:`_margin_kernel`).
    """
    n = 2 * FIELD_HALF
    r_free = np.where(ok, rho, 0.0)
    poly = np.column_stack([r_free * COLUMN_COS, r_free * COLUMN_SIN]) / CELL + FIELD_HALF
    free = np.zeros((n, n), np.uint8)
    cv2.fillPoly(free, [np.rint(poly).astype(np.int32)], 255)
    deep = cv2.erode(free, _MARGIN_KERNEL)  # the border counts as floor, as in the transform
    return (deep > 0).astype(np.float32) * CONFLICT_WEIGHT


def _margin_kernel() -> np.ndarray:
    """(2R + 1, 2R + 1) uint8: 1 on the cells whose distance from the centre (OpenCV's
    ``DIST_L2`` with the 3x3 mask, times CELL) is at most FREE_MARGIN."""
    r = int(np.ceil(FREE_MARGIN / CELL / _CHAMFER_STEP)) + 1
    seed = np.full((2 * r + 1, 2 * r + 1), 255, np.uint8)
    seed[r, r] = 0
    depth = cv2.distanceTransform(seed, cv2.DIST_L2, 3) * CELL
    return (depth <= FREE_MARGIN).astype(np.uint8)


_MARGIN_KERNEL = _margin_kernel()


def gather(padded: np.ndarray, pts: np.ndarray, hyp: np.ndarray) -> np.ndarray:
    """Score of each translation hypothesis: (H, 2) hyps, (M, 2) points -> (H, M) values
    of a (2F + 2, 2F + 2) field with a zero border (:meth:`PanoramaFeatures.padded_fields`);
    cells off the field read 0."""
    size = padded.shape[0]
    cells = []
    for axis in (0, 1):
        g = pts[None, :, axis] + hyp[:, None, axis]
        g *= 1.0 / CELL
        g += FIELD_HALF
        np.rint(g, out=g)
        np.clip(g, -1, size - 2, out=g)  # off the field -> the border
        g += 1.0
        cells.append(g)
    gx, gy = cells
    gy *= size
    gy += gx  # row-major index into the padded field: small integers, exact in float32
    return padded.ravel()[gy.astype(np.intp)]


def rotate_points(pts: np.ndarray, rot: float) -> np.ndarray:
    c, s = np.float32(np.cos(rot)), np.float32(np.sin(rot))
    x, y = pts[:, 0], pts[:, 1]
    # products and one sum each, not a matrix product (a BLAS kernel's FMA differs by CPU)
    return np.column_stack([x * c - y * s, x * s + y * c]).astype(np.float32)


def slide_outline(
    points: np.ndarray,
    padded_coarse: np.ndarray,
    padded_fine: np.ndarray,
    rotation: float,
    direction: float,
) -> tuple[float, float, float]:
    """Slide the stored outline ``points`` (M, 2), turned by ``rotation``, along ``direction``
    over the current outline's padded (coarse, fine) fields: the distance that fits best and
    how well it fits.

    Returns:
        (distance in camera heights, fraction of the points on the current outline, points
        inside the current free floor over those on it).
    """
    pts = rotate_points(points, rotation)
    unit = np.array([np.cos(direction), np.sin(direction)], dtype=np.float32)
    hyps = SCALES[:, None] * unit[None]
    score = gather(padded_coarse, pts[::3], hyps).sum(axis=1)
    j = int(np.argmax(score))
    lo = max(float(SCALES[j]) - 0.15, 0.0)
    fine_s = np.arange(lo, float(SCALES[j]) + 0.151, 0.025, dtype=np.float32)
    vals = gather(padded_fine, pts, fine_s[:, None] * unit[None])
    k = int(np.argmax(vals.sum(axis=1)))
    inl = int((vals[k] > 0.0).sum())
    conflict = int((vals[k] < -0.5).sum())
    return float(fine_s[k]), inl / len(pts), conflict / max(inl, 1)
