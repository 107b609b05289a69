"""The static part of the teacher scene: floor, walls, doors, room names, trash cans.

Drawn once when the adapter starts (viser replays it to every browser that joins).
Walls are drawn lower than they are (``WALL_DISPLAY_HEIGHT``) so that the teacher
looking down at the floor plan can see the robot behind them; the simulator's
sonar uses the real height. Node paths::

    /world/floor/slab       a thin box under the whole map
    /world/floor/lines      1 m grid lines (world frame)
    /world/walls            one batched node: every wall piece and closed door leaf
    /world/doors            one batched node: a floor strip per door (green open, red closed)
    /world/rooms/<name>     a label per room
    /world/trash_cans/<id>  a cylinder per trash can
"""

from __future__ import annotations

import re

import numpy as np
import viser

from core.world.model import KIND_DOOR, World
from server.scene import frames

WALL_DISPLAY_HEIGHT = 0.3
"""Metres: how tall walls are drawn. The map's walls are 2.5 m: those would hide the robot,
and the local grid is drawn just above the walls so that its occupied cells show."""
WALL_THICKNESS = 0.14
"""Metres: walls are segments; they are drawn this thick, centred on the segment."""
DOOR_STRIP_DEPTH = 0.35
"""Metres across the wall that a door's floor strip covers."""


def unit_box() -> tuple[np.ndarray, np.ndarray]:
    """A 1 x 1 x 1 box centred at the origin: vertices (8, 3) float32, faces (12, 3) uint32."""
    v = np.array(
        [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)],
        dtype=np.float32,
    )
    # Vertex index = 4*ix + 2*iy + iz; faces wound counter-clockwise seen from outside.
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2],  # -x
            [4, 6, 7], [4, 7, 5],  # +x
            [0, 4, 5], [0, 5, 1],  # -y
            [2, 3, 7], [2, 7, 6],  # +y
            [0, 2, 6], [0, 6, 4],  # -z
            [1, 5, 7], [1, 7, 3],  # +z
        ],
        dtype=np.uint32,
    )  # fmt: skip
    return v, faces


def node_name(text: str) -> str:
    """A scene-path-safe version of a name (``"South corridor"`` -> ``"south_corridor"``)."""
    return re.sub(r"[^a-z0-9_]+", "_", text.lower()).strip("_") or "unnamed"


def add_world(server: viser.ViserServer, world: World) -> dict[str, object]:
    """Draw the static map; returns the handles by path."""
    scene = server.scene
    handles: dict[str, object] = {}
    xmin, ymin, xmax, ymax = world.bounds
    margin = 1.0
    width, height = xmax - xmin + 2 * margin, ymax - ymin + 2 * margin
    centre = ((xmin + xmax) / 2, (ymin + ymax) / 2)

    handles["/world"] = scene.add_frame("/world", show_axes=False)
    handles["/world/floor"] = scene.add_frame("/world/floor", show_axes=False)
    handles["/world/floor/slab"] = scene.add_box(
        "/world/floor/slab",
        color=frames.FLOOR,
        dimensions=(width, height, 0.02),
        position=(centre[0], centre[1], -0.011),
        cast_shadow=False,
    )
    # Grid lines as plain line segments: viser's add_grid plane is drawn over
    # translucent nodes (it hid the occupancy texture), so it is not used.
    line_points, line_colours = _floor_lines(
        xmin - margin, ymin - margin, xmax + margin, ymax + margin
    )
    handles["/world/floor/lines"] = scene.add_line_segments(
        "/world/floor/lines", line_points, line_colours, thickness=0.015
    )

    handles["/world/walls"] = _add_walls(server, world)
    doors = _add_doors(server, world)
    if doors is not None:
        handles["/world/doors"] = doors

    for room in world.rooms:
        polygon = np.asarray(room.polygon, dtype=np.float64)
        cx, cy = polygon.mean(axis=0)
        path = f"/world/rooms/{node_name(room.name)}"
        handles[path] = scene.add_label(
            path,
            room.name,
            position=(float(cx), float(cy), 0.05),
            anchor="center-center",
            font_screen_scale=0.9 if room.kind == "corridor" else 1.2,
        )

    for can in world.trash_cans:
        path = f"/world/trash_cans/{node_name(can.id)}"
        x, y = can.xy
        handles[path] = scene.add_cylinder(
            path,
            radius=can.radius,
            height=can.height,
            color=frames.TRASH_CAN_COLOURS.get(can.colour, (241, 196, 15)),
            position=(float(x), float(y), can.height / 2),
        )
    return handles


