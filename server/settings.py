"""How one Pavlov server process is configured (one frozen value, made by the CLI or a test)."""

from __future__ import annotations

from dataclasses import dataclass

from storage.db import default_database_url

MAX_SCENE_FPS = 60.0
"""The most scene frames a second that can be asked for."""


def valid_scene_fps(fps: float) -> bool:
    """Whether ``fps`` is more than 0 and at most :data:`MAX_SCENE_FPS` (NaN is not)."""
    return 0.0 < fps <= MAX_SCENE_FPS


@dataclass(frozen=True)
class Settings:
    """Everything :func:`server.app.create_app` needs; the defaults are ``pavlov serve``'s."""

    host: str = "127.0.0.1"  # the HTTP server binds to loopback unless told otherwise
    port: int = 8000
    db_url: str | None = None  # any SQLAlchemy URL; None: SQLite in the user's data directory
    map_path: str | None = None  # a map file; None (or "builtin"): the built-in office map
    seed: int = 0  # the live session's first seed
    rate_hz: float = 10.0  # simulation steps per second
    # the most scene frames a second sent to the browsers (a browser without a GPU keeps up
    # with fewer; the simulation's rate is unchanged)
    scene_fps: float = 10.0
    viser: bool = True  # start the viser scene and serve its client under /viser/
    viser_port: int = 0  # the scene's loopback port; 0 picks a free one
    start_sim: bool = True  # step on a thread; False leaves stepping to explicit "step" commands

    @property
    def database_url(self) -> str:
        """``db_url``, or the default SQLite file when none was given."""
        return self.db_url or default_database_url()
