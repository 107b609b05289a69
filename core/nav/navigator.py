"""Route following on the belief: observe, update, vote, act (paper section 2.2).

Each cycle of :meth:`Navigator.run_route` is one event of the discrete-event model:

1. the executor finishes an abstract action ``a`` (the robot is at a node);
2. the belief is pushed through ``T_a`` (eq. 1) and weighted by ``O(o|s)`` of the
   four features observed now (eqs. 2-3) -- :func:`core.nav.belief.update_or_reset`;
3. the planner votes over the belief for the next action (``planner.next_action``,
   ``method="vote"``); a vote for "arrived" ends the current goal once at least
   ``ARRIVAL_CONFIDENCE`` of the belief is on the goal node, else the robot stands
   still and looks again (at most ``MAX_REOBSERVATIONS`` times). Looks from the same
   pose are combined jointly (``StateObservationModel.joint_likelihood``) on the
   belief from before the first of them: they share the robot's offset from the
   node, so treating them as independent would over-count it.

The observation event is the end of an action: the executor ends a forward at the
node (calibrated odometry, wall anchors) and turns back onto the axis first, so the
features it sees are those of the node facing a compass heading, up to the measured
pose spread.

Observation sources (``observations``), always evaluated at the robot's *true* pose
at the event (what a detector on the robot would see there):

* ``"oracle"``: the map oracle's features -- a perfect detector.
* ``"table1"``: the oracle's features each passed through the paper's Table 1
  confusion, sampled from the run's rng (``ObservationModel.sample``) -- a simulated
  detector with the paper's error rates.
* ``"detector"``: a trained feature net on the live occupancy grid, which the
  navigator keeps from sonar and odometry at every simulator step.

The navigator's own model ``O`` (``observation_model``) is a confusion ``v`` --
Table 1, one measured in the simulator (:func:`calibrate_observations`) or a trained
detector's held-out confusion -- mixed with a small floor
(``ObservationModel.from_confusion``) so that no percept zeroes the true state, and,
when ``model.offset_features`` is set, mixed over the pose spread measured at real
observation events (``StateObservationModel``).

Baselines (``mode``): ``"odometry_only"`` ignores observations and takes its state
from the odometric pose snapped to the nearest node and compass heading (dead
reckoning); ``"prediction_only"`` keeps the belief but skips eq. (2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from core.nav.belief import entropy, most_likely, update_or_reset
from core.nav.executor import ActionExecutor, ActionResult, ExecutorConfig, forward_outcomes
from core.nav.map_model import pose_offsets, true_state
from core.nav.observation import TABLE1, ObservationModel, StateObservationModel
from core.nav.planner import next_action, policy
from core.nav.topology import TopologicalModel
from core.perception.oracle import oracle_features
from core.sim.env import PavlovSim
from core.world.model import World

Mode = Literal["pomdp", "odometry_only", "prediction_only"]
ObservationSource = Literal["oracle", "table1", "detector"]
OBSERVATION_FLOOR = 0.01
"""Floor mixed into the navigator's confusion (``ObservationModel.from_confusion``):
Table 1's zeros (a wall never reported as a door) must not rule the true state out."""
ARRIVAL_CONFIDENCE = 0.8
"""Belief mass on the goal node needed to declare arrival without looking again."""
MAX_REOBSERVATIONS = 3
"""Extra observations (standing still) taken at most before accepting the vote."""
BLOCKED_WHERE_OPEN = 0.05
"""P(a forward is blocked at once | the map has a node ahead): people, the can, noise."""


@dataclass
class Event:
    """One observation event (true values kept for evaluation, never for control)."""

    step: int
    action: str | None
    observation: list[int] | None
    believed_state: int
    true_state: int
    entropy_bits: float
    goal_node: int


@dataclass
class RouteResult:
    """Outcome of one route run."""

    success: bool
    arrivals: list[dict[str, Any]]
    events: list[Event] = field(default_factory=list)
    trace_true: list[list[float]] = field(default_factory=list)
    trace_odometry: list[list[float]] = field(default_factory=list)
    steps: int = 0
    collapses: int = 0

    @property
    def localization_accuracy(self) -> float:
        if not self.events:
            return 0.0
        return float(np.mean([e.believed_state == e.true_state for e in self.events]))

    @property
    def mean_entropy(self) -> float:
        return float(np.mean([e.entropy_bits for e in self.events])) if self.events else 0.0


