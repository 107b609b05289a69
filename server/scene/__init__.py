"""The viser teacher scene: the one adapter where all viser calls live.

- :mod:`server.scene.frames`: frames, units, colours (+Z up, metres, radians, x forward).
- :mod:`server.scene.world`: the static map (walls, doors, rooms, trash cans).
- :mod:`server.scene.robot`: robot, ghost, trails, sonar cones, local grid, labels.
- :mod:`server.scene.gui`: the teacher's control panel (drive, run, label this grid).
- :mod:`server.scene.adapter`: :class:`SceneAdapter`, the server and its updater thread.
- :mod:`server.scene.proxy`: FastAPI routes that serve viser's client and proxy its socket.
"""

from server.scene.adapter import SceneAdapter
from server.scene.proxy import make_viser_router

__all__ = ["SceneAdapter", "make_viser_router"]
