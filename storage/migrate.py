"""Run Alembic migrations from code.

``upgrade(engine_or_url)`` brings a database to the newest revision; the
application calls it at start-up so that a fresh SQLite file just works. The
scripts live in ``storage/migrations`` and ship inside the package.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine

from storage.db import make_engine

MIGRATIONS_DIR = Path(__file__).resolve().parent / "migrations"
"""The Alembic script directory inside the installed package."""


def alembic_config() -> Config:
    """An Alembic ``Config`` built in code, pointing at the package's migrations."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("path_separator", "os")
    return config


def head_revision() -> str | None:
    """The newest revision id in the package's migrations."""
    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def upgrade(engine_or_url: Engine | str, revision: str = "head") -> None:
    """Migrate the database up to ``revision`` (default: the newest).

    Given a URL, a temporary engine is made with :func:`storage.db.make_engine`
    and disposed afterwards; given an engine, one of its connections is used and
    committed.
    """
    _run(command.upgrade, engine_or_url, revision)


def downgrade(engine_or_url: Engine | str, revision: str) -> None:
    """Migrate the database down to ``revision`` (``"base"``: drop every table)."""
    _run(command.downgrade, engine_or_url, revision)


def _run(
    alembic_command: Callable[[Config, str], None], engine_or_url: Engine | str, revision: str
) -> None:
    """Run an Alembic command on one committed connection to the database."""
    owns_engine = isinstance(engine_or_url, str)
    engine = make_engine(engine_or_url) if isinstance(engine_or_url, str) else engine_or_url
    try:
        with engine.begin() as connection:
            config = alembic_config()
            config.attributes["connection"] = connection
            alembic_command(config, revision)
    finally:
        if owns_engine:
            engine.dispose()


def current_revision(engine: Engine) -> str | None:
    """The revision the database is at, or None if it was never migrated."""
    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()