def _floor_lines(
    xmin: float, ymin: float, xmax: float, ymax: float, z: float = 0.001
) -> tuple[np.ndarray, np.ndarray]:
    """1 m grid lines over the floor, every 5th darker: points (L, 2, 3), colours (L, 2, 3)."""
    xs = np.arange(np.ceil(xmin), np.floor(xmax) + 1)
    ys = np.arange(np.ceil(ymin), np.floor(ymax) + 1)
    vertical = [((x, ymin, z), (x, ymax, z)) for x in xs]
    horizontal = [((xmin, y, z), (xmax, y, z)) for y in ys]
    points = np.array(vertical + horizontal, dtype=np.float32)
    major = np.concatenate([xs % 5 == 0, ys % 5 == 0])
    colours = np.where(major[:, None, None], (186, 184, 178), (216, 214, 208))
    return points, np.broadcast_to(colours, points.shape).astype(np.uint8)


def _add_walls(server: viser.ViserServer, world: World) -> viser.BatchedMeshHandle:
    """Every solid segment as one box instance: smooth, rough and closed-door colours."""
    seg = world.segments
    centre = (seg.a + seg.b) / 2
    edge = seg.b - seg.a
    length = np.linalg.norm(edge, axis=1)
    yaw = np.arctan2(edge[:, 1], edge[:, 0])
    n = len(length)
    positions = np.column_stack([centre, np.full(n, WALL_DISPLAY_HEIGHT / 2)]).astype(np.float32)
    scales = np.column_stack(
        [length + WALL_THICKNESS, np.full(n, WALL_THICKNESS), np.full(n, WALL_DISPLAY_HEIGHT)]
    ).astype(np.float32)
    colours = np.where(seg.smooth[:, None], frames.WALL_SMOOTH, frames.WALL_ROUGH)
    colours = np.where((seg.kind == KIND_DOOR)[:, None], frames.DOOR_CLOSED, colours)
    vertices, faces = unit_box()
    return server.scene.add_batched_meshes_simple(
        "/world/walls",
        vertices=vertices,
        faces=faces,
        batched_wxyzs=frames.yaw_wxyz_batch(yaw),
        batched_positions=positions,
        batched_scales=scales,
        batched_colors=colours.astype(np.uint8),
        lod="off",
        flat_shading=True,
    )


def _add_doors(server: viser.ViserServer, world: World) -> viser.BatchedMeshHandle | None:
    """A floor strip across every door, green where open and red where closed."""
    if not world.doors:
        return None
    walls = {wall.id: wall for wall in world.walls}
    yaw, positions, scales, colours = [], [], [], []
    for door in world.doors:
        wall = walls.get(door.wall)
        if wall is None:
            continue
        yaw.append(np.arctan2(wall.b[1] - wall.a[1], wall.b[0] - wall.a[0]))
        positions.append((door.center[0], door.center[1], 0.004))
        scales.append((door.width, DOOR_STRIP_DEPTH, 0.008))
        colours.append(frames.DOOR_OPEN if door.open else frames.DOOR_CLOSED)
    if not yaw:
        return None
    vertices, faces = unit_box()
    return server.scene.add_batched_meshes_simple(
        "/world/doors",
        vertices=vertices,
        faces=faces,
        batched_wxyzs=frames.yaw_wxyz_batch(np.asarray(yaw)),
        batched_positions=np.asarray(positions, dtype=np.float32),
        batched_scales=np.asarray(scales, dtype=np.float32),
        batched_colors=np.asarray(colours, dtype=np.uint8),
        lod="off",
        # a flat face turned up to the light is drawn nearly white under "standard": the
        # strips' red and green would fade into the floor (as the Teach squares did)
        material="toon3",
        cast_shadow=False,
    )
