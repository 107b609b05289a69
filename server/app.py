"""The FastAPI application: ``create_app(settings)`` and its lifespan.

The lifespan starts, in order, the database (engine, connection check,
migrations, the map row), the live session's simulation thread and the viser
scene, and stops them in reverse. Nothing connects at import time.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from functools import partial
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from core.labels import DIRECTIONS, FEATURES
from core.world import World, load_world
from server.jobs import JobRunner, restore_promoted_detectors
from server.live import LiveSession, LiveState
from server.routes import floorplan, grids, health, jobs, models, navigation, robot
from server.routes import teach as teach_routes
from server.scene_services import SceneServices
from server.settings import Settings
from server.teaching import TeachingService
from storage.db import (
    DatabaseUnavailable,
    check_connection,
    make_engine,
    redacted,
    session_factory,
    transaction,
)
from storage.errors import InvalidLabel, MapConflict, NotFound
from storage.migrate import upgrade
from storage.repositories import LabelCounts, add_grid_example, count_labels, get_or_create_map

log = logging.getLogger(__name__)

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
"""The static pages: ``/`` is ``web/index.html``, ``/teach`` ``web/teach.html``,
``/training`` ``web/training.html``."""


def static_dir() -> Path:
    """What ``/static/`` serves: ``web/static/`` when there is one, else ``web/``."""
    return WEB_DIR / "static" if (WEB_DIR / "static").is_dir() else WEB_DIR


def save_grid(
    sessions: sessionmaker[Session],
    map_id: int,
    state: LiveState,
    labels: dict[str, str],
    labeller: str,
) -> int:
    """Store the live grid of ``state`` in its own transaction; return the new row's id.

    ``labels`` maps every direction to a feature (or is empty: store unlabelled).
    The oracle's features, both poses and the seed are stored with it.
    """
    oracle_labels = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, state.oracle, strict=True)}
    with transaction(sessions) as session:
        row = add_grid_example(
            session=session,
            map_id=map_id,
            seed=state.seed,
            occupancy_logodds=state.grid,
            true_pose=state.true_pose,
            odom_pose=state.odometric_pose,
            source="live",
            oracle_labels=oracle_labels,
            labels=dict(labels) if labels else None,
            labeller=labeller if labels else None,
        )
        return row.id


def count_grid_labels(sessions: sessionmaker[Session], map_id: int | None = None) -> LabelCounts:
    """The labelled-grid counts by direction and feature, in their own transaction."""
    with transaction(sessions) as session:
        return count_labels(session=session, map_id=map_id)


def _load_scene() -> tuple[type, Callable[..., Any]]:
    """The viser adapter and its proxy router factory, with a clear error if absent."""
    try:
        from server.scene import SceneAdapter
        from server.scene.proxy import make_viser_router
    except ImportError as error:
        raise ImportError(
            "the viser scene (server.scene.SceneAdapter, server.scene.proxy.make_viser_router) "
            f"is not available: {error}; create the app with Settings(viser=False) to run "
            "the API alone"
        ) from error
    return SceneAdapter, make_viser_router


def open_database(settings: Settings, world: World) -> tuple[Engine, sessionmaker[Session], int]:
    """Connect (or raise :class:`DatabaseUnavailable`), migrate, and store the map row.

    Returns the engine, its session factory and the map row's id.
    """
    engine = make_engine(settings.database_url)
    try:
        check_connection(engine)
        upgrade(engine)
        sessions = session_factory(engine)
        with transaction(sessions) as session:
            row = get_or_create_map(session=session, name=world.name, map_json=world.source_json)
            return engine, sessions, row.id
    except BaseException:
        engine.dispose()
        raise


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Start the database, the live session and the scene; stop them in reverse."""
    settings: Settings = app.state.settings
    world = load_world(settings.map_path)
    engine, sessions, map_id = open_database(settings, world)
    app.state.engine, app.state.sessions, app.state.map_id = engine, sessions, map_id
    app.state.save_grid = partial(save_grid, sessions, map_id)
    live = app.state.live = LiveSession(world, seed=settings.seed, rate_hz=settings.rate_hz)
    # Teaching: the view database is built lazily, on first use (about 10 s for a new database,
    # most of it the layout's views ahead; afterwards read back from the database). The scene
    # builds it beside the app's startup (SceneAdapter._start_teach).
    app.state.teaching = TeachingService(sessions, map_id, world, live)
    runner = app.state.jobs = JobRunner(sessions)
    scene = None
    try:
        restore_promoted_detectors(app, sessions)
        runner.start()
        if settings.start_sim:
            live.start()
        if settings.viser:
            scene_class, _ = _load_scene()
            services = SceneServices(app, sessions, runner)
            scene = scene_class(live, host="127.0.0.1", port=settings.viser_port,
                                max_fps=settings.scene_fps,
                                save_grid=app.state.save_grid,
                                teaching=app.state.teaching,
                                get_counts=partial(count_grid_labels, sessions),
                                **services.scene_kwargs())  # fmt: skip
            scene.start()
            app.state.scene = scene
        log.info("up: map %r (id %d), database %s", world.name, map_id,
                 redacted(engine.url))  # fmt: skip
        yield
    finally:
        app.state.scene = None
        if scene is not None:
            scene.stop()
        live.stop()
        runner.stop()
        engine.dispose()


