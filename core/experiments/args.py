"""Command-line value types shared by the experiments and the ``pavlov`` command.

Each turns the text of one option into its value or raises
:class:`argparse.ArgumentTypeError`, which argparse reports as one ``error: argument ...``
line with exit status 2 instead of a traceback later on.
"""

from __future__ import annotations

import argparse

__all__ = ["MAX_SEED", "fraction", "positive_fraction", "positive_int", "seed", "whole_number"]

MAX_SEED = 2**31 - 1
"""The largest seed: seeds are stored in the app's 32-bit integer columns (the API's own
limit, ``server.schemas.MAX_SEED``, is the same; ``tests/test_cli.py`` holds them equal,
since only the CLI may import the experiments)."""


def whole_number(text: str) -> int:
    """An int, or the error argparse reports for text that is not one."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None


def seed(text: str) -> int:
    """A seed: a whole number from 0 to :data:`MAX_SEED`."""
    value = whole_number(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be from 0 to {MAX_SEED}, got {value}")
    return value


def positive_int(text: str) -> int:
    """A count of at least one (steps, worker processes)."""
    value = whole_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if value != value:  # NaN compares unequal to itself
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}")
    return value


def fraction(text: str) -> float:
    """A number from 0 to 1 (a discount, a probability)."""
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be from 0 to 1, got {text}")
    return value


def positive_fraction(text: str) -> float:
    """A number above 0 and at most 1 (a learning rate, a decay factor)."""
    value = _number(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be above 0 and at most 1, got {text}")
    return value
