"""``/api/map``: the live floor plan, as the map file it was loaded from.

The dashboard pages draw walls, doors and rooms from it (the format is
``docs/map-format.md``); the 3D scene has the same map from the server itself.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import APIRouter, HTTPException, status

from server.deps import LiveDep

router = APIRouter(prefix="/api/map", tags=["map"])


@router.get("", response_model=dict[str, Any])
def get_map(live: LiveDep) -> dict[str, Any]:
    """The live map's JSON document (``docs/map-format.md``), parsed: name, walls, doors,
    rooms, trash cans, starts and, where the file gives them, nodes and landmarks."""
    if not live.world.source_json:  # a map built in code, not read from a file
        raise HTTPException(status.HTTP_404_NOT_FOUND, "the live map has no map file")
    return json.loads(live.world.source_json)
