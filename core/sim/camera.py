"""Column ray-casting cameras: a colour pinhole camera and a 360-degree grey panorama.

The scene (Wolfenstein-style): a flat floor at z = 0, a flat ceiling at
z = ``world.wall_height``, every segment of ``world.segments`` a vertical plane from floor
to ceiling, and the trash can a vertical cylinder standing on the floor. One ray per image
column is cast in the plane (:func:`core.geometry.cast_rays` for the walls, a ray-circle
test for the can); each column then shows ceiling, wall (or can) and floor, split at the
rows where their top and bottom edges project.

Projection, with ``v`` a pixel centre's row offset below the image centre (pixels), ``f``
the focal length in pixels, ``c`` the camera height and ``d`` the depth of the surface in
that column: the pixel sees height ``z = c - v * d / f``. For the pinhole camera ``d`` is the
distance along the optical axis (ray length times the cosine of the column's angle, so
walls stay straight); for the panorama, a cylinder, ``d`` is the ray length.

How an image is built: each pixel is an index into a small colour table -- six material
slots per column (wall, skirting, band, poster, can body, can rim), then one floor and
one ceiling colour per row. Shading and lighting are applied to the table (a few hundred
entries) and the image is a single gather, so no work is done per pixel beyond a few
comparisons.

Textures: each wall's look derives deterministically from its texture id and the metres
along the wall (``offset + u * length``, continuous across door gaps): a base colour from a
muted office palette (greys, beiges, light blues; nothing yellow, so the trash can is the
only strongly yellow thing), panel seams, an optional chair rail or dado, and posters at
positions hashed from the id. Closed door leaves are brown with a dark frame and a light
lintel above 2.05 m; open doorways are gaps, so the ray sees the room beyond.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from core.geometry import cast_rays, wrap_angle
from core.sim.lighting import Lighting
from core.world.model import KIND_DOOR, Pose, World

PoseLike = Pose | np.ndarray | tuple[float, float, float]
"""A pose ``(x, y, theta)``: metres, metres, radians CCW from +x."""

__all__ = [
    "CAMERA_SHAPE",
    "PANORAMA_SHAPE",
    "PANORAMA_VFOV_DEG",
    "Lighting",
    "render_camera",
    "render_panorama",
    "visible_can",
]

CAMERA_SHAPE: tuple[int, int, int] = (100, 100, 3)
"""Colour camera image: (rows, cols, RGB) uint8; row 0 is the top, column 0 the left."""

PANORAMA_SHAPE: tuple[int, int] = (120, 720)
"""Panorama: (rows, cols) uint8 grey; column j looks ``j * 360 / cols`` degrees CCW of the
heading (column 0 along the heading)."""
PANORAMA_VFOV_DEG = 60.0
"""The panorama's vertical field of view, degrees, centred on the horizon: the floor's edge
is in view beyond ``camera_height / tan(30 deg)`` (1.73 m at the default 1 m). The pose
difference (:mod:`core.views.panorama`) reads its focal length from this."""

MAX_RANGE_M = 60.0
"""Rays farther than this see no wall (only floor and ceiling)."""

# Colours, RGB 0-255, before shading and lighting.
WALL_PALETTE = np.array(
    [
        (176, 176, 172),  # warm grey
        (196, 189, 174),  # beige
        (162, 178, 192),  # light blue
        (148, 150, 152),  # mid grey
        (184, 194, 186),  # pale sage
        (206, 203, 196),  # off-white
        (138, 154, 170),  # slate blue
        (174, 165, 158),  # taupe
        (190, 196, 204),  # cool white
        (160, 160, 168),  # lilac grey
    ],
    dtype=np.float64,
)
POSTER_PALETTE = np.array(
    [
        (150, 62, 58),  # brick red
        (62, 108, 84),  # green
        (70, 86, 142),  # blue
        (116, 80, 126),  # purple
        (226, 229, 234),  # whiteboard
        (72, 74, 80),  # dark notice board
        (170, 96, 110),  # rose
    ],
    dtype=np.float64,
)
DOOR_RGB = np.array((122, 76, 52), dtype=np.float64)
DOOR_FRAME_RGB = np.array((82, 54, 40), dtype=np.float64)
LINTEL_RGB = np.array((186, 184, 180), dtype=np.float64)
FLOOR_RGB = np.array((104, 104, 110), dtype=np.float64)
CEILING_RGB = np.array((212, 212, 214), dtype=np.float64)
CAN_RGB = np.array((220, 200, 40), dtype=np.float64)
CAN_RIM_RGB = np.array((170, 152, 30), dtype=np.float64)

SKIRTING_HEIGHT_M = 0.1
DOOR_HEIGHT_M = 2.05
DOOR_FRAME_M = 0.06
SEAM_WIDTH_M = 0.035
CAN_RIM_M = 0.05
NOISE_STD = float(np.sqrt(5.0))
"""Per-pixel noise, grey levels (only when an ``rng`` is passed; see :func:`_add_noise`)."""

LUMA = np.array((0.299, 0.587, 0.114))
"""ITU-R BT.601 luma weights, for the grey panorama."""


def _luma(rgb: np.ndarray) -> np.ndarray:
    """(...) float64 grey of (..., 3) RGB by :data:`LUMA`: products and two sums, not a
    matrix product, whose BLAS kernel (and its fused multiply-adds) differs by CPU."""
    return rgb[..., 0] * LUMA[0] + rgb[..., 1] * LUMA[1] + rgb[..., 2] * LUMA[2]


_SLOTS = 6
_WALL, _POSTER, _BAND, _SKIRT, _RIM, _CAN = range(_SLOTS)
_FLOOR, _CEILING = _SLOTS, _SLOTS + 1
_REGION_SLOT = np.array(
    [_CEILING, _WALL, _POSTER, _WALL, _BAND, _WALL, _SKIRT, _FLOOR, _RIM, _CAN, _FLOOR]
)
"""What each region of a column shows, top to bottom (see :func:`_render`)."""
_REGIONS = len(_REGION_SLOT)
_GAP_REGION = 7
"""The floor seen between a wall's foot and a nearer can's top."""


def render_camera(
    world: World,
    pose: PoseLike,
    lighting: Lighting,
    *,
    width: int = 100,
    height: int = 100,
    fov_deg: float = 60.0,
    camera_height: float = 1.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The forward colour camera at ``pose``.

    Args:
        world: the floor plan.
        pose: ``(x, y, theta)`` metres, radians (array-like or :class:`~core.world.Pose`).
        lighting: the run's lighting.
        width, height: image size in pixels (square pixels).
        fov_deg: horizontal field of view, degrees.
        camera_height: metres above the floor.
        rng: if given, adds near-Gaussian pixel noise of :data:`NOISE_STD` grey levels.

    Returns:
        (height, width, 3) uint8 RGB; column 0 is the left edge (the most CCW ray).
    """
    x, y, theta = _pose(pose)
    rel, cos_rel, focal = _pinhole_columns(width, float(fov_deg))
    angles = theta + rel
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    frame = _render(
        world, np.array([x, y]), directions, cos_rel, focal, height, camera_height, lighting
    )
    region = np.rint(frame.region_rgb).astype(np.uint8)
    backdrop = np.rint(frame.backdrop_rgb).astype(np.uint8)
    image = np.where(frame.backdrop[..., None], backdrop[:, None], region[frame.flat])
    return _add_noise(image, rng)


