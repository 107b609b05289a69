"""The ground-truth feature oracle: the teacher who labels examples and judges in tests.

For a pose ``(x, y, theta)`` it gives, for each direction ``k`` of
:data:`core.labels.DIRECTIONS` (angle ``phi = theta + k * pi/2``), one feature
index of :data:`core.labels.FEATURES`, by this rule computed from the map alone
(no sensor noise, no specular loss):

1. DOOR if some door (open or closed) of the map has its centre
   - within ``DOOR_RANGE`` (2.0 m) of the robot,
   - at a bearing within ``DOOR_HALF_ANGLE`` (35 degrees) of ``phi``,
   - in a wall that the direction meets at ``DOOR_MIN_WALL_ANGLE`` (45 degrees)
     or more, i.e. the wall roughly faces the robot, and
   - in plain view: the straight line from the robot to the door centre meets no
     segment more than ``DOOR_VISIBILITY_SLACK`` (0.1 m) before the centre (a
     closed door's own leaf does not hide it).
2. Otherwise cast ``FAN_RAYS`` (7) rays from the robot centre, evenly spread over
   ``phi +- FAN_HALF_ANGLE`` (15 degrees), against all segments (walls and
   closed-door leaves); ``d`` is the median hit distance (inf for no hit within
   ``RAY_MAX_RANGE``):
   - WALL if ``d < WALL_RANGE`` (2.0 m),
   - OPENING if ``d > OPENING_RANGE`` (3.0 m),
   - UNDEFINED otherwise (the feature is too far to tell from the 6.4 m grid).

On the built-in office map (2 m wide corridors) this gives, in a corridor facing
along it: front opening, left wall, back opening, right wall (the paper's
example); a corridor end within 2 m is a wall; a side branch at a junction is an
opening; a door beside or ahead of the robot within 2 m is a door.
"""

from __future__ import annotations

import numpy as np

from core.geometry import cast_rays, wrap_angle
from core.labels import DIRECTIONS, FEATURE_INDEX
from core.world.model import World

DOOR_RANGE = 2.0
"""Metres: doors farther than this from the robot centre are not reported."""
DOOR_HALF_ANGLE = np.deg2rad(35.0)
"""Radians: a door's centre must lie within this bearing of the direction."""
DOOR_MIN_WALL_ANGLE = np.deg2rad(45.0)
"""Radians: the direction must meet the door's wall at least this steeply."""
DOOR_VISIBILITY_SLACK = 0.1
"""Metres: an occluding hit must be this much nearer than the door centre to hide it."""
FAN_HALF_ANGLE = np.deg2rad(15.0)
"""Radians: half-width of the ray fan cast in each direction."""
FAN_RAYS = 7
"""Rays per fan (odd, so the median is one ray's distance)."""
WALL_RANGE = 2.0
"""Metres: a median hit nearer than this is a wall."""
OPENING_RANGE = 3.0
"""Metres: a median hit farther than this (or none) is an opening."""
RAY_MAX_RANGE = 50.0
"""Metres: rays look this far."""

_WALL = FEATURE_INDEX["wall"]
_OPENING = FEATURE_INDEX["opening"]
_DOOR = FEATURE_INDEX["door"]
_UNDEFINED = FEATURE_INDEX["undefined"]
_N_DIRECTIONS = len(DIRECTIONS)


def oracle_features(world: World, pose: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """The true feature in each direction from a pose.

    Args:
        world: the map.
        pose: ``(x, y, theta)`` in the world frame (metres, radians).

    Returns:
        (4,) int64 feature indices (:data:`core.labels.FEATURES`) in DIRECTIONS order.
    """
    return oracle_features_batch(world, np.asarray(pose, dtype=np.float64)[None])[0]


def oracle_features_batch(world: World, poses: np.ndarray) -> np.ndarray:
    """:func:`oracle_features` for many poses at once.

    Args:
        poses: (P, 3) ``(x, y, theta)`` rows.

    Returns:
        (P, 4) int64 feature indices.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"expected (P, 3) poses, got shape {poses.shape}")
    xy = poses[:, :2]
    phi = poses[:, 2:3] + np.arange(_N_DIRECTIONS) * (np.pi / 2.0)  # (P, 4)
    median = _median_hit_distance(world, xy, phi)
    features = np.full(phi.shape, _UNDEFINED, dtype=np.int64)
    features[median < WALL_RANGE] = _WALL
    features[median > OPENING_RANGE] = _OPENING
    features[_door_ahead(world, xy, phi)] = _DOOR
    return features


def _median_hit_distance(world: World, xy: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(P, 4) median distance of each direction's ray fan to the nearest segment (inf: none)."""
    offsets = np.linspace(-FAN_HALF_ANGLE, FAN_HALF_ANGLE, FAN_RAYS)
    angles = phi[:, :, None] + offsets  # (P, 4, F)
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
    origins = np.repeat(xy, _N_DIRECTIONS * FAN_RAYS, axis=0)
    hits = cast_rays(origins, directions, world.segments.a, world.segments.b, RAY_MAX_RANGE)
    return np.median(hits.distance.reshape(angles.shape), axis=-1)


def _door_ahead(world: World, xy: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(P, 4) bool: a visible door within range lies in that direction (rule 1)."""
    if not world.doors:
        return np.zeros(phi.shape, dtype=bool)
    walls = {w.id: w for w in world.walls}
    centres = np.array([d.center for d in world.doors], dtype=np.float64)  # (D, 2)
    wall_dir = np.array(
        [np.subtract(walls[d.wall].b, walls[d.wall].a) for d in world.doors], dtype=np.float64
    )
    wall_angle = np.arctan2(wall_dir[:, 1], wall_dir[:, 0])  # (D,)
    rel = centres[None] - xy[:, None]  # (P, D, 2)
    dist = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0])
    near = (dist <= DOOR_RANGE) & (dist > 1e-6)
    visible = np.zeros(dist.shape, dtype=bool)
    p_idx, d_idx = np.nonzero(near)
    if p_idx.size:
        unit = rel[p_idx, d_idx] / dist[p_idx, d_idx, None]
        hits = cast_rays(xy[p_idx], unit, world.segments.a, world.segments.b, DOOR_RANGE)
        visible[p_idx, d_idx] = hits.distance >= dist[p_idx, d_idx] - DOOR_VISIBILITY_SLACK
    off_axis = np.abs(wrap_angle(bearing[:, None, :] - phi[:, :, None]))  # (P, 4, D)
    # Angle between the direction and the wall line, folded into [0, pi/2].
    crossing = np.abs(wrap_angle(phi[:, :, None] - wall_angle[None, None, :]))
    crossing = np.minimum(crossing, np.pi - crossing)
    ahead = (off_axis <= DOOR_HALF_ANGLE) & (crossing >= DOOR_MIN_WALL_ANGLE)
    return np.any(ahead & visible[:, None, :], axis=-1)