def create_app(settings: Settings | None = None) -> FastAPI:
    """The Pavlov web app; the lifespan does the connecting, so this is cheap."""
    settings = settings or Settings()
    app = FastAPI(
        title="Pavlov",
        summary="A teaching lab for a simulated mobile robot.",
        version=_version(),
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.scene = None
    _add_error_handlers(app)
    app.include_router(health.router)
    app.include_router(robot.router)
    app.include_router(grids.router)
    app.include_router(jobs.router)
    app.include_router(models.router)
    app.include_router(navigation.router)
    app.include_router(floorplan.router)
    for router in teach_routes.routers:
        app.include_router(router)
    if settings.viser:
        _, make_viser_router = _load_scene()
        app.include_router(make_viser_router(lambda: _scene_port(app)))
    app.add_api_route("/", _index, include_in_schema=False)
    app.add_api_route("/teach", _teach_page, include_in_schema=False)
    app.add_api_route("/training", _training_page, include_in_schema=False)
    app.mount("/static", StaticFiles(directory=static_dir(), check_dir=False), name="static")
    return app


def _scene_port(app: FastAPI) -> int | None:
    """viser's loopback port, or None while the scene is not running."""
    scene = app.state.scene
    return None if scene is None else scene.port


def _index() -> FileResponse:
    """The teacher's page: the viser scene beside a status bar."""
    return _page("index.html")


def _teach_page() -> FileResponse:
    """The teaching dashboard: values on the floor plan, goal views, the signals given."""
    return _page("teach.html")


def _training_page() -> FileResponse:
    """The training dashboard: every run, its curves, its model's confusion, promote."""
    return _page("training.html")


def _page(name: str) -> FileResponse:
    page = WEB_DIR / name
    if not page.is_file():
        raise HTTPException(status_code=404, detail=f"{page} is missing")
    return FileResponse(page)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pavlov")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0.0.0"


def _validation_message(error: RequestValidationError) -> str:
    """``field: what is wrong`` for every problem, e.g. ``body.drive.v: Input should be ...``."""
    parts = []
    for item in error.errors():
        where = ".".join(str(part) for part in item.get("loc", ()))
        parts.append(f"{where}: {item.get('msg', 'invalid')}" if where else item.get("msg", ""))
    return "; ".join(parts) or "invalid request"


def _add_error_handlers(app: FastAPI) -> None:
    """Every error is ``{"detail": "<what was wrong>"}``."""

    def reply(status: int) -> Callable[[Request, Exception], JSONResponse]:
        def handler(_request: Request, error: Exception) -> JSONResponse:
            return JSONResponse({"detail": str(error)}, status_code=status)

        return handler

    def invalid_request(_request: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, RequestValidationError)
        return JSONResponse({"detail": _validation_message(error)}, status_code=422)

    def not_found(_request: Request, error: Exception) -> JSONResponse:
        assert isinstance(error, NotFound)
        what = error.table.removesuffix("s").replace("_", " ")
        return JSONResponse({"detail": f"no {what} with id {error.row_id}"}, status_code=404)

    app.add_exception_handler(RequestValidationError, invalid_request)
    app.add_exception_handler(NotFound, not_found)
    app.add_exception_handler(InvalidLabel, reply(422))
    app.add_exception_handler(MapConflict, reply(409))
    app.add_exception_handler(DatabaseUnavailable, reply(503))
