"""The controller's memory of one trip: the targets it has just abandoned.

The paper's controller homes in on its target view and chooses again at the borders of the
areas X_i; it remembers nothing else. Where the areas have holes and false parts -- as areas
from images do -- that controller goes back and forth between two poses: at pose ``a`` the
best feasible view leads to pose ``b``, where it is not feasible (a hole) or another view is
better, which leads back to ``a``, where the first view is best again.

:class:`TripMemory` breaks such cycles with what a robot knows without a map: a target it
*abandoned* (it chose another while this one was its target) is not chosen again for
:data:`ABANDON_STEPS` steps, while other candidates remain. So the robot goes on with its
second choice for a while instead of turning back.

Any memory that breaks cycles makes the controller try its second choice, which is a little
search: on a line of three views it even reaches a goal that the values point away from
(``tests/test_views_memory.py``). On the built-in map that search is small. Over 18 sets of
areas (9 layouts of stored views, estimators 4 and 5) and the three tasks, untrained values
(+-1e-7) reach the destination from 0.027 more of the poses with memory than without (at most
0.16), while the planner's values reach it from 0.09 more of the poses their bound allows.
On the ideal areas of ``pavlov experiment teach --areas oracle`` the search is larger:
untrained values reach 0.52 / 0.48 / 0.48 of the poses with memory, 0.31 / 0.11 / 0.36
without. The teaching experiment
therefore reports the untrained values' success under the same controller. Remembering the
views *reached* in a trip as well (never choosing them again) helped the planner slightly
more but searches more, so it is not done.

Memory only takes views out of the candidates while others remain (a robot whose every
candidate is remembered chooses among all of them), so it never makes a pose a dead end
that was not one: the bound of :func:`core.views.training.reachable` holds with and without
it. Everything is per robot, so a batch of robots (the greedy success rate's) moves at once.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ABANDON_STEPS", "TripMemory", "prefer_others"]

ABANDON_STEPS = 10
"""Steps after abandoning a target during which it is not chosen again (it is left out of
the next ``ABANDON_STEPS - 1`` decisions)."""


class TripMemory:
    """What B robots remember of their trips over V stored views.

    Attributes:
        cooldown: (B, V) int64, steps left before an abandoned target may be chosen again.
        abandon_steps: the cooldown an abandoned target starts with.
    """

    def __init__(self, n_robots: int, n_views: int, abandon_steps: int = ABANDON_STEPS) -> None:
        if abandon_steps < 0:
            raise ValueError(f"abandon_steps must be >= 0, got {abandon_steps}")
        self.cooldown = np.zeros((n_robots, n_views), dtype=np.int64)
        self.abandon_steps = abandon_steps

    def reset(self) -> None:
        """Forget everything (a new trip starts)."""
        self.cooldown[:] = 0

    def avoid(self) -> np.ndarray:
        """(B, V) bool: the views each robot should not choose now."""
        return self.cooldown > 0

    def decide(self, old: np.ndarray, new: np.ndarray) -> None:
        """Note the robots' targets before and after a decision: (B,) int view indices, -1
        for none. A robot that drops a target for another abandons it."""
        old, new = np.asarray(old), np.asarray(new)
        dropped = (old >= 0) & (new != old)
        self.cooldown[np.flatnonzero(dropped), old[dropped]] = self.abandon_steps

    def step(self) -> None:
        """One step has passed."""
        np.maximum(self.cooldown - 1, 0, out=self.cooldown)


def prefer_others(candidates: np.ndarray, drop: np.ndarray) -> np.ndarray:
    """(B, V) bool: each robot's ``candidates`` less its ``drop`` views, unless that leaves it
    none (then all its candidates). The rule by which
    :func:`core.views.training.target_candidates` and the live controller
    (:mod:`server.teach_controller`) leave out the views :meth:`TripMemory.avoid` names
    (the views stood at they leave out always).

    Args:
        candidates, drop: (B, V) bool.
    """
    kept = candidates & ~drop
    return np.where(kept.any(axis=1)[:, None], kept, candidates)
