"""Where the taught robot fails (:mod:`core.experiments.teach_failures`): the failing start
poses counted by place, by hand."""

from __future__ import annotations

import numpy as np

from core.experiments.teach_failures import ELSEWHERE, failing_starts
from core.views.capture import CaptureSet


def _capture(rooms: tuple[str, ...]) -> CaptureSet:
    n = len(rooms)
    poses = np.column_stack([np.arange(n, dtype=np.float64), np.zeros(n), np.zeros(n)])
    return CaptureSet(poses, np.zeros((n, 1, 1), np.uint8), np.full((n, 1), -1), rooms)


def test_failing_starts_are_counted_by_place_and_averaged_over_the_runs() -> None:
    capture = _capture(("A", "A", "South corridor", "", "B"))
    runs = [
        np.array([True, False, False, False, True]),
        np.array([False, False, True, False, True]),
    ]
    got = failing_starts(capture, runs)
    # failed in 1 of 2, 2 of 2, 1 of 2, 2 of 2 and 0 of 2 runs
    assert got == {"A": 1.5, ELSEWHERE: 1.0, "South corridor": 0.5}
    assert list(got) == ["A", ELSEWHERE, "South corridor"]  # most first
    assert sum(got.values()) == sum((~r).sum() for r in runs) / len(runs)


def test_no_failures_and_no_runs_give_nothing() -> None:
    capture = _capture(("A", "B"))
    assert failing_starts(capture, [np.array([True, True])]) == {}
    assert failing_starts(capture, []) == {}
