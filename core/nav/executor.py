"""The reactive layer: abstract actions executed in the simulator from sensors alone.

``ActionExecutor.execute(action)`` drives :class:`~core.sim.env.PavlovSim` until the
action ends; that end is the navigator's observation event (the robot has reached a
node, or finished a turn). The executor acts on the robot's own readings only --
sonar, IR, bumpers and odometry -- never on ``info["true_pose"]``.

Frames: the odometric pose ``(x, y, theta)`` (metres, radians) is the robot's only
idea of where it is. ``axis_odo`` is the odometric angle the executor takes as "the
current travel axis". The building is Manhattan (walls along the world axes), so
whenever both readings of a side sonar pair see a straight wall, the wall's angle
relative to the robot corrects ``axis_odo``: odometric heading drift (about 0.6
degrees a metre by default) then never turns into a real heading error.

* ``forward``: drive ``step_m`` (1 m, one node) along the axis -- ``step_m *
  odometry_scale`` of odometric distance, where ``odometry_scale`` (odometric metres
  per true metre) is calibrated once from simulator runs
  (:func:`estimate_odometry_scale`), like a real robot's wheel calibration --
  centring between corridor walls (IR, else sonar, at +-90 degrees) or keeping
  ``half_width_m`` from a single wall; stop early when something is nearer than
  ``stop_m`` ahead (the action is then an undershoot) or on a bump. A wall ahead
  (or behind) one step from the next (or current) node re-anchors the along-track
  position; then the robot turns on the spot back onto the axis, so that the
  observation event happens at the node, facing along the compass heading.
* ``turn_left`` / ``turn_right`` / ``turn_around``: rotate on the spot until the
  odometric heading is ``axis_odo`` + 90 / -90 / 180 degrees, and make that the axis.

``estimate_action_model`` measures the forward/turn outcome frequencies from many
simulator runs, using the true pose only to count which node was reached.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.geometry import wrap_angle
from core.nav.map_model import heading_index, nearest_node
from core.nav.topology import ActionNoise, TopologicalModel, estimate_action_noise
from core.sim.env import PavlovSim
from core.world.model import World

Observation = dict[str, np.ndarray]
StepHook = Callable[[Observation, dict[str, Any]], None]

_ROBOT_RADIUS_M = 0.25
_FRONT = (15, 0, 1)  # sonar/IR indices within +-22.5 degrees of straight ahead
_LEFT_PAIR, _RIGHT_PAIR = (3, 5), (13, 11)  # +-22.5 degrees about the side perpendicular
_LEFT, _RIGHT = 4, 12
_PAIR_HALF_ANGLE = np.pi / 8.0
_TURN_OFFSETS = {"turn_left": np.pi / 2.0, "turn_right": -np.pi / 2.0, "turn_around": np.pi}


@dataclass
class ExecutorConfig:
    """Gains and limits of the reactive layer (metres, seconds, radians)."""

    step_m: float = 1.0  # node spacing: one forward action
    cruise_mps: float = 0.5
    turn_rate: float = 1.2  # rad/s, on the spot
    stop_m: float = 0.35  # stop when an obstacle is this near the rim, straight ahead
    half_width_m: float = 1.0  # corridor half width kept from a single wall
    side_max_m: float = 1.35  # a side wall farther than this from the centre is not used
    centre_gain: float = 0.4  # rad of heading per metre of lateral offset
    max_correction: float = 0.35  # rad
    heading_gain: float = 2.5  # rad/s per rad of heading error
    axis_gain: float = 0.03  # low-pass weight of one wall-angle measurement
    wall_anchor_m: float = 2.45  # nearer walls ahead/behind anchor a step. Only walls one
    # step from a node: the edge rays of sonar 0's 25-degree cone meet the side walls
    # of a 2 m corridor at 3-4.6 m (nearer when off centre) and door jambs echo from
    # 3-4 m, so anchoring on 2-3 step walls (the old 3.9 m) made 1.35 m "steps" in
    # long corridors and left the belief one node behind the robot.
    anchor_tolerance: float = 0.45  # in steps: how far off-lattice a wall may look
    turn_tolerance: float = np.deg2rad(1.0)
    align_tolerance: float = np.deg2rad(2.0)  # heading error left after a forward
    odometry_scale: float = 1.0  # odometric metres per true metre (calibrate it)
    arrive_m: float = 0.003  # a forward ends when this little odometric distance is left
    max_steps: int = 120  # per action


@dataclass
class ActionResult:
    """What happened during one abstract action (true poses kept for evaluation only)."""

    action: str
    steps: int
    odometric_distance_m: float
    blocked: bool
    odometry: np.ndarray  # (3,) odometric pose at the end
    true_pose: np.ndarray  # (3,) ground truth at the end, never used for control
    trace_true: list[np.ndarray] = field(default_factory=list)
    trace_odometry: list[np.ndarray] = field(default_factory=list)


def _side_distance(obs: Observation, index: int) -> float:
    """Centre-to-wall distance straight to one side (IR when in range, else sonar), metres."""
    ir = float(obs["ir"][index])
    reading = ir if ir < 0.79 else float(obs["sonar"][index])
    return reading + _ROBOT_RADIUS_M


def _wall_angle(obs: Observation, pair: tuple[int, int], side_max_m: float) -> float | None:
    """Robot heading relative to a straight side wall from a sonar pair, radians (+ = CCW).

    With ``R = (r_a + rad) / (r_b + rad)`` for the pair at 90 -+ 22.5 degrees from the
    heading, ``tan(alpha) = (1 - R) / ((1 + R) tan 22.5)``.
    """
    ra = float(obs["sonar"][pair[0]]) + _ROBOT_RADIUS_M
    rb = float(obs["sonar"][pair[1]]) + _ROBOT_RADIUS_M
    limit = side_max_m / np.cos(_PAIR_HALF_ANGLE) + 0.3
    if ra > limit or rb > limit:
        return None
    ratio = ra / rb
    alpha = float(np.arctan((1.0 - ratio) / ((1.0 + ratio) * np.tan(_PAIR_HALF_ANGLE))))
    return alpha if abs(alpha) < np.deg2rad(12.0) else None


class ActionExecutor:
    """Runs abstract actions on a reset :class:`PavlovSim`.

    Args:
        sim: a simulator, already ``reset``; the robot is assumed to start aligned
            with a world axis (as every start of the built-in map is).
        obs: the observation ``reset`` returned.
        config: reactive-layer settings.
        on_step: called with ``(obs, info)`` after every simulator step (the
            navigator's occupancy grid, traces, the live app).
    """

    def __init__(
        self,
        sim: PavlovSim,
        obs: Observation,
        config: ExecutorConfig | None = None,
        on_step: StepHook | None = None,
    ) -> None:
        self.sim = sim
        self.obs = obs
        self.config = config or ExecutorConfig()
        self.on_step = on_step
        self.axis_odo = float(obs["odometry"][2])
        self.total_steps = 0
        self.path_length_m = 0.0  # odometric distance driven in forward actions

    def execute(self, action: str, *, record: bool = False) -> ActionResult:
        """Run one abstract action to its end (the observation event)."""
        if action == "forward":
            return self._forward(record)
        if action in _TURN_OFFSETS:
            return self._turn(_TURN_OFFSETS[action], action, record)
        raise ValueError(f"unknown action {action!r}")

    # -- internals ----------------------------------------------------------------
    def _step(self, command: tuple[float, float], result: ActionResult, record: bool) -> dict:
        obs, _, _, _, info = self.sim.step(command)
        self.obs = obs
        result.steps += 1
        self.total_steps += 1
        if record:
            result.trace_true.append(info["true_pose"])
            result.trace_odometry.append(obs["odometry"].copy())
        if self.on_step is not None:
            self.on_step(obs, info)
        return info

    def _new_result(self, action: str) -> ActionResult:
        return ActionResult(action, 0, 0.0, False, self.obs["odometry"].copy(), np.zeros(3))

    def _finish(self, result: ActionResult, info: dict | None) -> ActionResult:
        result.odometry = self.obs["odometry"].copy()
        result.true_pose = (
            np.asarray(info["true_pose"]).copy() if info is not None else self.sim.true_pose.copy()
        )
        return result

    def _front_clearance(self) -> float:
        near = np.minimum(self.obs["sonar"][list(_FRONT)], self.obs["ir"][list(_FRONT)])
        ir_front = float(self.obs["ir"][0])
        return float(min(np.median(near), ir_front))

    def _update_axis(self) -> None:
        """Re-anchor the travel axis on straight side walls (Manhattan assumption)."""
        cfg = self.config
        angles = [
            a
            for p in (_LEFT_PAIR, _RIGHT_PAIR)
            if (a := _wall_angle(self.obs, p, cfg.side_max_m)) is not None
        ]
        if not angles:
            return
        theta = float(self.obs["odometry"][2])
        measured_axis = theta - float(np.mean(angles))
        self.axis_odo += cfg.axis_gain * float(wrap_angle(measured_axis - self.axis_odo))

    def _lateral_offset(self) -> float | None:
        """Robot offset left of the corridor centre line, metres (None in open space)."""
        cfg = self.config
        left = _side_distance(self.obs, _LEFT)
        right = _side_distance(self.obs, _RIGHT)
        left_ok, right_ok = left < cfg.side_max_m, right < cfg.side_max_m
        if left_ok and right_ok:
            return 0.5 * (right - left)
        if left_ok:
            return cfg.half_width_m - left
        if right_ok:
            return right - cfg.half_width_m
        return None

    def _front_wall_distance(self) -> float:
        """Centre-to-wall distance straight ahead from the front sonar, metres.

        Only sonar 0: the +-22.5 degree neighbours meet the side walls of a 2 m
        corridor at about 2.6 m and would fake a wall ahead.
        """
        return float(self.obs["sonar"][0]) + _ROBOT_RADIUS_M

    def _forward_target(self) -> float | None:
        """Front-wall distance at which to stop, when a wall ahead is near enough to use.

        Nodes sit on a lattice of ``step_m`` aligned with the walls, so a node lies a
        whole number of steps from a wall ahead: stopping there re-anchors the
        along-track position that odometry alone lets drift.
        """
        cfg = self.config
        front = self._front_wall_distance()
        if front > cfg.wall_anchor_m:
            return None
        candidate = (front - cfg.step_m) / cfg.step_m
        snapped = float(np.round(candidate))
        if snapped < 1.0 or abs(candidate - snapped) > cfg.anchor_tolerance:
            return None  # the wall is not on the node lattice: trust odometry
        return snapped * cfg.step_m

    def _back_wall_correction(self) -> float:
        """Metres to shorten the next step by, from a lattice-aligned wall straight behind.

        A wall ``b`` metres behind (sonar 8) that should be a whole number of steps
        away says the robot is ``b - round(b)`` past its node (0 when no such wall).
        """
        cfg = self.config
        back = float(self.obs["sonar"][8]) + _ROBOT_RADIUS_M
        if back > cfg.wall_anchor_m:
            return 0.0
        steps = back / cfg.step_m
        snapped = float(np.round(steps))
        if snapped < 1.0 or abs(steps - snapped) > cfg.anchor_tolerance:
            return 0.0
        return -(steps - snapped) * cfg.step_m

    def _forward(self, record: bool) -> ActionResult:
        cfg = self.config
        result = self._new_result("forward")
        info = None
        if self._front_clearance() < cfg.stop_m + 0.1:
            result.blocked = True
            return self._finish(result, info)
        target = self._forward_target()
        distance = (cfg.step_m + self._back_wall_correction()) * cfg.odometry_scale
        limit = (cfg.step_m + 0.4) * cfg.odometry_scale
        travelled = 0.0
        while result.steps < cfg.max_steps:
            if target is not None:
                remaining = min(self._front_wall_distance() - target, limit - travelled)
            else:
                remaining = distance - travelled
            if remaining < cfg.arrive_m:
                break
            self._update_axis()
            offset = self._lateral_offset()
            correction = 0.0 if offset is None else -cfg.centre_gain * offset
            correction = float(np.clip(correction, -cfg.max_correction, cfg.max_correction))
            theta = float(self.obs["odometry"][2])
            error = float(wrap_angle(self.axis_odo + correction - theta))
            omega = cfg.heading_gain * error
            clearance = self._front_clearance()
            if clearance < cfg.stop_m or self.obs["bumpers"].any():
                result.blocked = True
                break
            speed = min(
                cfg.cruise_mps, 1.5 * remaining + 0.05, 0.8 * (clearance - cfg.stop_m) + 0.05
            )
            info = self._step((speed, omega), result, record)
            travelled += float(np.hypot(*self.obs["odometry_delta"][:2]))
        result.odometric_distance_m = travelled
        self.path_length_m += travelled
        info = self._align(result, record) or info
        return self._finish(result, info)

    def _align(self, result: ActionResult, record: bool) -> dict | None:
        """Turn on the spot onto the travel axis (the centring loop leaves up to 20 degrees).

        Observations are made at the end of the action; the expected features of the
        map are those seen facing along a compass heading.
        """
        cfg = self.config
        info = None
        for _ in range(cfg.max_steps):
            error = float(wrap_angle(self.axis_odo - float(self.obs["odometry"][2])))
            if abs(error) < cfg.align_tolerance:
                break
            omega = float(np.clip(3.0 * error, -cfg.turn_rate, cfg.turn_rate))
            if abs(omega) < 0.15:
                omega = 0.15 * np.sign(error)
            info = self._step((0.0, omega), result, record)
        return info

    def _turn(self, offset: float, action: str, record: bool) -> ActionResult:
        cfg = self.config
        result = self._new_result(action)
        self.axis_odo = float(wrap_angle(self.axis_odo + offset))
        info = None
        while result.steps < cfg.max_steps:
            error = float(wrap_angle(self.axis_odo - float(self.obs["odometry"][2])))
            if abs(error) < cfg.turn_tolerance:
                break
            omega = float(np.clip(3.0 * error, -cfg.turn_rate, cfg.turn_rate))
            if abs(omega) < 0.15:
                omega = 0.15 * np.sign(error)
            info = self._step((0.0, omega), result, record)
        return self._finish(result, info)


# --- estimating the action model from simulator runs -------------------------------------
def _achieved_steps(
    model: TopologicalModel, start: np.ndarray, end: np.ndarray, heading: int
) -> int:
    """Whole nodes advanced along ``heading`` between two true poses, clipped to 0..2."""
    a = nearest_node(model, start[:2])
    b = nearest_node(model, end[:2])
    unit = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.float64)[heading]
    advance = float(np.dot(model.nodes_xy[b] - model.nodes_xy[a], unit))
    return int(np.clip(np.round(advance), 0, 2))


def forward_outcomes(
    world: World,
    seed: int,
    n_trials: int,
    *,
    chain: int = 6,
    config: ExecutorConfig | None = None,
    distances: list[tuple[float, float]] | None = None,
    on_event: Callable[[ActionExecutor, ActionResult], None] | None = None,
    on_step: StepHook | None = None,
    on_reset: Callable[[], None] | None = None,
) -> tuple[list[tuple[int, int]], int, int]:
    """Run forward chains and turns from random free states; count what really happened.

    Each episode starts at a random node and heading with room for ``chain`` forward
    steps, runs up to ``chain`` forwards (so along-track error accumulates as on a
    route), then one random turn. The true pose is used only to score the outcomes.

    Args:
        config: the reactive layer to measure (default ``ExecutorConfig()``).
        distances: if given, ``(odometric, true along-track)`` metres of every
            forward that was not blocked are appended (odometry calibration).
        on_event: called after every action with the executor and its result
            (observation-model calibration).
        on_step: passed to the executor (called after every simulator step).
        on_reset: called after every simulator reset (a new episode).

    Returns:
        ``(forward (intended, achieved) pairs, turns tried, turns that came out right)``.
    """
    rng = np.random.default_rng(seed)
    model = TopologicalModel(world.nodes.xy, world.nodes.neighbors)
    nb = model.node_neighbors
    free = np.argwhere(nb >= 0)  # (node, heading) pairs with a neighbour ahead
    outcomes: list[tuple[int, int]] = []
    turns_tried = turns_ok = 0
    sim = PavlovSim(world)
    units = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.float64)
    while len(outcomes) < n_trials:
        node, heading = (int(v) for v in free[rng.integers(len(free))])
        pose = (*model.nodes_xy[node], heading * np.pi / 2.0)
        obs, _ = sim.reset(seed=int(rng.integers(2**31)), options={"start": pose})
        if on_reset is not None:
            on_reset()
        executor = ActionExecutor(sim, obs, config, on_step)
        for _ in range(chain):
            before = sim.true_pose.copy()
            if nb[nearest_node(model, before[:2]), heading] < 0:
                break
            result = executor.execute("forward")
            outcomes.append((1, _achieved_steps(model, before, result.true_pose, heading)))
            if distances is not None and not result.blocked:
                along = float(np.dot(result.true_pose[:2] - before[:2], units[heading]))
                distances.append((result.odometric_distance_m, along))
            if on_event is not None:
                on_event(executor, result)
        turn = ("turn_left", "turn_right", "turn_around")[int(rng.integers(3))]
        want = (heading + {"turn_left": 1, "turn_right": 3, "turn_around": 2}[turn]) % 4
        result = executor.execute(turn)
        if on_event is not None:
            on_event(executor, result)
        turns_tried += 1
        turns_ok += int(heading_index(result.true_pose[2]) == want)
    return outcomes[:n_trials], turns_tried, turns_ok


def estimate_odometry_scale(
    world: World, seed: int, n_trials: int, config: ExecutorConfig | None = None
) -> float:
    """Odometric metres per true metre along the travel axis, from simulator runs.

    The calibration a real robot gets once (drive, measure with a tape): forward
    chains as in :func:`forward_outcomes`, ratio of summed odometric to summed true
    along-track distance. Only this calibration reads the true pose.
    """
    distances: list[tuple[float, float]] = []
    forward_outcomes(world, seed, n_trials, config=config, distances=distances)
    odo, true = np.asarray(distances, dtype=np.float64).reshape(-1, 2).sum(axis=0)
    if not true > 0.0:
        raise ValueError("no forward moved: cannot calibrate odometry")
    return float(odo / true)


def estimate_action_model(
    world: World, seed: int, n_trials: int, config: ExecutorConfig | None = None
) -> ActionNoise:
    """Action noise measured in the simulator (Laplace-smoothed frequencies).

    Args:
        world: the map.
        seed: seeds the episode starts and every simulator run.
        n_trials: number of forward actions to score.
        config: the reactive layer the navigator will use (calibrated odometry).

    Returns:
        ``ActionNoise`` from :func:`core.nav.topology.estimate_action_noise`, with
        ``turn_success = (ok + 1) / (tried + 2)``.
    """
    outcomes, tried, ok = forward_outcomes(world, seed, n_trials, config=config)
    return estimate_action_noise(outcomes, turn_success=(ok + 1.0) / (tried + 2.0))


__all__ = [
    "ActionExecutor",
    "ActionResult",
    "ExecutorConfig",
    "estimate_action_model",
    "estimate_odometry_scale",
    "forward_outcomes",
]
