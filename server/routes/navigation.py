"""``/api/belief``, ``/api/navigate``, ``/api/recycle``: the navigator and the can hunt.

Commands run on the simulation thread through :meth:`LiveSession.call`
(:mod:`server.navigation` does the work). Unknown targets are 404 with the valid
range or names in the message; malformed bodies are 422; a stop while another controller
(teaching) drives is 409.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from fastapi import APIRouter, HTTPException, Request

from core.world.model import World
from server import navigation
from server.deps import LiveDep
from server.jobs import current_detector
from server.live import LiveSession
from server.schemas import BeliefOut, NavigateOut, NavigateRequest, RecycleOut, RecycleRequest

router = APIRouter(prefix="/api", tags=["navigation"])

COMMAND_TIMEOUT_S = 10.0


@router.get("/belief", response_model=BeliefOut)
def get_belief(live: LiveDep) -> dict[str, Any]:
    """The navigator's belief over (node, heading) states (uniform before any run)."""
    return navigation.belief_summary(live.world, live.snapshot())


@router.post("/navigate", response_model=NavigateOut, response_model_exclude_none=True)
def post_navigate(body: NavigateRequest, live: LiveDep, request: Request) -> dict[str, Any]:
    """Go to a node, room or landmark; or stop; or kidnap the robot."""
    if body.action == "stop":
        if not _call(live, navigation.stop):
            mode = live.snapshot().mode
            raise HTTPException(
                status_code=409,
                detail=f"nothing to stop here: the robot is driven by {mode!r}, which has "
                "its own stop (teaching: POST /api/teach/{task}/stop)",
            )
        return {"status": "stopped"}
    if body.action == "kidnap":
        return _call(live, navigation.kidnap)
    goal = resolve_goal(live.world, body)
    promoted = current_detector(request.app)
    detector = promoted[1] if promoted is not None else None
    return _call(
        live,
        lambda s: navigation.start_navigation(
            s, goal, detector=detector, observations=body.observations, belief=body.belief
        ),
    )


@router.post("/recycle", response_model=RecycleOut)
def post_recycle(body: RecycleRequest, live: LiveDep) -> dict[str, Any]:
    """Place the trash can at a named position and start the hunt from here."""
    can = live.world.trash_can()
    if can is None:
        raise HTTPException(status_code=409, detail="this map has no trash can")
    if body.position not in can.positions:
        raise HTTPException(
            status_code=422,
            detail=f"unknown trash-can position {body.position!r}; "
            f"positions are {', '.join(sorted(can.positions))}",
        )
    return _call(live, lambda s: navigation.start_recycle(s, body.position))


def resolve_goal(world: World, body: NavigateRequest) -> int:
    """The node index a go request names; 404 naming the valid range or names."""
    landmarks = world.nodes.landmarks
    if body.node is not None:
        if not 0 <= body.node < len(world.nodes):
            raise HTTPException(
                status_code=404,
                detail=f"no node {body.node}; nodes are 0..{len(world.nodes) - 1}",
            )
        return body.node
    if body.room is not None:
        rooms = sorted({r.name for r in world.rooms} & set(landmarks))
        if body.room not in rooms:
            raise HTTPException(
                status_code=404,
                detail=f"no room {body.room!r} to go to; rooms are {', '.join(rooms)}",
            )
        return landmarks[body.room]
    if body.landmark not in landmarks:
        raise HTTPException(
            status_code=404,
            detail=f"no landmark {body.landmark!r}; landmarks are {', '.join(landmarks)}",
        )
    return landmarks[body.landmark]


def _call(live: LiveSession, command: Callable[[LiveSession], Any]) -> Any:
    try:
        return live.call(command, timeout=COMMAND_TIMEOUT_S)
    except (ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else str(error)
        raise HTTPException(status_code=422, detail=str(message)) from error
    except FutureTimeout as error:
        raise HTTPException(
            status_code=503, detail=f"the simulation did not answer within {COMMAND_TIMEOUT_S} s"
        ) from error