class FeatureSource:
    """Produces the four observed features at an observation event."""

    def __init__(
        self,
        world: World,
        kind: ObservationSource,
        rng: np.random.Generator,
        detector_path: str | None = None,
    ) -> None:
        self.world, self.kind, self.rng = world, kind, rng
        self.truth_model = ObservationModel.from_table1()
        self.detector = None
        self.grid = None
        if kind == "detector":
            if detector_path is None:
                raise ValueError(
                    "observations='detector' needs a checkpoint path of a trained "
                    "feature detector (--detector PATH); none was given"
                )
            from core.learn.trainer import model_from_checkpoint
            from core.perception.grid import OccupancyGrid

            self.detector = model_from_checkpoint(detector_path)
            self.grid = OccupancyGrid()
        elif kind not in ("oracle", "table1"):
            raise ValueError(f"unknown observation source {kind!r}")

    def reset(self) -> None:
        """Forget the occupancy grid (a new simulator run)."""
        if self.grid is not None:
            from core.perception.grid import OccupancyGrid

            self.grid = OccupancyGrid()

    def on_step(self, obs: dict[str, np.ndarray], _info: dict[str, Any]) -> None:
        if self.grid is not None:
            self.grid.move(obs["odometry_delta"])
            self.grid.integrate(obs["sonar"])

    def observe(self, true_pose: np.ndarray) -> np.ndarray:
        """``(4,)`` int64 features in DIRECTIONS order."""
        if self.detector is not None:
            from core.learn.predict import predict_features

            labels, _ = predict_features(self.detector, self.grid.logodds[None])
            return np.asarray(labels[0], dtype=np.int64)
        truth = oracle_features(self.world, true_pose)
        if self.kind == "oracle":
            return truth
        return self.truth_model.sample(truth, self.rng)


