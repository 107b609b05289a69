"""Hamming distances of binary descriptors by one float32 matrix product, and the mutual
nearest neighbours read off it.

A left operand ``C [-2 x, 1, |x|, i / C]`` and a right operand ``[y, |y|, 1, 1]`` multiply to
``C * Hamming(x, y) + i`` (``C`` = :data:`ROW_CODE`): small integers, exact in float32, that
carry both the distance and the left row. :func:`mutual_nearest` gives the same pairs as
OpenCV's ``BFMatcher(NORM_HAMMING, crossCheck=True)``, ties included.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["MAX_HAMMING", "ROW_CODE", "hamming_left", "hamming_right", "mutual_nearest", "scratch"]

MAX_HAMMING = 64
"""Matches with more differing descriptor bits than this (of 256) are dropped."""

ROW_CODE = 1024
"""Factor of the Hamming distance in the matching product, above the row index it carries
(ORB keeps at most 1000 features; the codes stay below 2**20, exact in float32)."""


_SCRATCH = threading.local()


def scratch(rows: int, cols: int) -> np.ndarray:
    """A (rows, cols) float32 work array reused by the calls in this thread (a fresh one of
    ~600 kB costs some 40 page faults per match). Valid until the next call."""
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf.size < rows * cols:
        buf = _SCRATCH.buf = np.empty(max(rows * cols, 1 << 18), np.float32)
    return buf[: rows * cols].reshape(rows, cols)


def hamming_left(bits: np.ndarray, popcount: np.ndarray) -> np.ndarray:
    """(F, 259) float32 ``C [-2 bits, 1, popcount, row / C]`` (C = :data:`ROW_CODE`) of
    (F, 256) descriptor bits and their (F,) popcounts: ``hamming_left(a) @ hamming_right(b)``
    is ``C`` times the Hamming distance of ``a``'s feature ``i`` and ``b``'s ``j``, plus
    ``i``."""
    n = len(bits)
    if n > ROW_CODE:
        raise ValueError(f"at most {ROW_CODE} features can be matched, got {n}")
    left = np.empty((n, bits.shape[1] + 3), np.float32)
    left[:, :-3] = bits
    left[:, :-3] *= -2.0 * ROW_CODE
    left[:, -3] = ROW_CODE
    left[:, -2] = popcount * ROW_CODE
    left[:, -1] = np.arange(n)
    return left


def hamming_right(bits: np.ndarray) -> np.ndarray:
    """(259, F) float32: ``[bits, popcount, 1, 1]`` of (F, 256) descriptor bits (0 or 1),
    transposed (a contiguous right operand multiplies a little faster).

    With ``left = C [-2 x, 1, |x|, i / C]`` (:func:`hamming_left`),
    ``left . right = C (|x| + |y| - 2 x.y) + i``: the Hamming distance times C plus the
    left feature's index, small integers, exact in float32.
    """
    out = np.empty((bits.shape[1] + 3, len(bits)), np.float32)
    out[:-3] = bits.T
    out[-3] = bits.sum(axis=1)
    out[-2:] = 1.0
    return out


def mutual_nearest(coded: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mutual nearest neighbours within :data:`MAX_HAMMING` (first index on ties, as
    OpenCV's cross-check) from a (A, B) matrix of ``ROW_CODE * distance + row``.

    The row term is constant along a row, so a row's argmin is the distance's; a column's
    minimum holds both its least distance and the first row that has it.

    Returns:
        (row indices ascending, their column indices), int64.
    """
    ab = np.argmin(coded, axis=1)
    first_row = coded.min(axis=0).astype(np.int64) % ROW_CODE  # (B,) nearest row per column
    ia = np.arange(len(ab))
    distance = coded[ia, ab].astype(np.int64) // ROW_CODE
    keep = (first_row[ab] == ia) & (distance <= MAX_HAMMING)
    return ia[keep], ab[keep].astype(np.int64)
