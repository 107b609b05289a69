"""Engines, sessions and transactions.

``make_engine`` is the one place that knows dialect quirks: SQLite gets WAL mode,
foreign keys, and an explicit ``BEGIN`` so that its transactions (and savepoints)
behave like PostgreSQL's.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import platformdirs
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

SQLITE_FILENAME = "pavlov.sqlite"


class DatabaseUnavailable(RuntimeError):
    """The database at ``url`` could not be reached; ``url`` never shows a password."""

    def __init__(self, url: str, reason: str) -> None:
        self.url = url
        self.reason = reason
        super().__init__(f"database {url} is unavailable: {reason}")


def default_database_url() -> str:
    """A SQLite file in the user's data directory, e.g. ``~/.local/share/pavlov/pavlov.sqlite``."""
    return f"sqlite:///{Path(platformdirs.user_data_dir('pavlov')) / SQLITE_FILENAME}"


def redacted(url: str | URL) -> str:
    """The URL as text with any password replaced by ``***``."""
    return make_url(url).render_as_string(hide_password=True)


def checked_url(url: str) -> URL:
    """``url`` parsed, with a dialect SQLAlchemy can load; ``ValueError`` saying what is
    wrong otherwise (the text itself is not echoed: it may hold a password)."""
    try:
        sa_url = make_url(url)
    except ArgumentError:
        raise ValueError(
            "not a database URL (dialect[+driver]://user:password@host/database, or sqlite:///PATH)"
        ) from None
    try:
        sa_url.get_dialect()
    except NoSuchModuleError:
        raise ValueError(
            f"no database driver for {sa_url.drivername!r} (e.g. sqlite, postgresql+psycopg)"
        ) from None
    return sa_url


def make_engine(url: str | None = None, **engine_options: Any) -> Engine:
    """An engine for ``url`` (default: :func:`default_database_url`).

    Nothing connects here; call :func:`check_connection` to fail early. For a SQLite
    file the parent directory is created. Extra keyword arguments go to
    :func:`sqlalchemy.create_engine`.
    """
    sa_url = make_url(url or default_database_url())
    engine_options.setdefault("pool_pre_ping", True)
    if sa_url.get_backend_name() != "sqlite":
        return create_engine(sa_url, **engine_options)
    if sa_url.database and sa_url.database != ":memory:":
        Path(sa_url.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(sa_url, **engine_options)
    _configure_sqlite(engine, in_memory=sa_url.database in (None, "", ":memory:"))
    return engine


def _configure_sqlite(engine: Engine, *, in_memory: bool) -> None:
    """WAL, foreign keys, and SQLAlchemy-driven BEGIN (pysqlite's own is lazy and skips DDL)."""

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Autocommit at the driver level; the "begin" hook below emits BEGIN itself.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            if not in_memory:
                cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA busy_timeout=5000")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection: Any) -> None:
        # IMMEDIATE takes the write lock up front: a transaction that reads and then
        # writes cannot then fail with "database is locked" when the job worker
        # committed in between; it waits (busy timeout) instead.
        connection.exec_driver_sql("BEGIN IMMEDIATE")


def check_connection(engine: Engine) -> None:
    """Run ``SELECT 1``; raise :class:`DatabaseUnavailable` with the reason if it fails."""
    try:
        with engine.connect() as connection:
            connection.execute(text("SELECT 1"))
    except DBAPIError as error:
        reason = str(error.orig).strip().splitlines()[0] if error.orig else str(error)
        raise DatabaseUnavailable(redacted(engine.url), reason) from error
    except SQLAlchemyError as error:
        raise DatabaseUnavailable(redacted(engine.url), str(error)) from error


def session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions bound to ``engine``; objects stay readable after commit."""
    return sessionmaker(bind=engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session inside ``session.begin()``: committed on success, rolled back on error."""
    with factory() as session, session.begin():
        yield session
