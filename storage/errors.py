"""Errors raised by the repositories (the server maps them to 404, 409 and 422)."""

from __future__ import annotations


class NotFound(LookupError):
    """No row of ``table`` has id ``row_id``."""

    def __init__(self, table: str, row_id: int) -> None:
        self.table = table
        self.row_id = row_id
        super().__init__(f"{table} has no row with id {row_id}")


class InvalidLabel(ValueError):
    """A label names an unknown direction or feature, or misses a direction."""


class MapConflict(ValueError):
    """A map name or file digest is already stored with different content or name."""
