"""Teaching a task in emulation: the robot moves on the capture grid, the teacher judges.

As in the paper's experiment the robot's motion is constrained to the capture grid: the
controller turns towards the chosen target view and moves one step, which the emulator turns
into a move to a neighbouring grid pose (``move="paper"``: the neighbour nearest the target
view's position, as in the paper; ``move="estimated"``: the neighbour best aligned with the
*estimated* direction of the target, i.e. the controller driven by D alone). The learner
sees only the feasible views of each pose (from the pose-difference cache) and the teacher's
signals; poses are read by the emulator and the teacher only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core.views.capture import CaptureSet
from core.views.posediff import PoseDiff
from core.views.td import TDParams, epsilon_greedy, epsilon_rejection, td_update
from core.views.teacher import EmulatedTeacher
from core.views.values import init_values

__all__ = [
    "TaskRun",
    "ViewWorld",
    "build_view_world",
    "destination_mask",
    "greedy_success",
    "train_task",
]

POLICIES: dict[str, Callable[..., int]] = {
    "rejection": epsilon_rejection,
    "greedy": epsilon_greedy,
}


@dataclass(frozen=True)
class ViewWorld:
    """The emulated navigation problem over a capture set and its stored views.

    Attributes:
        capture: the capture grid (poses hidden from the learner).
        views: (V,) capture indices of the stored views.
        feasible: per capture pose, the (n,) int64 feasible view indices (into ``views``).
        feasible_mask: (N, V) bool, the same as a matrix.
        move: (N, V) int64 the grid pose reached in one step from pose s towards view v.
    """

    capture: CaptureSet
    views: np.ndarray
    feasible: tuple[np.ndarray, ...]
    feasible_mask: np.ndarray
    move: np.ndarray


def build_view_world(
    capture: CaptureSet,
    views: np.ndarray,
    estimate: Callable[[int, int], PoseDiff],
    *,
    move: str = "paper",
) -> ViewWorld:
    """Feasible sets and the move table from the cached estimates.

    Args:
        capture: the capture grid.
        views: (V,) capture indices of the stored views.
        estimate: ``estimate(capture index, view index)`` -> cached :class:`PoseDiff`.
        move: ``"paper"`` or ``"estimated"`` (see the module docstring).
    """
    n, n_views = len(capture), len(views)
    xy, theta = capture.poses[:, :2], capture.poses[:, 2]
    mask = np.zeros((n, n_views), dtype=bool)
    direction = np.full((n, n_views), np.nan)
    for s in range(n):
        for v in range(n_views):
            d = estimate(s, v)
            mask[s, v] = d.feasible
            direction[s, v] = d.direction
    nb = capture.neighbors
    table = np.empty((n, n_views), dtype=np.int64)
    for s in range(n):
        cand = nb[s][nb[s] >= 0]
        if len(cand) == 0:
            table[s] = s
            continue
        if move == "paper":
            target = xy[views]  # (V, 2)
            dist = np.linalg.norm(xy[cand][:, None] - target[None], axis=2)  # (C, V)
            table[s] = cand[np.argmin(dist, axis=0)]
        elif move == "estimated":
            world_dir = theta[s] + direction[s]  # (V,)
            step = xy[cand] - xy[s][None]
            step /= np.linalg.norm(step, axis=1, keepdims=True)
            unit = np.stack([np.cos(world_dir), np.sin(world_dir)], axis=1)
            best = cand[np.argmax(step @ unit.T, axis=0)]
            table[s] = np.where(np.isfinite(world_dir), best, s)
        else:
            raise ValueError(f"move must be 'paper' or 'estimated', got {move!r}")
    feasible = tuple(np.flatnonzero(row) for row in mask)
    return ViewWorld(capture, np.asarray(views, dtype=np.int64), feasible, mask, table)


@dataclass
class TaskRun:
    """The outcome of teaching one task.

    Attributes:
        values: (V,) learned values.
        success: success rate of the greedy policy after each epoch, (epochs,).
        signals: teacher signals given (non-zero rewards or punishments).
        steps: steps taken.
    """

    values: np.ndarray
    success: list[float] = field(default_factory=list)
    signals: int = 0
    steps: int = 0

    @property
    def epochs_to_90(self) -> int | None:
        """First epoch (1-based) whose greedy success reaches 0.9, or None."""
        for e, s in enumerate(self.success):
            if s >= 0.9:
                return e + 1
        return None


def _task_arrays(world: ViewWorld, teacher: EmulatedTeacher) -> tuple[np.ndarray, ...]:
    xy = world.capture.poses[:, :2]
    kinds = {r.name: r.kind for r in teacher.world.rooms}
    rooms = world.capture.rooms
    dest = np.array([r == teacher.destination for r in rooms])
    wrong = np.array([(kinds.get(r) == "room") and r != teacher.destination for r in rooms])
    door = np.array([teacher.door_distance(p) for p in xy])
    return dest, wrong, door


def greedy_success(
    world: ViewWorld, values: np.ndarray, dest: np.ndarray, steps: int = 100
) -> float:
    """Fraction of all capture poses from which the greedy policy reaches ``dest`` in ``steps``.

    A pose with no feasible view stays where it is.

    Args:
        values: (V,) one task's values.
        dest: (N,) bool, poses inside the destination room.
    """
    masked = np.where(world.feasible_mask, values[None], -np.inf)
    target = np.argmax(masked, axis=1)
    nxt = world.move[np.arange(len(target)), target]
    nxt = np.where(world.feasible_mask.any(axis=1), nxt, np.arange(len(target)))
    state = np.arange(len(target))
    reached = dest[state].copy()
    for _ in range(steps):
        state = nxt[state]
        reached |= dest[state]
    return float(reached.mean())


def train_task(
    world: ViewWorld,
    teacher: EmulatedTeacher,
    rng: np.random.Generator,
    *,
    policy: str = "rejection",
    params: TDParams | None = None,
) -> TaskRun:
    """Teach one task with the emulated teacher.

    Each epoch starts at a random capture pose outside the destination; on reaching the
    destination (the teacher's +3) the episode ends (V(s') = 0) and the robot is put at a new
    random pose, until the epoch's steps are used. A pose with no feasible view makes the
    robot step to a random neighbour (no update).

    Args:
        world: the emulated problem.
        teacher: the emulated teacher of the task.
        rng: the run's generator (initial values, starts and exploration).
        policy: ``"rejection"`` or ``"greedy"`` (epsilon-greedy).
        params: learning parameters (paper's defaults).
    """
    params = params or TDParams()
    choose = POLICIES[policy]
    dest, wrong, door = _task_arrays(world, teacher)
    values = init_values(1, len(world.views), rng)[0]
    run = TaskRun(values)
    outside = np.flatnonzero(~dest)
    nb = world.capture.neighbors
    for epoch in range(params.epochs):
        alpha, eps = params.at_epoch(epoch)
        s = int(outside[rng.integers(len(outside))])
        for _ in range(params.steps):
            feas = world.feasible[s]
            if len(feas):
                v = choose(values, feas, eps, rng)
                s2 = int(world.move[s, v])
            else:
                cand = nb[s][nb[s] >= 0]
                s2 = int(cand[rng.integers(len(cand))]) if len(cand) else s
            if dest[s2]:
                r = 3.0
            else:
                r = -1.0 * float(wrong[s2]) - 1.0 * float(door[s2] > door[s] + 1e-9)
            run.signals += int(r != 0.0)
            run.steps += 1
            if len(feas):
                td_update(values, feas, r, world.feasible[s2], alpha, params.gamma, bool(dest[s2]))
            s = int(outside[rng.integers(len(outside))]) if dest[s2] else s2
        run.success.append(greedy_success(world, values, dest))
    return run


def destination_mask(world: ViewWorld, teacher: EmulatedTeacher) -> np.ndarray:
    """(N,) bool: capture poses inside the teacher's destination."""
    return _task_arrays(world, teacher)[0]
