"""Timing helpers shared by the benchmarks."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterable
from typing import Any


def median_us(fn: Callable[[Any], object], items: Iterable[Any], repeats: int) -> float:
    """Median wall time of ``fn(item)`` in microseconds over ``repeats`` passes of ``items``."""
    items = list(items)
    times = []
    for _ in range(repeats):
        for item in items:
            start = time.perf_counter()
            fn(item)
            times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6
