"""Where the taught robot fails: the start poses from which the greedy policy does not reach
the destination, counted by the place they lie in and drawn on the map (``failures.png``).

The success rate says how many capture poses fail, not which. On the built-in map they
cluster by the room the robot starts in: on capture draw 1, with the planner's values, no
robot starting in room A reaches room B (99 of its 100 poses fail). :func:`failing_starts`
counts them per place; :func:`plot_failures` shows them beside the planner's
(``docs/results/teach/report.md``, notes of session 17).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.views.capture import CaptureSet
from core.world.model import World

__all__ = ["ELSEWHERE", "failing_starts", "plot_failures"]

ELSEWHERE = "elsewhere"
"""The place of a capture pose that lies in no named room or corridor."""


def _failed_share(reached: Sequence[np.ndarray]) -> np.ndarray:
    """(N,) float64 the share of the runs that failed from each start pose."""
    return np.mean([~np.asarray(r, dtype=bool) for r in reached], axis=0)


def failing_starts(capture: CaptureSet, reached: Sequence[np.ndarray]) -> dict[str, float]:
    """Per place, the mean number of start poses there from which the runs failed.

    Args:
        capture: the capture grid (its ``rooms`` name each pose's place).
        reached: one (N,) bool per run, the poses from which it reached the destination
            (:func:`core.views.training.greedy_reached`).

    Returns:
        place -> mean failing starts over the runs, for the places with any, most first.
    """
    if not reached:
        return {}
    failed = _failed_share(reached)
    totals: dict[str, float] = {}
    for s in np.flatnonzero(failed):
        place = capture.rooms[int(s)] or ELSEWHERE
        totals[place] = totals.get(place, 0.0) + float(failed[s])
    return {k: round(v, 2) for k, v in sorted(totals.items(), key=lambda kv: (-kv[1], kv[0]))}


def plot_failures(
    path: Path,
    world: World,
    capture: CaptureSet,
    views: np.ndarray,
    destinations: dict[str, np.ndarray],
    learned: dict[str, Sequence[np.ndarray]],
    planner: dict[str, np.ndarray],
    policy: str,
) -> None:
    """One row per task: the fraction of ``policy``'s runs failing from each start pose
    (left) and the planner's failures (right), on the map with the stored views.

    Args:
        destinations: task -> (N,) bool poses inside the destination.
        learned: task -> the runs' (N,) bool reached poses.
        planner: task -> (N,) bool the poses from which the planner's values reach it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xy = capture.poses[:, :2]
    tasks = list(destinations)
    fig, axes = plt.subplots(len(tasks), 2, figsize=(12, 3.6 * len(tasks)), squeeze=False)
    for row, task in enumerate(tasks):
        panels = (
            (f"{task}: {policy}, runs failing from each start", learned[task]),
            (f"{task}: the planner's values", [planner[task]]),
        )
        for col, (title, reached) in enumerate(panels):
            ax = axes[row, col]
            for a, b in zip(world.segments.a, world.segments.b, strict=True):
                ax.plot([a[0], b[0]], [a[1], b[1]], "k-", lw=0.8)
            failed = _failed_share(reached)
            dest = destinations[task]
            ax.scatter(*xy[dest].T, s=10, color="tab:green", label="destination")
            ok = ~dest & (failed == 0)
            ax.scatter(*xy[ok].T, s=10, color="0.8", label="reaches it")
            bad = ~dest & (failed > 0)
            ax.scatter(*xy[bad].T, s=14, c=failed[bad], cmap="Reds", vmin=0, vmax=1,
                       label="fails (darker: more runs)")  # fmt: skip
            ax.scatter(*xy[views].T, s=30, marker="s", facecolors="none", edgecolors="k",
                       linewidths=0.7, label="stored view")  # fmt: skip
            share = float((failed * ~dest).sum() / len(dest))
            ax.set_title(f"{title} ({share:.0%} of the poses fail)", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
