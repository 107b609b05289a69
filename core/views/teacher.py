"""The emulated teacher of the paper's experiment.

Signals for one move from ``a`` to ``b`` (positions in metres):

* ``+3`` when ``b`` is in the destination room (the task is done);
* otherwise ``-1`` when ``b`` is in a wrong room (a room other than the destination;
  corridors are neutral), plus ``-1`` when the move increased the distance to the
  destination's door (the nearest open door leading into it).
"""

from __future__ import annotations

import numpy as np

from core.world.model import World

__all__ = ["REWARD", "PUNISHMENT", "EmulatedTeacher"]

REWARD = 3.0
PUNISHMENT = -1.0


class EmulatedTeacher:
    """Rewards and punishments for reaching room ``destination`` of ``world``."""

    def __init__(self, world: World, destination: str) -> None:
        world.room(destination)  # KeyError for an unknown room
        self.world = world
        self.destination = destination
        doors = [d for d in world.doors if d.leads_to == destination and d.open]
        doors = doors or [d for d in world.doors if d.leads_to == destination]
        if not doors:
            raise ValueError(f"room {destination!r} has no door")
        self.doors = np.array([d.center for d in doors], dtype=np.float64)
        self._kinds = {r.name: r.kind for r in world.rooms}

    def room_of(self, xy: np.ndarray | tuple[float, float]) -> str | None:
        """The room containing ``xy`` (points on a shared edge nudged, as for the nodes)."""
        return self.world.room_at(np.asarray(xy, dtype=np.float64) + 1e-6)

    def door_distance(self, xy: np.ndarray | tuple[float, float]) -> float:
        """Metres from ``xy`` to the nearest door of the destination."""
        return float(np.min(np.linalg.norm(self.doors - np.asarray(xy, dtype=np.float64), axis=1)))

    def in_destination(self, xy: np.ndarray | tuple[float, float]) -> bool:
        """Whether ``xy`` lies in the destination room."""
        return self.room_of(xy) == self.destination

    def signal(
        self, a: np.ndarray | tuple[float, float], b: np.ndarray | tuple[float, float]
    ) -> float:
        """The teacher's signal for the move from ``a`` to ``b``."""
        room = self.room_of(b)
        if room == self.destination:
            return REWARD
        r = 0.0
        if room is not None and self._kinds.get(room) == "room":
            r += PUNISHMENT
        if self.door_distance(b) > self.door_distance(a) + 1e-9:
            r += PUNISHMENT
        return r
