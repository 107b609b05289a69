"""Teaching a task in emulation: the robot moves on the capture grid, the teacher judges.

As in the paper's experiment the robot's motion is constrained to the capture grid: the
controller turns towards the chosen target view and moves one step, which the emulator turns
into a move to a neighbouring grid pose (``move="paper"``: the neighbour nearest the target
view's position, as in the paper; ``move="estimated"``: the neighbour best aligned with the
*estimated* direction of the target, i.e. the controller driven by D alone). The controller
homes on a target until the estimate says it is at that view (``at_view``), then picks the
next one among the feasible views it has not reached in this episode
(:func:`controller_targets`). The learner sees only the feasible views of each pose (from
the pose-difference cache) and the teacher's signals; poses are read by the emulator and
the teacher only.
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
        move: (N, V) int64 the grid pose reached in one step from pose s towards view v
            (``s`` itself when no free neighbour lies within 90 degrees of the direction).
        at_view: (N, V) bool, the estimate says the robot is at view v (image only).
    """

    capture: CaptureSet
    views: np.ndarray
    feasible: tuple[np.ndarray, ...]
    feasible_mask: np.ndarray
    move: np.ndarray
    at_view: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.at_view is None:
            object.__setattr__(self, "at_view", np.zeros_like(self.feasible_mask))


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
    at = np.zeros((n, n_views), dtype=bool)
    direction = np.full((n, n_views), np.nan)
    for s in range(n):
        for v in range(n_views):
            d = estimate(s, v)
            mask[s, v] = d.feasible
            at[s, v] = d.feasible and d.at_view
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
            align = step @ np.nan_to_num(unit).T  # (C, V) cosines
            best = cand[np.argmax(align, axis=0)]
            ok = np.isfinite(world_dir) & (align.max(axis=0) > 0.0)
            table[s] = np.where(ok, best, s)
        else:
            raise ValueError(f"move must be 'paper' or 'estimated', got {move!r}")
    feasible = tuple(np.flatnonzero(row) for row in mask)
    return ViewWorld(capture, np.asarray(views, dtype=np.int64), feasible, mask, table, at)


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


EPISODE_MEMORY = True
MAX_HOMING_STEPS = 12
"""Steps the controller homes on one target before giving it up (a view it cannot reach)."""


@dataclass
class Robots:
    """The controller's state for a batch of robots (one per start pose, or one robot).

    Attributes:
        pose: (B,) capture index of each robot (the emulator's; the learner sees only the
            feasible views there).
        target: (B,) current target view, -1 for none.
        age: (B,) steps spent homing on the target.
        reached: (B, V) bool, views reached (or given up) in this episode: not re-picked
            while another feasible view is left.
    """

    pose: np.ndarray
    target: np.ndarray
    age: np.ndarray
    reached: np.ndarray

    @classmethod
    def start(cls, poses: np.ndarray, n_views: int) -> Robots:
        poses = np.asarray(poses, dtype=np.int64)
        b = len(poses)
        return cls(
            poses.copy(),
            np.full(b, -1, np.int64),
            np.zeros(b, np.int64),
            np.zeros((b, n_views), dtype=bool),
        )


