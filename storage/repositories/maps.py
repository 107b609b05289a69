"""Maps: one row per map file, identified by name and by content digest."""

from __future__ import annotations

import hashlib

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from storage.errors import MapConflict
from storage.models import MapRow


def map_digest(map_json: str) -> str:
    """Hex SHA-256 of the map's JSON text encoded as UTF-8."""
    return hashlib.sha256(map_json.encode("utf-8")).hexdigest()


def get_or_create_map(*, session: Session, name: str, map_json: str) -> MapRow:
    """The map row named ``name`` holding exactly ``map_json``, created if new.

    Raises :class:`MapConflict` if ``name`` is stored with other content, or the
    same content is stored under another name (examples point at one map row).
    """
    digest = map_digest(map_json)
    existing = _find_map(session, name, digest)
    if existing is not None:
        return existing
    row = MapRow(name=name, sha256=digest, map_json=map_json)
    try:
        with session.begin_nested():  # a concurrent writer may have inserted it meanwhile
            session.add(row)
    except IntegrityError:
        existing = _find_map(session, name, digest)
        if existing is None:
            raise
        return existing
    return row


def _find_map(session: Session, name: str, digest: str) -> MapRow | None:
    by_name = session.scalars(select(MapRow).where(MapRow.name == name)).one_or_none()
    if by_name is not None:
        if by_name.sha256 != digest:
            raise MapConflict(
                f"map {name!r} is already stored with different content "
                f"(stored sha256 {by_name.sha256[:12]}..., new {digest[:12]}...)"
            )
        return by_name
    by_digest = session.scalars(select(MapRow).where(MapRow.sha256 == digest)).one_or_none()
    if by_digest is not None:
        raise MapConflict(f"this map file is already stored as {by_digest.name!r}, not {name!r}")
    return None
