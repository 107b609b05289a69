"""Shared test setup.

Tests run beside other busy processes on a 2-core machine: torch gets one thread.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

try:
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover - torch is a hard dependency, this only eases collection
    pass


# --- storage fixtures: a fresh, migrated database on SQLite and on PostgreSQL -------------
# PostgreSQL runs when PAVLOV_TEST_PG_URL names a server (any database on it; the user must
# be allowed to CREATE DATABASE). Unset, those cases skip, or fail when CI == "true".

import uuid  # noqa: E402
from collections.abc import Iterator  # noqa: E402

import pytest  # noqa: E402
from sqlalchemy import Engine  # noqa: E402
from sqlalchemy.engine import make_url  # noqa: E402
from sqlalchemy.orm import Session  # noqa: E402

PG_URL_ENV = "PAVLOV_TEST_PG_URL"


def _pg_server_url() -> str:
    """The PostgreSQL server URL from the environment; skip (or fail on CI) without it."""
    url = os.environ.get(PG_URL_ENV)
    if not url:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but {PG_URL_ENV} is not set", pytrace=False)
        pytest.skip(f"{PG_URL_ENV} is not set")
    return url


@pytest.fixture(scope="session")
def pg_database_url() -> Iterator[str]:
    """URL of a PostgreSQL database created for this test session and dropped after it."""
    from storage.db import DatabaseUnavailable, check_connection, make_engine

    server_url = make_url(_pg_server_url())
    server_text = server_url.render_as_string(hide_password=False)
    admin = make_engine(server_text, isolation_level="AUTOCOMMIT")
    try:
        check_connection(admin)
    except DatabaseUnavailable as error:
        pytest.fail(f"{PG_URL_ENV} is set but the server does not answer: {error}", pytrace=False)
    name = f"pavlov_test_{uuid.uuid4().hex[:12]}"
    with admin.connect() as connection:
        connection.exec_driver_sql(f'CREATE DATABASE "{name}"')
    try:
        yield server_url.set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as connection:
            connection.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.dispose()


def _empty_pg_database(url: str) -> None:
    """Drop everything in the public schema so each test starts from an empty database."""
    from storage.db import make_engine

    engine = make_engine(url)
    try:
        with engine.begin() as connection:
            connection.exec_driver_sql("DROP SCHEMA IF EXISTS public CASCADE")
            connection.exec_driver_sql("CREATE SCHEMA public")
    finally:
        engine.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> str:
    """URL of an empty database: a new SQLite file, or the session's emptied PostgreSQL one."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path_factory.mktemp('db') / 'pavlov.sqlite'}"
    url: str = request.getfixturevalue("pg_database_url")
    _empty_pg_database(url)
    return url


@pytest.fixture
def engine(db_url: str) -> Iterator[Engine]:
    """An engine on a fresh database migrated to the newest revision."""
    from storage.db import make_engine
    from storage.migrate import upgrade

    db_engine = make_engine(db_url)
    upgrade(db_engine)
    try:
        yield db_engine
    finally:
        db_engine.dispose()


@pytest.fixture
def db_session(engine: Engine) -> Iterator[Session]:
    """A session inside an outer transaction that is rolled back after the test.

    ``session.commit()`` in code under test only releases a savepoint.
    """
    with engine.connect() as connection:
        outer = connection.begin()
        session = Session(
            bind=connection, join_transaction_mode="create_savepoint", expire_on_commit=False
        )
        try:
            yield session
        finally:
            session.close()
            outer.rollback()