def controller_targets(
    world: ViewWorld, robots: Robots, pick: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> np.ndarray:
    """Update the robots' targets (in place) and return them, -1 where none is feasible.

    The controller homes on its target until the estimate says it is *at* that view, the
    view stops being feasible, or MAX_HOMING_STEPS pass; only then is a new target picked
    -- among the feasible views not yet reached in this episode (all feasible views but the
    one it stands at when every one was reached).

    Args:
        pick: ``pick(rows, candidates)``: for the robots ``rows`` (int array) and their
            (len(rows), V) bool candidate masks, the chosen view per row.
    """
    b = len(robots.pose)
    rows = np.arange(b)
    feas = world.feasible_mask[robots.pose]
    at = world.at_view[robots.pose] & feas
    if EPISODE_MEMORY:
        robots.reached |= at
    else:  # remember only the views the robot stands at (and those just given up)
        robots.reached = np.where(at.any(axis=1)[:, None], at, robots.reached)
    tgt = robots.target
    has = tgt >= 0
    t_safe = np.where(has, tgt, 0)
    stuck = has & (world.move[robots.pose, t_safe] == robots.pose)
    gave_up = has & ((robots.age >= MAX_HOMING_STEPS) | stuck)
    robots.reached[rows[gave_up], tgt[gave_up]] = True
    need = ~has | ~feas[rows, t_safe] | robots.reached[rows, t_safe]
    if need.any():
        cand = feas[need] & ~robots.reached[need]
        empty = ~cand.any(axis=1)
        if empty.any():  # everything reached: start afresh from here
            idx = np.flatnonzero(need)[empty]
            robots.reached[idx] = at[idx]
            cand[empty] = feas[idx] & ~at[idx]
        new = np.full(int(need.sum()), -1, np.int64)
        ok = cand.any(axis=1)
        if ok.any():
            new[ok] = pick(np.flatnonzero(need)[ok], cand[ok])
        tgt = tgt.copy()
        tgt[need] = new
        robots.age[need] = 0
    robots.target = tgt
    robots.age += 1
    return tgt


def greedy_success(
    world: ViewWorld, values: np.ndarray, dest: np.ndarray, steps: int = 100
) -> float:
    """Fraction of all capture poses from which the greedy policy reaches ``dest`` in ``steps``.

    Every capture pose starts one robot (all simulated at once) that homes on the
    highest-valued feasible view with :func:`controller_targets`; a robot with no feasible
    view stays where it is.

    Args:
        values: (V,) one task's values.
        dest: (N,) bool, poses inside the destination room.
    """
    n = len(dest)
    robots = Robots.start(np.arange(n), len(values))
    reached = dest.copy()

    def pick(rows: np.ndarray, cand: np.ndarray) -> np.ndarray:
        return np.argmax(np.where(cand, values[None], -np.inf), axis=1)

    for _ in range(steps):
        live = ~reached
        if not live.any():
            break
        tgt = controller_targets(world, robots, pick)
        moved = np.where(tgt >= 0, world.move[robots.pose, np.maximum(tgt, 0)], robots.pose)
        robots.pose = np.where(live, moved, robots.pose)
        reached |= dest[robots.pose]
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

    Each epoch starts at a random capture pose outside the destination. Every step the
    controller (:func:`controller_targets`, with the exploring policy choosing whenever a
    new target is due) moves the robot one grid step, the teacher judges the move, and
    equation (5) updates every active field (the views feasible before the move) towards
    the reward plus the discounted mean of the next active fields. On reaching the
    destination (the teacher's +3) the episode ends (V(s') = 0) and the robot is put at a
    new random pose with a fresh episode memory, until the epoch's steps are used. A pose
    with no feasible view makes the robot step to a random neighbour (no update).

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
    n_views = len(world.views)
    eps = 0.0

    def pick(rows: np.ndarray, cand: np.ndarray) -> np.ndarray:
        return np.array([choose(values, np.flatnonzero(c), eps, rng) for c in cand])

    for epoch in range(params.epochs):
        alpha, eps = params.at_epoch(epoch)
        robot = Robots.start(outside[rng.integers(len(outside))][None], n_views)
        for _ in range(params.steps):
            s = int(robot.pose[0])
            feas = world.feasible[s]
            v = int(controller_targets(world, robot, pick)[0])
            if v >= 0:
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
            if dest[s2]:
                robot = Robots.start(outside[rng.integers(len(outside))][None], n_views)
            else:
                robot.pose[0] = s2
        run.success.append(greedy_success(world, values, dest))
    return run


def destination_mask(world: ViewWorld, teacher: EmulatedTeacher) -> np.ndarray:
    """(N,) bool: capture poses inside the teacher's destination."""
    return _task_arrays(world, teacher)[0]
