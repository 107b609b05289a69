"""Teaching a task in emulation: the robot moves on the capture grid, the teacher judges.

As in the paper's experiment the robot's motion is constrained to the capture grid: the
controller turns towards the chosen target view and moves one step, which the emulator turns
into a move to a neighbouring grid pose (``move="paper"``: the neighbour nearest the target
view's position, as in the paper; ``move="estimated"``: the neighbour best aligned with the
*estimated* direction of the target, i.e. the controller driven by D alone). The target
is chosen among the feasible views (:func:`target_candidates`) whenever the robot crosses the
border of an area X_i or reaches its target (:func:`decision_due`), as in the paper. With
``memory`` (the default) the controller also remembers, during one trip, the targets it has
just abandoned and prefers other candidates for a few steps
(:class:`core.views.memory.TripMemory`; without it the robots cycle between two poses at the
holes of image areas). Where no view is feasible, or only views the robot stands at (a
reached view gives no direction), the robot steps to a random neighbour, in training and in
the greedy success rate alike (the live robot wanders there too, and never takes a view it
stands at as its target: :mod:`server.teach_controller`). Nothing else
steers the robot, so the greedy success rate measures the learned values -- with memory and
the random steps, against untrained values under the same controller, since both search a
little (:mod:`core.views.memory`). The learner sees only the feasible
views of each pose (from the pose-difference cache) and the teacher's signals; poses are read
by the emulator and the teacher only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core.views.capture import CaptureSet, step_towards
from core.views.memory import TripMemory, prefer_others
from core.views.posediff import PoseDiff
from core.views.td import TDParams, epsilon_greedy, epsilon_rejection, td_update
from core.views.teacher import PUNISHMENT, REWARD, EmulatedTeacher
from core.views.values import init_values

__all__ = [
    "TaskRun",
    "ViewWorld",
    "build_view_world",
    "destination_mask",
    "decision_due",
    "greedy_reached",
    "greedy_success",
    "path_lengths",
    "planner_values",
    "reachable",
    "target_candidates",
    "train_task",
    "view_world_from_masks",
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
    mask = np.zeros((n, n_views), dtype=bool)
    at = np.zeros((n, n_views), dtype=bool)
    direction = np.full((n, n_views), np.nan)
    for s in range(n):
        for v in range(n_views):
            d = estimate(s, v)
            mask[s, v] = d.feasible
            at[s, v] = d.feasible and d.at_view
            direction[s, v] = d.direction
    return view_world_from_masks(capture, views, mask, at, move=move, direction=direction)


def view_world_from_masks(
    capture: CaptureSet,
    views: np.ndarray,
    feasible: np.ndarray,
    at_view: np.ndarray,
    *,
    move: str = "paper",
    direction: np.ndarray | None = None,
) -> ViewWorld:
    """The view world of given areas: :func:`build_view_world` once its estimates are read.

    Args:
        capture: the capture grid.
        views: (V,) capture indices of the stored views.
        feasible: (N, V) bool feasibility; at_view: (N, V) bool, kept where feasible.
        move: ``"paper"`` or ``"estimated"`` (which needs ``direction``).
        direction: (N, V) estimated bearings of the views (radians, robot frame).
    """
    mask = np.asarray(feasible, dtype=bool)
    at = np.asarray(at_view, dtype=bool) & mask
    n = len(capture)
    xy, theta = capture.poses[:, :2], capture.poses[:, 2]
    nb = capture.neighbors
    table = np.empty(mask.shape, dtype=np.int64)
    for s in range(n):
        cand = nb[s][nb[s] >= 0]
        if len(cand) == 0:
            table[s] = s
            continue
        if move == "paper":
            table[s] = step_towards(xy, nb, s, xy[views])
        elif move == "estimated" and direction is not None:
            world_dir = theta[s] + direction[s]  # (V,)
            step = xy[cand] - xy[s][None]
            step /= np.linalg.norm(step, axis=1, keepdims=True)
            unit = np.stack([np.cos(world_dir), np.sin(world_dir)], axis=1)
            align = step @ np.nan_to_num(unit).T  # (C, V) cosines
            best = cand[np.argmax(align, axis=0)]
            ok = np.isfinite(world_dir) & (align.max(axis=0) > 0.0)
            table[s] = np.where(ok, best, s)
        elif move == "estimated":
            raise ValueError("move='estimated' needs the estimated directions")
        else:
            raise ValueError(f"move must be 'paper' or 'estimated', got {move!r}")
    feasible_sets = tuple(np.flatnonzero(row) for row in mask)
    return ViewWorld(capture, np.asarray(views, dtype=np.int64), feasible_sets, mask, table, at)


@dataclass
class TaskRun:
    """The outcome of teaching one task.

    Attributes:
        values: (V,) learned values.
        success: success rate of the greedy policy after each epoch, (epochs,).
        signals: teacher signals given (non-zero rewards or punishments).
        steps: steps taken.
        reached: (N,) bool the capture poses from which the greedy policy reached the
            destination after the last epoch (:func:`greedy_reached`; its mean is
            ``success[-1]``); None before the first epoch.
    """

    values: np.ndarray
    success: list[float] = field(default_factory=list)
    signals: int = 0
    steps: int = 0
    reached: np.ndarray | None = None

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


def target_candidates(
    world: ViewWorld, poses: np.ndarray, avoid: np.ndarray | None = None
) -> np.ndarray:
    """(B, V) bool: the views a robot at each of ``poses`` may choose as its target.

    These are the feasible views -- the state's active fields -- less the ones the estimate
    says the robot stands at (a view it has reached gives no direction to move in; a robot
    left with none steps at random, as the live controller wanders); then less the views in
    ``avoid``, unless those are all that is left.

    Args:
        poses: (B,) capture indices (the emulator's; the learner sees only these masks).
        avoid: (B, V) bool views not to choose while others remain
            (:meth:`TripMemory.avoid`), or None.
    """
    cand = world.feasible_mask[poses] & ~world.at_view[poses]
    return cand if avoid is None else prefer_others(cand, avoid)


def decision_due(
    world: ViewWorld, poses: np.ndarray, previous: np.ndarray, targets: np.ndarray
) -> np.ndarray:
    """(B,) bool: whether each robot chooses a new target now.

    As in the paper, decisions are made at the borders of the areas X_i, not at the views:
    a robot keeps its target while its set of feasible views stays the same, and chooses
    again when that set changes (it entered or left an area), when the target stops being
    feasible or is reached (``at_view``), or when it has none.

    Args:
        poses: (B,) capture indices now; previous: (B,) those one step earlier.
        targets: (B,) current targets, -1 for none.
    """
    feas = world.feasible_mask
    t = np.maximum(targets, 0)
    changed = np.any(feas[poses] != feas[previous], axis=1)
    return (targets < 0) | ~feas[poses, t] | world.at_view[poses, t] | changed


def greedy_success(
    world: ViewWorld,
    values: np.ndarray,
    dest: np.ndarray,
    rng: np.random.Generator,
    steps: int = 100,
    *,
    memory: bool = True,
) -> float:
    """Fraction of all capture poses from which the greedy policy reaches ``dest`` in
    ``steps``: the mean of :func:`greedy_reached`."""
    return float(greedy_reached(world, values, dest, rng, steps, memory=memory).mean())


def greedy_reached(
    world: ViewWorld,
    values: np.ndarray,
    dest: np.ndarray,
    rng: np.random.Generator,
    steps: int = 100,
    *,
    memory: bool = True,
) -> np.ndarray:
    """(N,) bool: the capture poses from which the greedy policy reaches ``dest`` in ``steps``.

    Every capture pose starts one robot (all simulated at once). Whenever a decision is
    due (:func:`decision_due`) a robot takes the highest-valued of its
    :func:`target_candidates` (with ``memory``: less the views its :class:`TripMemory`
    avoids); every step it moves one grid step towards its target. A robot with no
    candidate (no feasible view, or only those it stands at) steps to a random neighbour
    (drawn from ``rng``), as in :func:`train_task` and as the live controller wanders, until
    it has one again. Nothing but the values steers
    it where views are feasible (untrained values leave the robots outside the destination
    going back and forth).

    Args:
        values: (V,) one task's values.
        dest: (N,) bool, poses inside the destination room.
        rng: the random steps of robots with no feasible view (pass a generator built
            from the same seed each time to compare values under the same draws).
        memory: the controller remembers its trip (see the module docstring).
    """
    nb = world.capture.neighbors
    free = (nb >= 0).sum(axis=1)  # (N,) neighbours of each pose
    order = np.argsort(nb < 0, axis=1, kind="stable")  # each row's neighbours first
    pose = np.arange(len(dest))
    previous = pose.copy()
    target = np.full(len(dest), -1, dtype=np.int64)
    reached = dest.copy()
    trip = TripMemory(len(dest), len(world.views)) if memory else None
    for _ in range(steps):
        if reached.all():
            break
        cand = target_candidates(world, pose, trip.avoid() if trip is not None else None)
        best = np.argmax(np.where(cand, values[None], -np.inf), axis=1)
        best = np.where(cand.any(axis=1), best, -1)
        chosen = np.where(decision_due(world, pose, previous, target), best, target)
        if trip is not None:
            trip.decide(target, chosen)
            trip.step()
        target = chosen
        previous = pose
        pick = (rng.random(len(pose)) * free[pose]).astype(np.int64)  # a uniform neighbour
        wander = np.where(free[pose] > 0, nb[pose, order[pose, pick]], pose)
        step = np.where(target >= 0, world.move[pose, np.maximum(target, 0)], wander)
        pose = np.where(reached, pose, step)
        reached |= dest[pose]
    return reached


def reachable(world: ViewWorld, dest: np.ndarray, *, wander: bool = True) -> np.ndarray:
    """(N,) bool: the capture poses from which *some* sequence of targets reaches ``dest``.

    A robot at pose ``s`` may move one step towards any of its :func:`target_candidates`
    (choosing afresh at every step, which the border rule of :func:`decision_due` only
    restricts), or, with none, to any neighbour (the random step of :func:`greedy_success`),
    so this bounds the success of every policy and every set of values: a pose outside it
    cannot be taught to reach the destination, whatever the teacher does. It is the fixed
    point of ``R <- R | any_v(candidate(s, v) & R[move(s, v)]) | (none(s) & any_n R[n])``
    from ``R = dest``.

    Args:
        dest: (N,) bool, poses inside the destination.
        wander: whether poses with no candidate reach their neighbours (as the controller
            does); without, they stay put (what homing on the stored views alone reaches).
    """
    cand = target_candidates(world, np.arange(len(dest)))
    none = ~cand.any(axis=1)
    nb = world.capture.neighbors
    valid, hop = nb >= 0, np.maximum(nb, 0)
    reach = np.asarray(dest, dtype=bool).copy()
    while True:
        grown = reach | np.any(cand & reach[world.move], axis=1)
        if wander:
            grown |= none & np.any(valid & reach[hop], axis=1)
        if np.array_equal(grown, reach):
            return reach
        reach = grown


def path_lengths(xy: np.ndarray, neighbors: np.ndarray, dest: np.ndarray) -> np.ndarray:
    """(N,) metres from each grid pose to the nearest pose in ``dest`` over the neighbour
    links (inf where none leads there).

    Args:
        xy: (N, 2) positions, m; neighbors: (N, K) int64 neighbour indices, -1 padded.
        dest: (N,) bool, poses inside the destination.
    """
    dist = np.where(dest, 0.0, np.inf)
    valid, hop = neighbors >= 0, np.maximum(neighbors, 0)
    step = np.where(valid, np.linalg.norm(xy[hop] - xy[:, None], axis=2), np.inf)  # (N, K)
    while True:  # Bellman-Ford over the lattice: at most N rounds, a few dozen in practice
        via = (dist[hop] + step).min(axis=1)
        better = np.minimum(dist, via)
        if np.array_equal(better, dist):
            return dist
        dist = better


def planner_values(world: ViewWorld, dest: np.ndarray) -> np.ndarray:
    """(V,) values a planner with the map would give: minus each stored view's shortest
    path (metres, over the grid's neighbour links) to the destination.

    For diagnosis only: it reads the hidden poses. :func:`greedy_success` with these values
    separates what the areas allow from what the learning found.

    Args:
        dest: (N,) bool, poses inside the destination.
    """
    xy = world.capture.poses[:, :2]
    return -path_lengths(xy, world.capture.neighbors, dest)[world.views]


def train_task(
    world: ViewWorld,
    teacher: EmulatedTeacher,
    rng: np.random.Generator,
    *,
    policy: str = "rejection",
    params: TDParams | None = None,
    end_at_goal: bool = False,
    memory: bool = True,
) -> TaskRun:
    """Teach one task with the emulated teacher.

    Each epoch starts the robot at a random capture pose outside the destination. Whenever
    a decision is due (:func:`decision_due`) the exploring policy picks a target among the
    :func:`target_candidates`; every step the robot moves one grid step towards it, the
    teacher judges the move, and equation (5) updates every active field (the views
    feasible before the move) towards the reward plus the discounted mean of the next
    active fields. The teacher rewards *being* in the destination (+3 for every step that
    ends there), so the room's own views are learned too; with ``end_at_goal`` entering
    the destination instead ends the episode (``V(s') = 0``) and restarts the robot at a
    random pose. A pose with no feasible view makes the robot step to a random neighbour
    (no update); so does one whose feasible views are all stood at (their fields are
    updated). With ``memory`` the controller remembers each trip (an epoch, or an episode
    with ``end_at_goal``) as :func:`greedy_success`'s does, and the success after each epoch
    is measured with the same controller.

    Args:
        world: the emulated problem.
        teacher: the emulated teacher of the task.
        rng: the run's generator (initial values, starts and exploration).
        policy: ``"rejection"`` or ``"greedy"`` (epsilon-greedy).
        params: learning parameters (paper's defaults).
        end_at_goal: episodes end on entering the destination (see above).
        memory: the controller remembers its trip (see the module docstring).
    """
    params = params or TDParams()
    choose = POLICIES[policy]
    dest, wrong, door = _task_arrays(world, teacher)
    values = init_values(1, len(world.views), rng)[0]
    run = TaskRun(values)
    outside = np.flatnonzero(~dest)
    nb = world.capture.neighbors
    trip = TripMemory(1, len(world.views)) if memory else None
    # The evaluations' own stream (drawing nothing from ``rng``): the same draws after every
    # epoch, so the success curve follows the values alone.
    evaluation = rng.bit_generator.seed_seq.spawn(1)[0]

    def start() -> tuple[int, int, int]:
        s0 = int(outside[rng.integers(len(outside))])
        if trip is not None:
            trip.reset()
        return s0, s0, -1  # pose, previous pose, target

    for epoch in range(params.epochs):
        alpha, eps = params.at_epoch(epoch)
        s, prev, target = start()
        for _ in range(params.steps):
            feas = world.feasible[s]
            here = np.array([s])
            if len(feas) and decision_due(world, here, np.array([prev]), np.array([target]))[0]:
                avoid = trip.avoid() if trip is not None else None
                cand = np.flatnonzero(target_candidates(world, here, avoid)[0])
                chosen = choose(values, cand, eps, rng) if len(cand) else -1
                if trip is not None:
                    trip.decide(np.array([target]), np.array([chosen]))
                target = chosen
            if len(feas) and target >= 0:
                s2 = int(world.move[s, target])
            else:
                step = nb[s][nb[s] >= 0]
                s2 = int(step[rng.integers(len(step))]) if len(step) else s
                target = -1
            if dest[s2]:
                r = REWARD
            else:
                r = PUNISHMENT * (float(wrong[s2]) + float(door[s2] > door[s] + 1e-9))
            run.signals += int(r != 0.0)
            run.steps += 1
            if trip is not None:
                trip.step()
            terminal = end_at_goal and bool(dest[s2])
            if len(feas):
                td_update(values, feas, r, world.feasible[s2], alpha, params.gamma, terminal)
            if terminal:
                s, prev, target = start()
            else:
                s, prev = s2, s
        run.reached = greedy_reached(
            world, values, dest, np.random.default_rng(evaluation), memory=memory
        )
        run.success.append(float(run.reached.mean()))
    return run


def destination_mask(world: ViewWorld, teacher: EmulatedTeacher) -> np.ndarray:
    """(N,) bool: capture poses inside the teacher's destination."""
    return _task_arrays(world, teacher)[0]
