"""``/api/robot``: the live robot's state, and commands that drive it.

Commands go through :meth:`LiveSession.call`, so they run on the simulation
thread between steps; the reply is the state right after the command.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

import numpy as np
from fastapi import APIRouter, HTTPException, Response

from core.labels import DIRECTIONS, FEATURES
from server.deps import LiveDep
from server.live import LiveSession, LiveState
from server.schemas import (
    DriveCommand,
    GridSummary,
    PauseCommand,
    PoseOut,
    RateCommand,
    ResetCommand,
    ResumeCommand,
    RobotCommand,
    RobotState,
    StepCommand,
    StopCommand,
    VelocityOut,
    WanderCommand,
)

router = APIRouter(prefix="/api/robot", tags=["robot"])

OCCUPIED_LOGODDS = float(np.log(0.7 / 0.3))
"""Log-odds of p = 0.7: cells above it count as occupied, below minus it as free."""
COMMAND_TIMEOUT_S = 5.0


@router.get("", response_model=RobotState)
async def get_robot(live: LiveDep) -> Response:
    """The latest state of the live robot."""
    return Response(content=robot_state_json(live.snapshot()), media_type="application/json")


@router.post("/command", response_model=RobotState)
def post_robot_command(command: RobotCommand, live: LiveDep) -> RobotState:
    """Apply one command on the simulation thread; 422 if the session refuses it."""
    act = _action(command)

    def apply(session: LiveSession) -> LiveState:
        act(session)
        # The snapshot is published at the next step; report the drive settings as they are now.
        return dataclasses.replace(
            session.snapshot(),
            mode=session.mode,
            paused=session.paused,
            rate_hz=session.rate_hz,
            velocity=session.velocity,
        )

    try:
        state = live.call(apply, timeout=COMMAND_TIMEOUT_S)
    except ValueError as error:
        raise HTTPException(status_code=422, detail=str(error)) from error
    except FutureTimeout as error:
        raise HTTPException(
            status_code=503, detail=f"the simulation did not answer within {COMMAND_TIMEOUT_S} s"
        ) from error
    return robot_state(state)


def _action(command: Any) -> Callable[[LiveSession], object]:
    """What a command does to the session."""
    match command:
        case DriveCommand(v=v, omega=omega):
            return lambda s: s.set_velocity(v, omega)
        case StopCommand():
            return lambda s: s.set_mode("manual")  # manual mode starts at (0, 0)
        case WanderCommand():
            return lambda s: s.set_mode("wander")
        case PauseCommand():
            return lambda s: s.set_paused(True)
        case ResumeCommand():
            return lambda s: s.set_paused(False)
        case StepCommand():
            return lambda s: s.step_once()
        case ResetCommand(seed=seed):
            return lambda s: s.reset(seed)
        case RateCommand(hz=hz):
            return lambda s: s.set_rate(hz)
    raise AssertionError(f"unhandled command {command!r}")  # pragma: no cover


_last_encoded: tuple[LiveState, bytes] | None = None


def robot_state_json(state: LiveState) -> bytes:
    """:func:`robot_state` as JSON, encoded once per snapshot (it changes at the sim's rate,
    while many clients poll it)."""
    global _last_encoded
    cached = _last_encoded
    if cached is not None and cached[0] is state:
        return cached[1]
    encoded = robot_state(state).model_dump_json().encode()
    _last_encoded = (state, encoded)
    return encoded


def robot_state(state: LiveState) -> RobotState:
    """The API view of one live-session snapshot."""
    grid = state.grid
    return RobotState(
        step=state.step,
        seed=state.seed,
        true_pose=_pose(state.true_pose),
        odometric_pose=_pose(state.odometric_pose),
        sonar=[float(r) if np.isfinite(r) else None for r in state.sonar],
        specular=[bool(flag) for flag in state.specular],
        bumpers=[bool(flag) for flag in state.bumpers],
        grid=GridSummary(
            occupied_cells=int(np.count_nonzero(grid > OCCUPIED_LOGODDS)),
            free_cells=int(np.count_nonzero(grid < -OCCUPIED_LOGODDS)),
            mean_logodds=float(grid.mean()),
        ),
        oracle={d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, state.oracle, strict=True)},
        mode=state.mode,
        paused=state.paused,
        velocity=VelocityOut(v=state.velocity[0], omega=state.velocity[1]),
        rate_hz=state.rate_hz,
        achieved_hz=state.achieved_hz,
    )


def _pose(pose: np.ndarray) -> PoseOut:
    x, y, theta = (float(value) for value in pose)
    return PoseOut(x=x, y=y, theta=theta)