def render_panorama(
    world: World,
    pose: PoseLike,
    lighting: Lighting,
    *,
    width: int = PANORAMA_SHAPE[1],
    height: int = PANORAMA_SHAPE[0],
    vfov_deg: float = PANORAMA_VFOV_DEG,
    camera_height: float = 1.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """The 360-degree cylindrical panorama at ``pose``, in grey.

    Column ``j`` looks ``j * 360 / width`` degrees counter-clockwise of the heading: column
    0 along the heading, column ``width / 4`` to the left, ``width / 2`` behind. (So, unlike
    the camera, the image runs right-to-left across the scene.) The column rays are fixed in
    the world and the image is rolled by whole columns, with the heading's sub-column
    fraction rounded to 1/1024 column: turning by ``k * 360 / width`` degrees (e.g. 90
    degrees = 180 columns at the default width) gives exactly ``np.roll(panorama, -k,
    axis=1)`` when rendered without noise.

    Args:
        world, pose, lighting, camera_height, rng: as for :func:`render_camera`.
        width, height: image size in pixels.
        vfov_deg: vertical field of view, degrees.

    Returns:
        (height, width) uint8 grey (BT.601 luma of the colour scene).
    """
    x, y, theta = _pose(pose)
    steps = 1024
    column = 2.0 * np.pi / width
    ticks = int(np.rint(theta / column * steps)) % (width * steps)
    whole, fraction = divmod(ticks, steps)
    angles = (np.arange(width) + fraction / steps) * column
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    focal = 0.5 * height / np.tan(np.radians(vfov_deg) / 2.0)
    frame = _render(
        world,
        np.array([x, y]),
        directions,
        np.ones(width),
        focal,
        height,
        camera_height,
        lighting,
    )
    region = np.rint(_luma(frame.region_rgb)).astype(np.uint8)
    backdrop = np.rint(_luma(frame.backdrop_rgb)).astype(np.uint8)
    image = np.where(frame.backdrop, backdrop[:, None], region.take(frame.flat))
    return _add_noise(np.roll(image, -whole, axis=1), rng)


def visible_can(
    world: World, pose: PoseLike, fov_deg: float = 60.0, max_range: float = 8.0
) -> tuple[float, float] | None:
    """Ground truth for the trash-can labels: where the can is, if the camera sees it.

    The can counts as visible when its centre lies inside the horizontal field of view,
    within ``max_range`` and the straight line from the camera to its centre crosses no
    wall or closed door.

    Returns:
        ``(bearing_rad, distance_m)``: bearing of the can's centre from the heading
        (radians, + = left, CCW) and distance from the camera to the centre (metres); or
        None when the map has no can or the camera does not see it.
    """
    can = world.trash_can()
    if can is None:
        return None
    x, y, theta = _pose(pose)
    to_can = np.asarray(can.xy, dtype=np.float64) - np.array([x, y])
    distance = float(np.hypot(to_can[0], to_can[1]))
    if distance > max_range or distance <= can.radius:
        return None
    bearing = float(wrap_angle(np.arctan2(to_can[1], to_can[0]) - theta))
    if abs(bearing) > np.radians(fov_deg) / 2.0:
        return None
    segments = world.segments
    hits = cast_rays(
        np.array([x, y]), (to_can / distance)[None], segments.a, segments.b, max_range=distance
    )
    if np.isfinite(hits.distance[0]):
        return None
    return bearing, distance


# ---------------------------------------------------------------- rendering core


def _render(
    world: World,
    origin: np.ndarray,
    directions: np.ndarray,
    depth_factor: np.ndarray,
    focal: float,
    height: int,
    camera_height: float,
    lighting: Lighting,
) -> _Frame:
    """Colour tables and per-pixel indices for one image.

    Each column, top to bottom, is a fixed sequence of :data:`_REGIONS` regions (ceiling,
    wall, poster, wall, band, wall, skirting, floor, can rim, can, floor), some of them
    empty. Their boundaries are rows, per column; a pixel's region is the number of
    boundaries above it. Wall and can regions take one colour per (column, region); floor
    and ceiling one colour per row, whose distance sets its shade.

    Args:
        origin: (2,) camera position, metres.
        directions: (W, 2) unit ray directions, one per column.
        depth_factor: (W,) depth per metre of ray (cos of the column angle for a pinhole).
        focal: vertical focal length, pixels.
        height: rows.

    Returns:
        The image's tables and indices (see :class:`_Frame`).
    """
    n_cols = directions.shape[0]
    columns, edges = _columns(
        world, origin, directions, depth_factor, focal, camera_height, lighting
    )
    # Row r (centre offset v = r + 0.5 - H/2) lies below edge e iff r >= floor(e + H/2 - 0.5) + 1.
    first_row = np.floor(edges + (0.5 * height - 0.5)) + 1.0
    first_row = np.clip(first_row, 0, height).astype(np.int16)
    grid = _pixel_grid(height, n_cols)
    region = np.zeros((height, n_cols), dtype=np.uint8)
    below = np.empty((height, n_cols), dtype=bool)
    for boundary in first_row:
        np.greater_equal(grid.rows16, boundary[None], out=below)
        region += below.view(np.uint8)

    room_light = float(lighting.brightness(origin))
    floor_rows, ceiling_rows = _floor_and_ceiling(grid.v, focal, camera_height, world.wall_height)
    backdrop_rgb = np.where((grid.v > 0)[:, None], floor_rows, ceiling_rows) * room_light
    region_rgb = columns[:, np.minimum(_REGION_SLOT, _SLOTS - 1)].reshape(-1, 3)
    cast = lighting.channel_gains()[None]
    return _Frame(
        region_rgb=np.clip(region_rgb * cast, 0.0, 255.0),
        backdrop_rgb=np.clip(backdrop_rgb * cast, 0.0, 255.0),
        flat=grid.region_base + region,
        backdrop=(region == 0) | (region == _REGIONS - 1) | (region == _GAP_REGION),
    )


def _columns(
    world: World,
    origin: np.ndarray,
    directions: np.ndarray,
    depth_factor: np.ndarray,
    focal: float,
    camera_height: float,
    lighting: Lighting,
) -> tuple[np.ndarray, np.ndarray]:
    """What each column shows: lit slot colours and the region boundaries.

    Returns:
        colours: (W, 6, 3) float64 lit RGB per slot, before the colour cast.
        edges: (10, W) float64 boundaries between the regions of :func:`_render`, as
            pixel offsets below the image centre, non-decreasing down each column.
    """
    n_cols = directions.shape[0]
    segments = world.segments
    hits = cast_rays(origin, directions, segments.a, segments.b, max_range=MAX_RANGE_M)
    hit = hits.segment >= 0
    seg = np.where(hit, hits.segment, 0)
    ray_length = np.where(hit, hits.distance, 1e6)
    along_leaf = hits.u * segments.length[seg]
    colours, z_edges = _column_colours(
        _surface_book(world), seg, segments.offset[seg] + along_leaf, along_leaf
    )
    facing = np.abs(np.einsum("ij,ij->i", directions, segments.normal[seg]))
    hit_xy = origin[None] + directions * ray_length[:, None]
    wall_light = (0.72 + 0.28 * facing) * _distance_shade(ray_length)
    colours[:, :_RIM] *= (wall_light * lighting.brightness(hit_xy))[:, None, None]

    # A height z at depth d projects v = (camera height - z) * focal / d below the centre.
    z_edges = np.concatenate([[np.full(n_cols, world.wall_height)], z_edges, [np.zeros(n_cols)]])
    z_edges = np.minimum.accumulate(np.minimum(z_edges, world.wall_height), axis=0)
    edges = (camera_height - z_edges) * (focal / (ray_length * depth_factor))[None]  # (7, W)
    can_edges = np.full((3, n_cols), 1e9)
    can = world.trash_can()
    if can is not None:
        can_length, can_light = _can_columns(origin, directions, can.xy, can.radius)
        front = can_length < ray_length
        if np.any(front):
            can_light *= _distance_shade(can_length) * lighting.brightness(np.asarray(can.xy))
            colours[:, _RIM] = CAN_RIM_RGB * can_light[:, None]
            colours[:, _CAN] = CAN_RGB * can_light[:, None]
            can_scale = focal / (np.where(front, can_length, 1.0) * depth_factor)
            z_can = np.array([can.height, can.height - CAN_RIM_M, 0.0])[:, None]
            can_edges = np.where(front[None], (camera_height - z_can) * can_scale[None], 1e9)
            edges = np.minimum(edges, can_edges[:1])  # the can hides the wall below its top
    return colours, np.concatenate([edges, can_edges])


class _Frame(NamedTuple):
    """One rendered image, before the final per-pixel gather.

    Attributes:
        region_rgb: (W * 11, 3) float64 lit RGB per (column, region).
        backdrop_rgb: (H, 3) float64 lit RGB per row of floor (below the centre) or
            ceiling (above it).
        flat: (H, W) int64 index of each pixel's (column, region) in ``region_rgb``.
        backdrop: (H, W) bool, True where the pixel shows floor or ceiling.
    """

    region_rgb: np.ndarray
    backdrop_rgb: np.ndarray
    flat: np.ndarray
    backdrop: np.ndarray


def _column_colours(
    book: _SurfaceBook, seg: np.ndarray, along: np.ndarray, along_leaf: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-column material colours and the heights of the wall's pattern edges.

    Args:
        seg: (W,) segment index per column (0 where nothing was hit; such columns get no
            rows, their wall being a million metres away).
        along: (W,) metres along the parent wall.
        along_leaf: (W,) metres along the segment itself (for door frames).

    Returns:
        colours: (W, 6, 3) float64 unlit RGB per slot (can slots left zero).
        z_edges: (5, W) metres, top down: poster top, poster bottom, band top, band
            bottom, skirting top; an absent poster or band has zero height.
    """
    n_cols = seg.shape[0]
    texture = book.texture[seg]
    base = book.base[seg].copy()
    seam = np.mod(along, book.seam_period[seg]) < SEAM_WIDTH_M
    base[seam] *= 0.78

    rel = along - book.poster_phase[seg]
    k = np.floor(rel / book.poster_spacing[seg]).astype(np.int64)
    local = rel - k * book.poster_spacing[seg]
    poster_hash = _hash(texture, k)
    has_poster = (local < book.poster_width[seg]) & (poster_hash % 3 != 0)
    poster_rgb = POSTER_PALETTE[(poster_hash >> np.uint64(8)) % np.uint64(len(POSTER_PALETTE))]
    band_hi, band_lo = book.band_hi[seg], book.band_lo[seg]
    poster_hi = np.where(has_poster, book.poster_hi[seg], band_hi)
    poster_lo = np.where(has_poster, book.poster_lo[seg], band_hi)

    door = book.is_door[seg]
    if np.any(door):
        length = book.length[seg]
        edge = (along_leaf < DOOR_FRAME_M) | (along_leaf > length - DOOR_FRAME_M)
        base[door] = np.where(edge[door, None], DOOR_FRAME_RGB, DOOR_RGB)
        poster_rgb[door] = LINTEL_RGB
        poster_hi = np.where(door, np.inf, poster_hi)
        poster_lo = np.where(door, DOOR_HEIGHT_M, poster_lo)
        band_hi = np.where(door, SKIRTING_HEIGHT_M, band_hi)
        band_lo = np.where(door, SKIRTING_HEIGHT_M, band_lo)

    colours = np.zeros((n_cols, _SLOTS, 3))
    colours[:, _WALL] = base
    colours[:, _SKIRT] = np.where(door[:, None], DOOR_FRAME_RGB, base * 0.55)
    colours[:, _BAND] = book.band_rgb[seg]
    colours[:, _POSTER] = poster_rgb
    skirt = np.full(n_cols, SKIRTING_HEIGHT_M)
    return colours, np.stack([poster_hi, poster_lo, band_hi, band_lo, skirt])


def _can_columns(
    origin: np.ndarray, directions: np.ndarray, center: tuple[float, float], radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ray-circle intersection per column.

    Returns:
        length: (W,) metres along each ray to the can's near surface, ``inf`` on a miss.
        light: (W,) shading, 1 where the ray meets the surface head-on and darker at the
            silhouette.
    """
    to_can = np.asarray(center, dtype=np.float64) - origin
    along = directions[:, 0] * to_can[0] + directions[:, 1] * to_can[1]
    far_sq = float(to_can[0] * to_can[0] + to_can[1] * to_can[1])
    miss_sq = far_sq - along * along
    inside = radius * radius - miss_sq
    hit = (inside > 0.0) & (along > 0.0) & (far_sq > radius * radius)
    root = np.sqrt(np.maximum(inside, 0.0))
    length = np.where(hit, along - root, np.inf)
    facing = root / radius  # cos of the angle between the ray and the surface normal
    return length, 0.78 + 0.22 * facing


def _floor_and_ceiling(
    v: np.ndarray, focal: float, camera_height: float, wall_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """(H, 3) unlit floor and ceiling colour per row, darker with distance."""
    with np.errstate(divide="ignore"):
        floor_depth = np.where(v > 0, focal * camera_height / v, np.inf)
        ceiling_depth = np.where(v < 0, focal * (wall_height - camera_height) / -v, np.inf)
    floor = FLOOR_RGB[None] * (0.45 + 0.55 * np.exp(-floor_depth / 6.0))[:, None]
    ceiling = CEILING_RGB[None] * (0.6 + 0.4 * np.exp(-ceiling_depth / 10.0))[:, None]
    return floor, ceiling


def _distance_shade(length: np.ndarray) -> np.ndarray:
    """Brightness falloff with distance (metres): 1 close up, 0.35 far away."""
    return 0.35 + 0.65 * np.exp(-np.asarray(length) / 12.0)


def _add_noise(image: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
    """Add near-Gaussian pixel noise: the sum of four uniform 2-bit draws, centred.

    That is -6..6 grey levels with standard deviation :data:`NOISE_STD` (sqrt(5) ~ 2.24);
    random bytes are about ten times cheaper than ``rng.normal`` for a whole image.
    """
    if rng is None:
        return image
    bits = np.frombuffer(rng.bytes(image.size), dtype=np.uint8).reshape(image.shape)
    total = (bits & 3) + ((bits >> 2) & 3) + ((bits >> 4) & 3) + (bits >> 6)
    noisy = image.astype(np.int16) + total.astype(np.int16) - 6
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _pose(pose: PoseLike) -> tuple[float, float, float]:
    if hasattr(pose, "as_array"):
        pose = pose.as_array()
    x, y, theta = np.asarray(pose, dtype=np.float64).reshape(3)
    return float(x), float(y), float(theta)


@lru_cache(maxsize=16)
def _pinhole_columns(width: int, fov_deg: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Column angles from the optical axis (+ = left), their cosines, and the focal length."""
    focal = 0.5 * width / np.tan(np.radians(fov_deg) / 2.0)
    offsets = 0.5 * width - (np.arange(width) + 0.5)  # pixels left of the centre
    rel = np.arctan2(offsets, focal)
    return rel, np.cos(rel), float(focal)


@dataclass(frozen=True)
class _PixelGrid:
    """Pose-independent index arrays for an image of ``H`` rows and ``W`` columns."""

    v: np.ndarray  # (H,) float64 pixel-centre offsets below the image centre
    rows: np.ndarray  # (H, 1) int64 row numbers
    rows16: np.ndarray  # (H, W) int16 row numbers
    region_base: np.ndarray  # (1, W) int64 column * regions
    column_entry: np.ndarray  # (W, 1) int64 column * slots


@lru_cache(maxsize=16)
def _pixel_grid(height: int, width: int) -> _PixelGrid:
    rows = np.arange(height, dtype=np.int64)[:, None]
    grid = _PixelGrid(
        v=np.arange(height) + 0.5 - 0.5 * height,
        rows=rows,
        rows16=np.ascontiguousarray(np.broadcast_to(rows.astype(np.int16), (height, width))),
        region_base=(np.arange(width, dtype=np.int64) * _REGIONS)[None],
        column_entry=(np.arange(width, dtype=np.int64) * _SLOTS)[:, None],
    )
    for array in (grid.v, grid.rows, grid.rows16, grid.region_base, grid.column_entry):
        array.flags.writeable = False
    return grid


# ---------------------------------------------------------------- per-world surfaces


@dataclass(frozen=True)
class _SurfaceBook:
    """Per-segment texture parameters, derived once per world from the texture ids.

    All arrays are indexed by segment; lengths in metres, colours RGB 0-255.
    """

    texture: np.ndarray  # (S,) int64
    is_door: np.ndarray  # (S,) bool
    length: np.ndarray  # (S,)
    base: np.ndarray  # (S, 3)
    seam_period: np.ndarray  # (S,) panel width; huge for plain walls
    band_lo: np.ndarray  # (S,) chair rail / dado, metres; zero height for none
    band_hi: np.ndarray
    band_rgb: np.ndarray  # (S, 3)
    poster_spacing: np.ndarray
    poster_phase: np.ndarray
    poster_width: np.ndarray
    poster_lo: np.ndarray
    poster_hi: np.ndarray


_BOOKS: dict[int, tuple[weakref.ref, _SurfaceBook]] = {}


def _surface_book(world: World) -> _SurfaceBook:
    cached = _BOOKS.get(id(world))
    if cached is not None and cached[0]() is world:
        return cached[1]
    book = _make_surface_book(world)
    key = id(world)
    _BOOKS[key] = (weakref.ref(world, lambda _ref: _BOOKS.pop(key, None)), book)
    return book


def _make_surface_book(world: World) -> _SurfaceBook:
    segments = world.segments
    texture = segments.texture.astype(np.int64)

    def unit(salt: int) -> np.ndarray:
        """(S,) a uniform-looking number in [0, 1) per texture id, one stream per salt."""
        return (_hash(texture, salt) % np.uint64(10_000)) / 10_000.0

    base = WALL_PALETTE[_hash(texture, 1) % np.uint64(len(WALL_PALETTE))]
    base = base * (0.95 + 0.1 * unit(2))[:, None]
    seam_period = np.where(unit(3) < 0.3, 1e9, 0.9 + 1.3 * unit(4))
    style = _hash(texture, 5) % np.uint64(3)  # 0 plain, 1 chair rail, 2 dado
    band_lo = np.where(style == 1, 0.88, SKIRTING_HEIGHT_M)
    band_hi = np.where(
        style == 1, 0.95, np.where(style == 2, 0.95 + 0.15 * unit(6), SKIRTING_HEIGHT_M)
    )
    dado_rgb = WALL_PALETTE[_hash(texture, 7) % np.uint64(len(WALL_PALETTE))] * 0.85
    band_rgb = np.where((style == 1)[:, None], base * 0.7, dado_rgb)
    poster_spacing = 2.5 + 3.5 * unit(8)
    poster_lo = 1.1 + 0.25 * unit(11)
    return _SurfaceBook(
        texture=texture,
        is_door=segments.kind == KIND_DOOR,
        length=segments.length,
        base=base,
        seam_period=seam_period,
        band_lo=band_lo,
        band_hi=band_hi,
        band_rgb=band_rgb,
        poster_spacing=poster_spacing,
        poster_phase=poster_spacing * unit(9),
        poster_width=0.5 + 0.7 * unit(10),
        poster_lo=poster_lo,
        poster_hi=poster_lo + 0.5 + 0.4 * unit(12),
    )


def _hash(*keys: np.ndarray | int) -> np.ndarray:
    """A deterministic 64-bit mix (splitmix64) of integer arrays, elementwise; (N,) uint64."""
    arrays = [np.atleast_1d(np.asarray(key, dtype=np.int64)).astype(np.uint64) for key in keys]
    state = np.broadcast_to(np.uint64(0x9E3779B97F4A7C15), np.broadcast(*arrays).shape).copy()
    for key in arrays:
        state = state ^ key
        state = state + np.uint64(0x9E3779B97F4A7C15)
        state = (state ^ (state >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        state = (state ^ (state >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        state = state ^ (state >> np.uint64(31))
    return state