class Navigator:
    """Follows a route of goal nodes in a simulator run.

    Args:
        world: the map.
        model: ``TopologicalModel.from_world`` (with ``expected``) and estimated noise.
        mode: ``"pomdp"`` or a baseline (module docstring).
        observations: the feature source.
        seed: the simulator's and the observation sampler's seed.
        detector_path: checkpoint for ``observations="detector"``.
        observation_model: the navigator's ``O``; default Table 1 with a floor, on
            ``model.offset_features`` when the model has them.
    """

    def __init__(
        self,
        world: World,
        model: TopologicalModel,
        *,
        mode: Mode = "pomdp",
        observations: ObservationSource = "oracle",
        seed: int = 0,
        detector_path: str | None = None,
        observation_model: ObservationModel | StateObservationModel | None = None,
        executor_config: ExecutorConfig | None = None,
    ) -> None:
        if model.expected is None:
            raise ValueError("the model needs expected features: use TopologicalModel.from_world")
        self.world, self.model, self.mode = world, model, mode
        self.rng = np.random.default_rng(seed)
        self.sim = PavlovSim(world)
        self.seed = seed
        self.features = FeatureSource(world, observations, self.rng, detector_path)
        if observation_model is None:
            observation_model = default_observation_model(model)
        self.obs_model = observation_model
        self.expected_codes = model.expected @ np.array([64, 16, 4, 1])
        self.executor_config = executor_config
        self.belief = np.zeros(model.n_states)
        # Likelihood of "forward was blocked at once": high where forward is undefined.
        self._blocked = np.where(model.defined("forward"), BLOCKED_WHERE_OPEN, 1.0)
        # Looks made since the robot last moved, and the belief before them.
        self._looks: list[int] = []
        self._look_base: np.ndarray | None = None

    def _believed_state(self, odometry: np.ndarray) -> int:
        if self.mode == "odometry_only":
            return true_state(self.model, odometry)  # the odometric pose, snapped
        return most_likely(self.belief)

    def _choose(self, goal: int, goal_policy: np.ndarray, odometry: np.ndarray) -> str | None:
        if self.mode == "odometry_only":
            code = int(goal_policy[self._believed_state(odometry)])
            return None if code < 0 else ("forward", "turn_left", "turn_right", "turn_around")[code]
        return next_action(self.belief, self.model, goal, state_policy=goal_policy)

    def run_route(
        self,
        route: list[int],
        *,
        start: str | tuple[float, float, float] = "home",
        max_actions: int = 600,
        arrival_tolerance_m: float = 0.6,
        record: bool = True,
        initial_belief: str = "start",
    ) -> RouteResult:
        """Visit the goal nodes in order; success when every declared arrival is real.

        Args:
            route: goal node indices.
            start: a start name of the world, or a pose; the initial belief is
                concentrated on the start's state (1% spread uniformly).
            max_actions: the run fails if the route is not done after this many actions.
            arrival_tolerance_m: a declared arrival counts when the true position is
                this close to the goal node.
            initial_belief: ``"start"`` (concentrated on the start, as above) or
                ``"uniform"`` (the robot does not know where it is: only observations
                can localise it; the odometry-only baseline is not affected).
        """
        if initial_belief not in ("start", "uniform"):
            raise ValueError(f"initial_belief must be 'start' or 'uniform', got {initial_belief!r}")
        obs, info = self.sim.reset(seed=self.seed, options={"start": start})
        self.features.reset()
        executor = ActionExecutor(self.sim, obs, self.executor_config, self.features.on_step)
        n = self.model.n_states
        if initial_belief == "uniform":
            self.belief = np.full(n, 1.0 / n)
        else:
            self.belief = np.full(n, 0.01 / n)
            self.belief[true_state(self.model, obs["odometry"])] += 0.99
        self._looks, self._look_base = [], None
        result = RouteResult(success=False, arrivals=[])
        policies = {g: policy(self.model, g) for g in set(route)}
        goal_index, action, reobserved = 0, None, 0
        for _ in range(max_actions):
            if action is not None:
                outcome = executor.execute(action, record=record)
                result.trace_true += [p.tolist() for p in outcome.trace_true]
                result.trace_odometry += [p.tolist() for p in outcome.trace_odometry]
                if outcome.blocked and outcome.odometric_distance_m < 0.5 * executor.config.step_m:
                    # The range sensors say it could not move: no transition, and
                    # evidence that forward is undefined here (a wall ahead).
                    action = None
                    self.belief, collapsed = update_or_reset(self.belief, None, self._blocked)
                    result.collapses += int(collapsed)
                    if self._look_base is not None:
                        self._look_base, _ = update_or_reset(self._look_base, None, self._blocked)
            true_pose = self.sim.true_pose.copy()
            observed = self._observe_and_update(action, true_pose, result)
            goal = route[goal_index]
            chosen = self._choose(goal, policies[goal], executor.obs["odometry"])
            result.events.append(
                Event(
                    executor.total_steps,
                    action,
                    observed,
                    self._believed_state(executor.obs["odometry"]),
                    true_state(self.model, true_pose),
                    entropy(self.belief),
                    goal,
                )
            )
            at_goal = float(self.belief.reshape(-1, 4)[goal].sum())
            unsure = self.mode != "odometry_only" and at_goal < ARRIVAL_CONFIDENCE
            if chosen is None and unsure and reobserved < MAX_REOBSERVATIONS:
                reobserved += 1
                action = None  # not sure yet: stand still and look again
                continue
            reobserved = 0
            if chosen is None:  # the planner says "arrived"
                error = float(np.linalg.norm(true_pose[:2] - self.model.nodes_xy[goal]))
                result.arrivals.append(
                    {
                        "goal": goal,
                        "step": executor.total_steps,
                        "error_m": error,
                        "ok": error <= arrival_tolerance_m,
                    }
                )
                goal_index += 1
                if goal_index == len(route):
                    break
                goal = route[goal_index]
                chosen = self._choose(goal, policies[goal], executor.obs["odometry"])
            action = chosen
        result.steps = executor.total_steps
        result.success = len(result.arrivals) == len(route) and all(
            a["ok"] for a in result.arrivals
        )
        return result

    def _observe_and_update(
        self, action: str | None, true_pose: np.ndarray, result: RouteResult
    ) -> list[int] | None:
        if self.mode == "odometry_only":
            return None
        transition = None if action is None else self.model.transition(action)
        if self.mode != "pomdp":
            self.belief, collapsed = update_or_reset(self.belief, transition, None)
            result.collapses += int(collapsed)
            return None
        features = self.features.observe(true_pose)
        code = int(features @ np.array([64, 16, 4, 1]))
        if action is None and self._look_base is not None:
            # Standing still: another look from the same pose (eq. 2 on all looks).
            self._looks.append(code)
        else:
            self._look_base, collapsed = update_or_reset(self.belief, transition, None)
            result.collapses += int(collapsed)
            self._looks = [code]
        self.belief, collapsed = update_or_reset(
            self._look_base, None, self._joint_likelihood(self._looks)
        )
        result.collapses += int(collapsed)
        return [int(f) for f in features]

    def _joint_likelihood(self, codes: list[int]) -> np.ndarray:
        if isinstance(self.obs_model, StateObservationModel):
            return self.obs_model.joint_likelihood(codes)
        likelihood = self.obs_model.likelihood_coded(codes[0], self.expected_codes)
        for code in codes[1:]:
            likelihood = likelihood * self.obs_model.likelihood_coded(code, self.expected_codes)
        return likelihood


