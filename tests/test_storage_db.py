"""Engines, connection checks, transactions and timestamps."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import platformdirs
import pytest
from sqlalchemy import Engine, text

from storage.db import (
    DatabaseUnavailable,
    check_connection,
    default_database_url,
    make_engine,
    session_factory,
    transaction,
)
from storage.models import MapRow
from storage.repositories import get_or_create_map


def test_default_url_is_sqlite_in_the_user_data_dir() -> None:
    expected = Path(platformdirs.user_data_dir("pavlov")) / "pavlov.sqlite"
    assert default_database_url() == f"sqlite:///{expected}"


def test_unreachable_postgres_raises_database_unavailable() -> None:
    engine = make_engine("postgresql+psycopg://postgres:secret@127.0.0.1:1/none")
    with pytest.raises(DatabaseUnavailable) as raised:
        check_connection(engine)
    message = str(raised.value)
    assert message.startswith("database postgresql+psycopg://postgres:***@127.0.0.1:1/none")
    assert "secret" not in message
    assert raised.value.url == "postgresql+psycopg://postgres:***@127.0.0.1:1/none"
    assert raised.value.reason
    assert "\n" not in raised.value.reason


def test_unopenable_sqlite_raises_database_unavailable(tmp_path: Path) -> None:
    (tmp_path / "a_directory.sqlite").mkdir()
    engine = make_engine(f"sqlite:///{tmp_path / 'a_directory.sqlite'}")
    with pytest.raises(DatabaseUnavailable, match="unable to open database file"):
        check_connection(engine)


def test_sqlite_uses_wal_and_foreign_keys(tmp_path: Path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'nested' / 'pavlov.sqlite'}")
    with engine.connect() as connection:
        assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert connection.execute(text("PRAGMA foreign_keys")).scalar() == 1
    engine.dispose()


def test_transaction_commits_on_success_and_rolls_back_on_error(engine: Engine) -> None:
    factory = session_factory(engine)
    with transaction(factory) as session:
        get_or_create_map(session=session, name="kept", map_json="{}")
    with pytest.raises(RuntimeError), transaction(factory) as session:
        get_or_create_map(session=session, name="lost", map_json="[]")
        raise RuntimeError("abort")
    with transaction(factory) as session:
        names = session.scalars(text("SELECT name FROM maps ORDER BY name")).all()
    assert names == ["kept"]


def test_timestamps_come_back_timezone_aware_in_utc(engine: Engine) -> None:
    factory = session_factory(engine)
    before = datetime.now(UTC)
    with transaction(factory) as session:
        map_id = get_or_create_map(session=session, name="office", map_json="{}").id
    with transaction(factory) as session:
        created_at = session.get_one(MapRow, map_id).created_at
    assert created_at.tzinfo is not None
    assert created_at.utcoffset() == timedelta(0)
    assert before - timedelta(seconds=5) <= created_at <= datetime.now(UTC)


def test_naive_timestamps_are_refused(engine: Engine) -> None:
    factory = session_factory(engine)
    with pytest.raises(Exception, match="naive datetime"), transaction(factory) as session:
        row = get_or_create_map(session=session, name="office", map_json="{}")
        row.created_at = datetime(2024, 1, 1)  # deliberately naive
        session.flush()


def test_offset_timestamps_are_stored_as_utc(engine: Engine) -> None:
    factory = session_factory(engine)
    paris = timezone(timedelta(hours=1))
    with transaction(factory) as session:
        row = get_or_create_map(session=session, name="office", map_json="{}")
        row.created_at = datetime(2024, 1, 1, 13, 0, tzinfo=paris)
        map_id = row.id
    with transaction(factory) as session:
        created_at = session.get_one(MapRow, map_id).created_at
    assert created_at == datetime(2024, 1, 1, 12, 0, tzinfo=UTC)
    assert created_at.tzinfo == UTC
