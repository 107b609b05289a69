"""Load and validate floor-plan files (JSON; the format is documented in docs/map-format.md).

Every problem is reported as one :class:`MapError` that names the field
(``doors[2].wall``) and what is wrong with it, so a person can fix the file.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from core.geometry import point_segment_distance, polygon_self_intersects
from core.world.model import (
    KIND_DOOR,
    KIND_WALL,
    MATERIALS,
    Door,
    Nodes,
    Pose,
    Room,
    SegmentArrays,
    TrashCan,
    Wall,
    World,
)
from core.world.nodes import derive_nodes, nodes_from_list

BUILTIN_MAP = "builtin"
ROBOT_RADIUS = 0.25
"""Metres; nodes and starts must keep this clearance from every wall."""


class MapError(ValueError):
    """A map file is invalid. ``field`` names the offending field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def builtin_map_path() -> Path:
    """Path of the built-in office map shipped with the package."""
    return Path(str(resources.files("core.world") / "maps" / "office.json"))


def load_world(path: str | Path | None = None) -> World:
    """Load a map file (``None`` or ``"builtin"`` for the built-in map) and validate it.

    Raises:
        MapError: the file is not valid JSON or breaks a rule of the format.
        FileNotFoundError: there is no such file.
    """
    if path is None or str(path) == BUILTIN_MAP:
        path = builtin_map_path()
    text = Path(path).read_text(encoding="utf-8")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MapError("<file>", f"not valid JSON: {exc.msg} at line {exc.lineno}") from exc
    return world_from_dict(doc, source_json=text)


def world_from_dict(doc: Any, source_json: str = "") -> World:
    """Validate a parsed map document and build the :class:`World`."""
    if not isinstance(doc, dict):
        raise MapError("<file>", "the top level must be an object")
    name = _string(doc, "name", "name")
    walls = tuple(_wall(w, f"walls[{i}]") for i, w in enumerate(_list(doc, "walls", "walls", 1)))
    _unique([w.id for w in walls], "walls", "id")
    wall_by_id = {w.id: w for w in walls}
    rooms = tuple(_room(r, f"rooms[{i}]") for i, r in enumerate(_list(doc, "rooms", "rooms", 1)))
    _unique([r.name for r in rooms], "rooms", "name")
    room_names = {r.name for r in rooms}
    doors = tuple(
        _door(d, f"doors[{i}]", wall_by_id, room_names)
        for i, d in enumerate(_list(doc, "doors", "doors", 0, default=[]))
    )
    _unique([d.id for d in doors], "doors", "id")
    cans = tuple(
        _trash_can(c, f"trash_cans[{i}]")
        for i, c in enumerate(_list(doc, "trash_cans", "trash_cans", 0, default=[]))
    )
    segments = _segments(walls, doors)
    starts = _starts(doc.get("starts"), segments)
    nodes = _nodes(doc, rooms, segments)
    wall_height = _number(doc, "wall_height", "wall_height", default=2.5, low=0.5)
    return World(name, walls, doors, rooms, cans, starts, nodes, segments, wall_height, source_json)


# ---------------------------------------------------------------- field readers


def _get(obj: dict, key: str, field: str, default: Any = ...) -> Any:
    if not isinstance(obj, dict):
        raise MapError(field.rsplit(".", 1)[0], "must be an object")
    if key not in obj:
        if default is ...:
            raise MapError(field, "missing required field")
        return default
    return obj[key]


def _string(obj: dict, key: str, field: str, default: Any = ...) -> str:
    value = _get(obj, key, field, default)
    if not isinstance(value, str) or not value:
        raise MapError(field, f"must be a non-empty string, got {value!r}")
    return value


