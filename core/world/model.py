"""The floor plan as immutable objects, plus the array views the sensors need.

Units: metres and radians in the world frame (+x east, +y north, see
:mod:`core.geometry`). Everything here is read-only once built; the simulator and
perception read the precomputed arrays in :class:`SegmentArrays`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from core.geometry import points_in_polygon

MATERIALS: tuple[str, ...] = ("smooth", "rough")
"""Surface materials. Smooth walls reflect sonar specularly; rough ones scatter."""

KIND_WALL, KIND_DOOR = 0, 1
"""Segment kinds in :class:`SegmentArrays` (closed doors are solid door leaves)."""

HEADINGS: tuple[str, ...] = ("east", "north", "west", "south")
"""Compass headings of the topological states; heading k faces angle k * pi/2."""


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres and heading in radians (CCW from +x)."""

    x: float
    y: float
    theta: float

    def as_array(self) -> np.ndarray:
        """(3,) float64 ``[x, y, theta]``."""
        return np.array([self.x, self.y, self.theta], dtype=np.float64)


@dataclass(frozen=True)
class Wall:
    """A wall segment from ``a`` to ``b`` with a surface material and a texture id."""

    id: str
    a: tuple[float, float]
    b: tuple[float, float]
    material: str = "smooth"
    texture: int = 0


@dataclass(frozen=True)
class Door:
    """A door in a wall: an opening of ``width`` metres centred at ``center``.

    An open door is a gap in its wall; a closed door is a solid (rough) leaf.
    ``leads_to`` names the room on the other side.
    """

    id: str
    wall: str
    center: tuple[float, float]
    width: float
    open: bool
    leads_to: str


@dataclass(frozen=True)
class Room:
    """A named region of the floor (a simple polygon, vertices in order).

    ``kind`` is ``"room"`` or ``"corridor"``; tasks lead to rooms.
    """

    name: str
    polygon: tuple[tuple[float, float], ...]
    kind: str = "room"


@dataclass(frozen=True)
class TrashCan:
    """A coloured trash can that can stand at several named positions."""

    id: str
    colour: str
    radius: float
    height: float
    positions: dict[str, tuple[float, float]]
    position: str

    @property
    def xy(self) -> tuple[float, float]:
        """Where the can stands now, metres."""
        return self.positions[self.position]


@dataclass(frozen=True)
class SegmentArrays:
    """Every solid segment of the map as arrays, open doors cut out of their walls.

    Attributes:
        a, b: (S, 2) float64 end points, metres.
        smooth: (S,) bool, True where the surface reflects sonar specularly.
        kind: (S,) int8, :data:`KIND_WALL` or :data:`KIND_DOOR`.
        texture: (S,) int32 texture id, for the cameras.
        offset: (S,) float64, metres from the parent wall's ``a`` to this piece's
            ``a`` (so textures run on across door gaps).
        length: (S,) float64, metres.
    """

    a: np.ndarray
    b: np.ndarray
    smooth: np.ndarray
    kind: np.ndarray
    texture: np.ndarray
    offset: np.ndarray
    length: np.ndarray

    @cached_property
    def normal(self) -> np.ndarray:
        """(S, 2) unit normals (left of a->b)."""
        edge = self.b - self.a
        n = np.stack([-edge[:, 1], edge[:, 0]], axis=1)
        return n / np.linalg.norm(n, axis=1, keepdims=True)


@dataclass(frozen=True)
class Nodes:
    """The topological nodes the navigator uses.

    Attributes:
        xy: (N, 2) float64 node positions, metres.
        neighbors: (N, 4) int64, index of the adjacent node when heading east,
            north, west, south (:data:`HEADINGS`), -1 where there is none.
        landmarks: named nodes (the paper's node numbers, room entrances), name -> index.
    """

    xy: np.ndarray
    neighbors: np.ndarray
    landmarks: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    def nearest(self, xy: np.ndarray | tuple[float, float]) -> int:
        """Index of the node nearest to a point."""
        d = np.linalg.norm(self.xy - np.asarray(xy, dtype=np.float64)[None], axis=1)
        return int(np.argmin(d))


@dataclass(frozen=True)
class World:
    """A validated floor plan. Build it with :func:`core.world.load_world`."""

    name: str
    walls: tuple[Wall, ...]
    doors: tuple[Door, ...]
    rooms: tuple[Room, ...]
    trash_cans: tuple[TrashCan, ...]
    starts: dict[str, Pose]
    nodes: Nodes
    segments: SegmentArrays
    wall_height: float = 2.5
    source_json: str = ""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all segments, metres."""
        pts = np.concatenate([self.segments.a, self.segments.b])
        return (*pts.min(axis=0).tolist(), *pts.max(axis=0).tolist())

    def room_at(self, xy: np.ndarray | tuple[float, float]) -> str | None:
        """Name of the room containing the point, or None."""
        for room in self.rooms:
            if points_in_polygon(np.asarray(xy, dtype=np.float64)[None], np.asarray(room.polygon))[
                0
            ]:
                return room.name
        return None

    def room(self, name: str) -> Room:
        """The room called ``name``; KeyError if there is none."""
        for room in self.rooms:
            if room.name == name:
                return room
        raise KeyError(f"no room named {name!r}; rooms are {[r.name for r in self.rooms]}")

    def trash_can(self) -> TrashCan | None:
        """The first trash can, or None on maps without one."""
        return self.trash_cans[0] if self.trash_cans else None

    def with_trash_can_at(self, position: str) -> World:
        """A copy of this world with the first trash can moved to a named position."""
        can = self.trash_can()
        if can is None or position not in can.positions:
            known = sorted(can.positions) if can else []
            raise KeyError(f"unknown trash-can position {position!r}; known: {known}")
        moved = TrashCan(can.id, can.colour, can.radius, can.height, can.positions, position)
        return World(
            self.name,
            self.walls,
            self.doors,
            self.rooms,
            (moved, *self.trash_cans[1:]),
            self.starts,
            self.nodes,
            self.segments,
            self.wall_height,
            self.source_json,
        )


def map_digest(world: World) -> str:
    """sha256 (hex) of what defines the map: name, walls, doors, rooms, trash cans (and
    where they stand), starts, wall height and topological nodes.

    Not ``world.source_json``: a world built from a dict has none, and
    :meth:`~core.world.model.World.with_trash_can_at` keeps its map's text.
    """
    digest = hashlib.sha256(repr((world.name, world.walls, world.doors, world.rooms,
                                  world.trash_cans, world.starts,
                                  world.wall_height)).encode())  # fmt: skip
    for array in (world.nodes.xy, world.nodes.neighbors):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest()
