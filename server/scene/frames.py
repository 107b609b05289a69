"""Frames, units and colours of the teacher scene, written down once.

The scene's world frame is the map's world frame (:mod:`core.geometry`):
right-handed, +x east, +y north, **+Z up**, metres and radians. A robot pose
``(x, y, theta)`` becomes the transform ``T_world_robot`` whose x axis is the
robot's forward direction and y axis its left. The local occupancy grid is drawn
in the robot frame (``T_world_grid = T_world_robot`` of the *true* pose), so
row 0 of the grid array is at ``x_robot = +3.2`` m and column 0 at
``y_robot = +3.2`` m (see :mod:`core.perception.grid`).

viser wants a rotation as a unit quaternion ``wxyz`` and a translation
``position`` (the transform from the node to its parent).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.labels import FEATURES

UP = "+z"
"""The scene's up direction, as viser spells it."""


@dataclass(frozen=True)
class Transform:
    """A rigid transform for a viser node: ``wxyz`` rotation and ``position`` (metres)."""

    wxyz: np.ndarray
    position: np.ndarray


def yaw_wxyz(theta: float) -> np.ndarray:
    """(4,) float64 unit quaternion ``(w, x, y, z)`` of a rotation by ``theta`` rad about +Z."""
    half = 0.5 * float(theta)
    return np.array([np.cos(half), 0.0, 0.0, np.sin(half)])


def yaw_wxyz_batch(theta: np.ndarray) -> np.ndarray:
    """(N, 4) float32 quaternions of rotations by ``theta`` (N,) rad about +Z."""
    half = 0.5 * np.asarray(theta, dtype=np.float64)
    out = np.zeros((half.size, 4), dtype=np.float32)
    out[:, 0] = np.cos(half)
    out[:, 3] = np.sin(half)
    return out


def T_world_robot(pose: np.ndarray, z: float = 0.0) -> Transform:
    """The robot frame at ``pose = (x, y, theta)`` (world frame), lifted ``z`` metres."""
    x, y, theta = (float(v) for v in np.asarray(pose)[:3])
    return Transform(yaw_wxyz(theta), np.array([x, y, z]))


# --- colours (RGB uint8) -------------------------------------------------------------------

FLOOR = (236, 234, 228)
WALL_SMOOTH = (64, 128, 204)  # smooth walls reflect sonar specularly: cool, glassy blue
WALL_ROUGH = (168, 112, 64)  # rough walls scatter: warm, plaster brown
DOOR_CLOSED = (196, 84, 60)
DOOR_OPEN = (80, 170, 100)
ROBOT = (52, 73, 94)
ROBOT_HEADING = (242, 196, 15)
GHOST = (155, 89, 182)
TRAIL_TRUE = (41, 128, 185)
TRAIL_ODOM = (155, 89, 182)
SONAR_ECHO = (39, 174, 96)
SONAR_SPECULAR = (231, 76, 60)
SONAR_MAX = (150, 150, 150)
QUADRANT = (230, 126, 34)
PREDICTION_AGREES = (39, 174, 96)  # the detector's feature is the oracle's
PREDICTION_DISAGREES = (231, 76, 60)  # the detector says something else

TRASH_CAN_COLOURS: dict[str, tuple[int, int, int]] = {
    "yellow": (241, 196, 15),
    "red": (231, 76, 60),
    "green": (46, 204, 113),
    "blue": (52, 152, 219),
}

FEATURE_COLOURS: dict[str, str] = {
    "wall": "#b5946f",
    "opening": "#3fa66a",
    "door": "#c4543c",
    "undefined": "#8a8f98",
}
"""CSS colours of the four features (the same in the scene labels and the web page)."""
assert tuple(FEATURE_COLOURS) == FEATURES

GRID_FREE = np.array([252, 252, 250], dtype=np.float64)
GRID_UNKNOWN = np.array([196, 198, 204], dtype=np.float64)
GRID_OCCUPIED = np.array([28, 32, 44], dtype=np.float64)


def logodds_colours(logodds: np.ndarray, limit: float = 3.5) -> np.ndarray:
    """RGB uint8 of occupancy log-odds: free white, unknown grey, occupied near black.

    Args:
        logodds: any shape of float log-odds.
        limit: the log-odds drawn at full strength (the grid clips at 3.5).

    Returns:
        ``logodds.shape + (3,)`` uint8.
    """
    strength = np.clip(np.asarray(logodds, dtype=np.float64) / limit, -1.0, 1.0)[..., None]
    towards = np.where(strength > 0, GRID_OCCUPIED, GRID_FREE)
    rgb = GRID_UNKNOWN + np.abs(strength) * (towards - GRID_UNKNOWN)
    return np.round(rgb).astype(np.uint8)


def grid_picture(logodds: np.ndarray, scale: int = 6) -> np.ndarray:
    """The (32, 32) grid as an RGB picture, robot facing up, quadrant lines drawn.

    Returns:
        ``(32*scale, 32*scale, 3)`` uint8; row 0 (the front edge) at the top.
    """
    rgb = logodds_colours(logodds)
    picture = np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1)
    mid = picture.shape[0] // 2
    picture[mid - 1 : mid + 1, :] = QUADRANT
    picture[:, mid - 1 : mid + 1] = QUADRANT
    # The robot: a small dark dot at the centre, with a yellow tick towards the front.
    r = max(scale // 2, 2)
    picture[mid - r : mid + r, mid - r : mid + r] = ROBOT
    picture[mid - 3 * r : mid - r, mid - 1 : mid + 1] = ROBOT_HEADING
    return picture
