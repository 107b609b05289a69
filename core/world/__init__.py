"""Floor plans: walls, doors, rooms, trash cans, starts and topological nodes."""

from core.world.loader import BUILTIN_MAP, MapError, builtin_map_path, load_world, world_from_dict
from core.world.model import HEADINGS, Door, Nodes, Pose, Room, SegmentArrays, TrashCan, Wall, World

__all__ = [
    "BUILTIN_MAP",
    "HEADINGS",
    "Door",
    "MapError",
    "Nodes",
    "Pose",
    "Room",
    "SegmentArrays",
    "TrashCan",
    "Wall",
    "World",
    "builtin_map_path",
    "load_world",
    "world_from_dict",
]
