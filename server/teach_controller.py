"""The teaching controller: drives the live robot for one task by epsilon-rejection.

At every decision it takes the live panorama, finds the feasible stored views
(:func:`feasible_views`), chooses a target among them by epsilon-rejection with the task's
values, turns towards the target's estimated direction and moves a fixed step (by
odometry), sliding along a wall or door frame it bumps into (:mod:`core.views.homing`). A
new target is chosen only at the border of an area, as in the paper and in
:mod:`core.views.training`: while the feasible set stays the same and the target is still
ahead, the robot keeps homing on it with a fresh direction. With ``memory`` (the default of
:class:`server.teaching.TeachConfig`) a target it abandons for another is left out of the
candidates for :data:`~core.views.memory.ABANDON_STEPS` decisions while others remain, as in
the emulation (:mod:`core.views.memory`). Unlike the emulation, the live target stays
feasible while it passes with fewer inliers (``track_min_inliers``): live, a view's inlier
count flickers around the threshold with the robot's heading. While nothing is feasible it
wanders and looks again every few steps.

**The scan runs beside the simulation.** Verifying all 43 stored views takes about 120 ms,
more than one step at 10 Hz, so :meth:`TeachController.act` renders the panorama on the
simulation thread and hands the scan to one worker thread; the robot keeps its last command
(or stands, before its first target) and the result is applied exactly
:func:`lag_steps` steps later (``scan_lag_s`` of :class:`server.teaching.TeachConfig`,
0.2 s: 2 steps at 10 Hz, 10 at 50 Hz), waiting for it there if it is late. So the
simulation does not stall, and a run is the same however fast the machine is.
:meth:`TeachController.decide` does both at once (tests and the API's scan).

Reads only the live panorama, the odometry, the bumpers and the task's values.
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from core.views.homing import Homing
from core.views.memory import TripMemory, prefer_others
from core.views.posediff import PanoramaFeatures, PoseDiff, extract_features, pose_difference
from core.views.scan import StoredViewIndex, scan
from core.views.td import epsilon_rejection
from server.live import LiveSession

if TYPE_CHECKING:
    from server.teaching import TaskInfo, TeachingService

__all__ = ["EXTRAS_KEY", "TeachController", "feasible_views", "lag_steps"]

EXTRAS_KEY = "teach"
"""``LiveState.extras["teach"]``: ``{"task", "feasible", "target", "decisions", "epsilon"}``
(stored-view ids; ``target`` None while nothing is feasible)."""

_SCANS: ThreadPoolExecutor | None = None
_SCANS_LOCK = threading.Lock()


def _scans() -> ThreadPoolExecutor:
    """The one worker thread that runs the scans (created on first use)."""
    global _SCANS  # one worker for the process: scans never run two at a time
    with _SCANS_LOCK:
        if _SCANS is None:
            _SCANS = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pavlov-scan")
        return _SCANS


def feasible_views(
    features: PanoramaFeatures, index: StoredViewIndex, top_k: int | None
) -> dict[int, PoseDiff]:
    """:func:`core.views.scan.scan` verifying the ``top_k`` best-ranked stored views, or all
    of them when ``top_k`` is None."""
    return scan(features, index, top_k=len(index) if top_k is None else top_k)


def lag_steps(lag_s: float, rate_hz: float) -> int:
    """Steps between a scan's panorama and its decision: ``lag_s`` seconds of simulated time
    at ``rate_hz`` steps per second, at least one (0 when ``lag_s`` is 0: the scan is
    applied in the step that took the panorama)."""
    if lag_s <= 0.0:
        return 0
    return max(1, math.ceil(lag_s * rate_hz - 1e-9))


@dataclass
class _PendingScan:
    """A scan under way: its result, the odometry when the panorama was taken, and the
    steps since."""

    found: Future
    odometry: np.ndarray
    lag: int
    steps: int = 0


class TeachController:
    """Drives the live robot for one task by the epsilon-rejection policy (sim thread only)."""

    def __init__(
        self,
        service: TeachingService,
        task: TaskInfo,
        rng: np.random.Generator,
        epsilon: float | None = None,
    ):
        self.service = service
        self.task = task
        self.config = service.config
        self.epsilon_start = self.config.epsilon if epsilon is None else float(epsilon)
        self.views = service.views()
        self.rng = rng
        self.decisions = 0
        self.target: int | None = None  # position of the target view
        self._lock = threading.Lock()  # fields() is read from signalling threads
        self._feasible = np.empty(0, dtype=np.int64)  # active fields of the latest scan
        self._acted_from: np.ndarray | None = None  # ... of the latest decision with a target
        self._acted_to: np.ndarray | None = None  # ... of the decision after that one
        self._scans = 0
        self._bearing_goal = 0.0  # odometric heading of the target, rad
        self._origin = np.zeros(2)  # odometric position at the decision, m
        self._steps = 0
        self._due = True
        self._pending: _PendingScan | None = None
        self.memory = TripMemory(1, len(self.views.ids)) if self.config.memory else None
        self.homing = Homing(self.config.homing)

    @property
    def epsilon(self) -> float:
        """The rejection probability now: :attr:`epsilon_start` (the config's, or the one
        given at the start), times ``decay`` every ``epoch_decisions`` decisions."""
        epochs = self.decisions // self.config.epoch_decisions
        return self.epsilon_start * self.config.decay**epochs

    def fields(self) -> tuple[np.ndarray, np.ndarray, bool] | None:
        """``(s, s', terminal)`` of the move a signal judges (see :mod:`server.teaching`),
        or None before the first scan."""
        with self._lock:
            if self._scans == 0:
                return None
            if self._acted_from is None:
                return self._feasible.copy(), np.empty(0, dtype=np.int64), True
            after = self._acted_from if self._acted_to is None else self._acted_to
            return self._acted_from.copy(), after.copy(), False

    def act(self, session: LiveSession, obs: dict[str, np.ndarray]) -> tuple[float, float]:
        """One step: start a scan when a decision is due, apply it :func:`lag_steps` later,
        and meanwhile turn towards the target and move."""
        odom = np.asarray(obs["odometry"], dtype=np.float64)
        bumped = bool(np.any(obs["bumpers"]))
        self._steps += 1
        if self._pending is not None:
            self._pending.steps += 1
            if self._pending.steps >= self._pending.lag:
                pending, self._pending = self._pending, None
                self._apply(session, pending.found.result(), pending.odometry)
        elif self._decision_due(odom, bumped):
            pending = self._start_scan(session, odom)
            if pending.lag == 0:
                self._pending = None
                self._apply(session, pending.found.result(), pending.odometry)
        if self.target is None:
            if self._scans == 0:
                return (0.0, 0.0)  # the first scan is under way
            return session.wanderer.act(obs)  # explore until some view is feasible
        if bumped:
            self._due = True  # look again; meanwhile slide along what it bumped into
        return self.homing.act(float(odom[2]), self._bearing_goal, obs["bumpers"])

    def decide(self, session: LiveSession, odom: np.ndarray) -> None:
        """Scan the live panorama now, choose a target, publish ``extras["teach"]``."""
        self._pending = None
        found = self._scan(extract_features(session.sim.render_panorama()), self.target)
        self._apply(session, found, odom)
        self._due = False

    def _decision_due(self, odom: np.ndarray, bumped: bool) -> bool:
        cfg = self.config
        if self._due:
            return True
        if self.target is None:
            return self._steps >= cfg.rescan_steps
        moved = float(np.hypot(*(odom[:2] - self._origin)))
        return bumped or moved >= cfg.step_m or self._steps >= cfg.max_decision_steps

    def _scan(self, features: PanoramaFeatures, target: int | None) -> dict[int, PoseDiff]:
        """The feasible views, and the ``target`` too while it passes the feasibility test
        with ``track_min_inliers`` inliers (hysteresis: the inlier count of a view a few
        metres off sits near :data:`~core.views.posediff.MIN_INLIERS` and flickers with the
        heading, and a target that drops out for one scan sent the robot back the way it
        came)."""
        found = feasible_views(features, self.views.index, self.config.top_k)
        track = self.config.track_min_inliers
        if target is not None and target not in found and track > 0:
            d = pose_difference(self.views.index.features[target], features, min_inliers=track)
            if d.feasible:
                found[target] = d
        return found

    def _start_scan(self, session: LiveSession, odom: np.ndarray) -> _PendingScan:
        panorama = session.sim.render_panorama()  # the sim's state: on this thread
        target = self.target
        found = _scans().submit(lambda: self._scan(extract_features(panorama), target))
        lag = lag_steps(self.config.scan_lag_s, session.rate_hz)
        self._pending = _PendingScan(found, odom.copy(), lag)
        self._due = False
        return self._pending

    def _apply(self, session: LiveSession, found: dict[int, PoseDiff], odom: np.ndarray) -> None:
        """Choose a target from a scan taken at odometry ``odom``; publish the decision."""
        feasible = np.array(sorted(found), dtype=np.int64)
        # Views the robot stands at have no direction: they are active, never a target.
        heading = np.array([k for k in feasible if math.isfinite(found[int(k)].direction)],
                           dtype=np.int64)  # fmt: skip
        epsilon = self.epsilon
        target = None
        kept = (
            self.target is not None
            and self.target in heading.tolist()
            and np.array_equal(feasible, self._feasible)
        )
        if kept:  # no area border crossed: the decision stands (as in the emulation)
            target = self.target
        elif len(heading):
            values = self.service.values_of(self.task.id)
            candidates = heading
            if self.memory is not None:
                mask = np.zeros((1, len(self.views.ids)), dtype=bool)
                mask[0, heading] = True
                candidates = np.flatnonzero(prefer_others(mask, self.memory.avoid())[0])
            target = epsilon_rejection(values, candidates, epsilon, self.rng)
        if target is not None:
            self._bearing_goal = float(odom[2]) + found[target].direction
            if self.memory is not None:
                old = -1 if self.target is None else self.target
                self.memory.decide(np.array([old]), np.array([target]))
        if self.memory is not None:
            self.memory.step()
        with self._lock:
            if self._acted_from is not None and self._acted_to is None:
                self._acted_to = feasible  # the move towards the last target is over
            if target is not None:
                self._acted_from, self._acted_to = feasible, None
            self._feasible = feasible
            self._scans += 1
        self.target = target
        self._origin = odom[:2].copy()
        self._steps = 0
        self.decisions += 1
        ids = self.views.ids
        session.extras[EXTRAS_KEY] = {
            "task": self.task.name,
            "feasible": tuple(int(ids[k]) for k in feasible),
            "target": None if target is None else int(ids[target]),
            "decisions": self.decisions,
            "epsilon": epsilon,
        }
