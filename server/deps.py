"""FastAPI dependencies, as ``Annotated`` aliases for the route signatures.

Everything comes from ``request.app.state``, filled by the lifespan of
:func:`server.app.create_app`. The accessors are ``async`` so that FastAPI calls
them on the event loop instead of hopping to its thread pool.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Annotated

from fastapi import Depends, Path, Query, Request
from sqlalchemy import Engine
from sqlalchemy.orm import Session

from server.live import LiveSession, LiveState
from server.schemas import MAX_ROW_ID
from server.settings import Settings
from storage.db import transaction

GridSaver = Callable[[LiveState, dict[str, str], str], int]
"""``save_grid(state, labels, labeller) -> id``: stores a live grid in its own transaction."""


async def get_settings(request: Request) -> Settings:
    """The app's settings."""
    return request.app.state.settings


async def get_engine(request: Request) -> Engine:
    """The database engine."""
    return request.app.state.engine


async def get_live(request: Request) -> LiveSession:
    """The live session."""
    return request.app.state.live


async def get_map_id(request: Request) -> int:
    """The id of the live session's map row."""
    return request.app.state.map_id


async def get_grid_saver(request: Request) -> GridSaver:
    """The function that stores a live grid (shared with the viser scene)."""
    return request.app.state.save_grid


def get_db_session(request: Request) -> Iterator[Session]:
    """A session inside one transaction: committed when the handler returns, else rolled back."""
    with transaction(request.app.state.sessions) as session:
        yield session


# scope="function": the transaction ends before the response is sent, so a 2xx means committed.
SessionDep = Annotated[Session, Depends(get_db_session, scope="function")]
LiveDep = Annotated[LiveSession, Depends(get_live)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
EngineDep = Annotated[Engine, Depends(get_engine)]
MapIdDep = Annotated[int, Depends(get_map_id)]
GridSaverDep = Annotated[GridSaver, Depends(get_grid_saver)]

RowId = Annotated[int, Path(le=MAX_ROW_ID, description="a row's id")]
"""A path parameter naming a stored row: one larger than any id can be is a 422, not the
database's integer overflow (a 500; see :data:`server.schemas.MAX_ROW_ID`)."""
Offset = Annotated[int, Query(ge=0, le=MAX_ROW_ID, description="rows to skip")]
"""A page's offset: beyond any table's size is a 422, not a database overflow."""
