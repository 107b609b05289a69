"""Helpers for the tests that drive the viser scene without a browser."""

from __future__ import annotations


def press(handle) -> None:
    """Click a button: assigning True runs its callbacks now (on this thread)."""
    handle.value = True