def default_observation_model(
    model: TopologicalModel,
    confusion: np.ndarray | None = None,
    floor: float = OBSERVATION_FLOOR,
    reduce: str = "mean",
) -> ObservationModel | StateObservationModel:
    """The navigator's ``O``: ``confusion`` (default Table 1) with ``floor``, mixed over
    the model's offset features when it has them, else on ``model.expected``."""
    v = ObservationModel.from_confusion(TABLE1 if confusion is None else confusion, floor=floor)
    if model.offset_features is not None:
        return StateObservationModel(v.confusion, model.offset_features, reduce)
    return v


@dataclass
class ObservationCalibration:
    """What :func:`calibrate_observations` measured at observation events.

    Attributes:
        confusion_counts: ``(4, 4)`` ``[percept, true feature at the true pose]``.
        offsets: ``(E, 3)`` ``(along, left, dtheta)`` of each event's true pose from
            its true state (:func:`core.nav.map_model.pose_offsets`).
        mismatch_counts: ``(4, 4)`` ``[feature at the true pose, feature expected at
            the exact node of the true state]``: what the pose spread does.
    """

    confusion_counts: np.ndarray
    offsets: np.ndarray
    mismatch_counts: np.ndarray

    def as_dict(self) -> dict[str, Any]:
        return {
            "confusion_counts": self.confusion_counts.astype(int).tolist(),
            "mismatch_counts": self.mismatch_counts.astype(int).tolist(),
            "events": int(len(self.offsets)),
            "offset_abs_p90": {
                name: float(np.percentile(np.abs(self.offsets[:, k]), 90))
                for k, name in enumerate(("along_m", "left_m", "dtheta_rad"))
            }
            if len(self.offsets)
            else {},
        }


def calibrate_observations(
    world: World,
    model: TopologicalModel,
    kind: ObservationSource,
    seed: int,
    n_trials: int,
    *,
    config: ExecutorConfig | None = None,
    detector_path: str | None = None,
) -> ObservationCalibration:
    """Measure the observation model in the simulator (like the action model).

    Runs the action-model chains (:func:`core.nav.executor.forward_outcomes`); at the
    end of every action -- an observation event -- records the source's percepts,
    the oracle's features at the true pose and the true pose's offset from its
    nearest state. The true pose is used only here, to score.

    Args:
        model: with ``expected`` (``TopologicalModel.from_world``).
        kind: the observation source to calibrate.
        n_trials: forward actions to run (each followed, every few, by a turn).
    """
    from core.perception.oracle import oracle_features

    if model.expected is None:
        raise ValueError("the model needs expected features: use TopologicalModel.from_world")
    source = FeatureSource(world, kind, np.random.default_rng(seed + 7919), detector_path)
    counts = np.zeros((4, 4))
    mismatch = np.zeros((4, 4))
    poses: list[np.ndarray] = []

    def on_event(_executor: ActionExecutor, result: ActionResult) -> None:
        pose = result.true_pose
        truth = oracle_features(world, pose)
        percept = source.observe(pose)
        np.add.at(counts, (percept, truth), 1.0)
        state = true_state(model, pose)
        np.add.at(mismatch, (truth, model.expected[state]), 1.0)
        poses.append(pose.copy())

    forward_outcomes(
        world,
        seed,
        n_trials,
        config=config,
        on_event=on_event,
        on_step=source.on_step,
        on_reset=source.reset,
    )
    _, offsets = pose_offsets(model, np.asarray(poses).reshape(-1, 3))
    return ObservationCalibration(counts, offsets, mismatch)


def loop_route(
    world: World, loop: tuple[str, ...] = ("3", "4", "5", "6", "1"), laps: int = 3
) -> list[int]:
    """Goal node indices of ``laps`` laps of a landmark loop (default 3-4-5-6-1)."""
    return [world.nodes.landmarks[name] for name in loop] * laps
