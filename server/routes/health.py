"""``/api/health``: is the server, its database and its simulation alive."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.deps import EngineDep, LiveDep
from server.schemas import Health
from storage.db import check_connection

router = APIRouter(prefix="/api/health", tags=["health"])


@router.get("", response_model=Health)
def get_health(request: Request, engine: EngineDep, live: LiveDep) -> Health:
    """``ok`` when the database answers (503 with the reason when it does not)."""
    check_connection(engine)  # DatabaseUnavailable -> 503
    return Health(
        status="ok",
        database="ok",
        sim_running=live.running,
        step=live.snapshot().step,
        version=request.app.version,
    )