def _number(obj: dict, key: str, field: str, default: Any = ..., low: float | None = None) -> float:
    value = _get(obj, key, field, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise MapError(field, f"must be a finite number, got {value!r}")
    if low is not None and value < low:
        raise MapError(field, f"must be at least {low}, got {value}")
    return float(value)


def _point(value: Any, field: str) -> tuple[float, float]:
    ok = isinstance(value, list | tuple) and len(value) == 2
    ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok or not all(np.isfinite(value)):
        raise MapError(field, f"must be a point [x, y] in metres, got {value!r}")
    return float(value[0]), float(value[1])


def _list(obj: dict, key: str, field: str, min_len: int, default: Any = ...) -> list:
    value = _get(obj, key, field, default)
    if not isinstance(value, list):
        raise MapError(field, f"must be a list, got {type(value).__name__}")
    if len(value) < min_len:
        raise MapError(field, f"needs at least {min_len} entries")
    return value


def _unique(values: list[str], field: str, key: str) -> None:
    seen: set[str] = set()
    for i, value in enumerate(values):
        if value in seen:
            raise MapError(f"{field}[{i}].{key}", f"duplicate {key} {value!r}")
        seen.add(value)


def _wall(obj: Any, field: str) -> Wall:
    a = _point(_get(obj, "a", f"{field}.a"), f"{field}.a")
    b = _point(_get(obj, "b", f"{field}.b"), f"{field}.b")
    if np.hypot(b[0] - a[0], b[1] - a[1]) < 0.05:
        raise MapError(field, "wall is shorter than 5 cm")
    material = _get(obj, "material", f"{field}.material", "smooth")
    if material not in MATERIALS:
        raise MapError(f"{field}.material", f"must be one of {list(MATERIALS)}, got {material!r}")
    texture = _get(obj, "texture", f"{field}.texture", 0)
    if not isinstance(texture, int) or isinstance(texture, bool):
        raise MapError(f"{field}.texture", f"must be an integer, got {texture!r}")
    return Wall(_string(obj, "id", f"{field}.id"), a, b, material, texture)


def _room(obj: Any, field: str) -> Room:
    raw = _list(obj, "polygon", f"{field}.polygon", 3)
    polygon = tuple(_point(p, f"{field}.polygon[{i}]") for i, p in enumerate(raw))
    crossing = polygon_self_intersects(np.asarray(polygon))
    if crossing is not None:
        i, j = crossing
        raise MapError(f"{field}.polygon", f"crosses itself (edge {i} crosses edge {j})")
    kind = _get(obj, "kind", f"{field}.kind", "room")
    if kind not in ("room", "corridor"):
        raise MapError(f"{field}.kind", f"must be 'room' or 'corridor', got {kind!r}")
    return Room(_string(obj, "name", f"{field}.name"), polygon, kind)


def _door(obj: Any, field: str, walls: dict[str, Wall], rooms: set[str]) -> Door:
    wall_id = _string(obj, "wall", f"{field}.wall")
    if wall_id not in walls:
        raise MapError(f"{field}.wall", f"no wall with id {wall_id!r}")
    center = _point(_get(obj, "center", f"{field}.center"), f"{field}.center")
    width = _number(obj, "width", f"{field}.width", default=0.9, low=0.3)
    wall = walls[wall_id]
    a, b = np.asarray(wall.a), np.asarray(wall.b)
    off = point_segment_distance(np.asarray(center)[None], a[None], b[None])[0, 0]
    if off > 0.02:
        raise MapError(f"{field}.center", f"is {off:.2f} m off wall {wall_id!r}: not on the wall")
    along = float(np.dot(np.asarray(center) - a, b - a) / np.linalg.norm(b - a))
    if along - width / 2 < -1e-6 or along + width / 2 > np.linalg.norm(b - a) + 1e-6:
        raise MapError(f"{field}.width", f"a {width} m door does not fit in wall {wall_id!r}")
    leads_to = _string(obj, "leads_to", f"{field}.leads_to")
    if leads_to not in rooms:
        raise MapError(f"{field}.leads_to", f"no room named {leads_to!r}")
    is_open = _get(obj, "open", f"{field}.open", True)
    if not isinstance(is_open, bool):
        raise MapError(f"{field}.open", f"must be true or false, got {is_open!r}")
    return Door(_string(obj, "id", f"{field}.id"), wall_id, center, width, is_open, leads_to)


def _trash_can(obj: Any, field: str) -> TrashCan:
    raw = _get(obj, "positions", f"{field}.positions")
    if not isinstance(raw, dict) or not raw:
        raise MapError(f"{field}.positions", "must be a non-empty object of name -> [x, y]")
    positions = {k: _point(v, f"{field}.positions.{k}") for k, v in raw.items()}
    position = _string(obj, "position", f"{field}.position", default=sorted(positions)[0])
    if position not in positions:
        raise MapError(f"{field}.position", f"must be one of {sorted(positions)}, got {position!r}")
    return TrashCan(
        id=_string(obj, "id", f"{field}.id"),
        colour=_string(obj, "colour", f"{field}.colour", default="yellow"),
        radius=_number(obj, "radius", f"{field}.radius", default=0.2, low=0.05),
        height=_number(obj, "height", f"{field}.height", default=0.7, low=0.1),
        positions=positions,
        position=position,
    )


def _starts(raw: Any, segments: SegmentArrays) -> dict[str, Pose]:
    if not isinstance(raw, dict) or not raw:
        raise MapError("starts", "must be a non-empty object of name -> {x, y, theta}")
    starts = {}
    for name, obj in raw.items():
        field = f"starts.{name}"
        pose = Pose(
            _number(obj, "x", f"{field}.x"),
            _number(obj, "y", f"{field}.y"),
            _number(obj, "theta", f"{field}.theta", default=0.0),
        )
        clearance = point_segment_distance(
            np.array([[pose.x, pose.y]]), segments.a, segments.b
        ).min()
        if clearance < ROBOT_RADIUS:
            raise MapError(
                field,
                f"is inside a wall ({clearance:.2f} m from one, robot radius {ROBOT_RADIUS} m)",
            )
        starts[name] = pose
    return starts


def _nodes(doc: dict, rooms: tuple[Room, ...], segments: SegmentArrays):
    landmarks_raw = doc.get("landmarks", {})
    if not isinstance(landmarks_raw, dict):
        raise MapError("landmarks", "must be an object of name -> [x, y]")
    landmarks = {k: _point(v, f"landmarks.{k}") for k, v in landmarks_raw.items()}
    if "nodes" in doc:
        raw = _list(doc, "nodes", "nodes", 1)
        points = [_point(n, f"nodes[{i}]") for i, n in enumerate(raw)]
        spacing = _number(doc, "node_spacing", "node_spacing", default=1.0, low=0.2)
        nodes = nodes_from_list(np.asarray(points), spacing, segments)
    else:
        spacing = _number(doc, "node_spacing", "node_spacing", default=1.0, low=0.2)
        nodes = derive_nodes(rooms, segments, spacing, clearance=ROBOT_RADIUS + 0.15)
    clearance = point_segment_distance(nodes.xy, segments.a, segments.b).min(axis=1)
    bad = np.flatnonzero(clearance < ROBOT_RADIUS)
    if bad.size:
        i = int(bad[0])
        raise MapError(
            f"nodes[{i}]",
            f"node at {nodes.xy[i].tolist()} is inside a wall ({clearance[i]:.2f} m from one)",
        )
    named = {}
    for key, xy in landmarks.items():
        index = nodes.nearest(xy)
        if np.linalg.norm(nodes.xy[index] - np.asarray(xy)) > 0.75 * spacing:
            raise MapError(
                f"landmarks.{key}", f"no node within {0.75 * spacing:.2f} m of {list(xy)}"
            )
        named[key] = index
    return Nodes(nodes.xy, nodes.neighbors, named)


def _segments(walls: tuple[Wall, ...], doors: tuple[Door, ...]) -> SegmentArrays:
    """Cut door openings out of their walls; closed doors become door-leaf segments."""
    a_list, b_list, smooth, kind, texture, offset = [], [], [], [], [], []

    def add(p, q, is_smooth, k, tex, off):
        a_list.append(p)
        b_list.append(q)
        smooth.append(is_smooth)
        kind.append(k)
        texture.append(tex)
        offset.append(off)

    for wall in walls:
        a, b = np.asarray(wall.a), np.asarray(wall.b)
        length = float(np.linalg.norm(b - a))
        unit = (b - a) / length
        cuts = sorted(
            (float(np.dot(np.asarray(d.center) - a, unit)), d) for d in doors if d.wall == wall.id
        )
        start = 0.0
        for along, door in cuts:
            lo, hi = along - door.width / 2, along + door.width / 2
            if lo - start > 0.01:
                add(
                    a + unit * start,
                    a + unit * lo,
                    wall.material == "smooth",
                    KIND_WALL,
                    wall.texture,
                    start,
                )
            if not door.open:
                add(a + unit * lo, a + unit * hi, False, KIND_DOOR, -1, lo)
            start = max(start, hi)
        if length - start > 0.01:
            add(a + unit * start, b, wall.material == "smooth", KIND_WALL, wall.texture, start)
    seg_a, seg_b = np.array(a_list, dtype=np.float64), np.array(b_list, dtype=np.float64)
    return SegmentArrays(
        a=seg_a,
        b=seg_b,
        smooth=np.array(smooth, dtype=bool),
        kind=np.array(kind, dtype=np.int8),
        texture=np.array(texture, dtype=np.int32),
        offset=np.array(offset, dtype=np.float64),
        length=np.linalg.norm(seg_b - seg_a, axis=1),
    )
