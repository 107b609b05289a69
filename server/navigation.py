"""Live navigation and recycling: controllers for :meth:`LiveSession.set_controller`.

The core navigator (:mod:`core.nav.navigator`) and reactive layer
(:class:`core.nav.executor.ActionExecutor`) run a whole route as one blocking loop
over ``sim.step``. The live session instead asks its controller for one ``(v, omega)``
per step (:class:`server.live.Controller`). :class:`NavigateController` bridges the
two *in lock-step*: the route runs on a worker thread against a stand-in simulator
(:class:`_SimProxy`) whose ``step(command)`` hands the command to the session's
``act`` and blocks until the next ``act`` brings the new observation. Exactly one of
the two threads runs at any time, so the worker may read the session (grid, true
pose for the oracle) and write ``session.extras`` as if it were the simulation
thread, and a run is as deterministic as the simulator. This reuses the core's
reactive layer as it is (centring on side sonar/IR, turns by odometry, wall
anchoring) instead of copying it into a second state machine.

What the navigator publishes, ``session.extras["navigation"]`` (a new dict at each
event, never mutated after publication):

    belief: (S,) float64, S = 4 N, state id = node * 4 + heading (0 E, 1 N, 2 W, 3 S)
    entropy: bits; most_likely: state id; goal: node; route: nodes from the most
    likely node to the goal; status: navigating | arrived | stopped | unreachable |
    gave up | error; action: the last abstract action; observation: (4,) features or
    None; events: observation events so far; entropy_trace: the last entropies;
    step, seed: when it was published (a belief from before a reset is stale).

The belief is updated at each action end (eq. 1) and each observation (eqs. 2-3),
by :func:`core.nav.belief.update_or_reset`. It carries over from one goal to the
next; a new session run (reset) or ``belief="odometry"`` starts it on the odometric
state (90 %, the rest spread uniformly), ``belief="uniform"`` from scratch.

``kidnap`` moves the robot to a random node and heading without telling odometry or
the belief (the teacher watches the belief recover). ``place_trash_can`` swaps the
live world for a copy with the can elsewhere, rebuilding the simulator's sensors and
drive on the new obstacle segments in place (the simulator object, its pose, noise
state and step count are kept).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
from torch import nn

from core.learn.predict import predict_features
from core.nav import (
    TABLE1,
    ObservationModel,
    TopologicalModel,
    encode_features,
    entropy,
    most_likely,
    next_action,
    policy,
    shortest_route,
    uniform,
    update_or_reset,
)
from core.nav.executor import ActionExecutor, ExecutorConfig
from core.nav.map_model import nearest_node, true_state
from core.nav.recycle import RecycleController as CoreRecycleController
from core.nav.recycle import oracle_labeller
from core.perception import oracle_features
from core.sim.env import PavlovSim
from core.world.model import World
from server.live import LiveSession, LiveState

log = logging.getLogger(__name__)

ObservationSource = Callable[[LiveSession], np.ndarray]
"""``source(session) -> (4,) int64`` features in DIRECTIONS order at an observation event."""
Labeller = Callable[[PavlovSim], np.ndarray]
"""``labeller(sim) -> (6,) bool`` trash-can labels (left, front, right, far, near, very_near)."""

OBSERVATION_FLOOR = 0.01
"""Floor mixed into Table 1 (as the core navigator): no percept rules the true state out."""
ARRIVAL_CONFIDENCE = 0.8
"""Belief mass on the goal node needed to declare arrival without looking again."""
MAX_REOBSERVATIONS = 3
"""Extra looks (standing still) at most before accepting an "arrived" vote."""
BLOCKED_WHERE_OPEN = 0.05
"""P(a forward is blocked at once | the map has a node ahead)."""
START_CONFIDENCE = 0.9
"""Belief mass put on the odometric state when the belief starts from odometry."""
KIDNAP_PROB = 0.02
"""P(the robot was moved anywhere) per abstract action: mixed into eq. (1) as
``(1 - k) T alpha + k / S``, so a kidnapped robot's true state keeps some mass and
the belief can recover (the "kidnapped robot" fix of Monte Carlo localisation)."""
MAX_ACTIONS = 400
"""Abstract actions per goal before the navigator gives up."""
RECYCLE_MAX_STEPS = 6000
"""Simulator steps per hunt before the recycler gives up."""
VERY_NEAR_M = 1.25
"""An announcement counts as found when the can is this near (the very_near range)."""
STEP_TIMEOUT_S = 5.0
"""Longest the sim thread waits for the navigator's next command (a first detector run)."""
ENTROPY_TRACE = 300
"""Entropies kept in ``entropy_trace``."""
NAVIGATION = "navigation"
RECYCLE = "recycle"
"""Keys of ``session.extras`` this module publishes."""

_MODELS: dict[int, tuple[World, TopologicalModel]] = {}
_MODELS_LOCK = threading.Lock()


def world_model(world: World) -> TopologicalModel:
    """The topological model of ``world`` (built once per world object, then cached)."""
    with _MODELS_LOCK:
        cached = _MODELS.get(id(world))
        if cached is not None and cached[0] is world:
            return cached[1]
    model = TopologicalModel.from_world(world)
    with _MODELS_LOCK:
        if len(_MODELS) > 8:
            _MODELS.clear()
        _MODELS[id(world)] = (world, model)
    return model


# ---------------------------------------------------------------- observation sources


def table1_source(rng: np.random.Generator) -> ObservationSource:
    """The oracle's features at the true pose, each passed through Table 1's noise."""
    truth = ObservationModel.from_table1()

    def observe(session: LiveSession) -> np.ndarray:
        return truth.sample(oracle_features(session.world, session.sim.true_pose), rng)

    return observe


def detector_source(detector: nn.Module) -> ObservationSource:
    """A feature detector's argmax on the session's live occupancy grid."""

    def observe(session: LiveSession) -> np.ndarray:
        labels, _ = predict_features(detector, session.grid.logodds[None])
        return np.asarray(labels[0], dtype=np.int64)

    return observe


def oracle_source() -> ObservationSource:
    """The map oracle's features at the true pose (a perfect detector)."""
    return lambda session: oracle_features(session.world, session.sim.true_pose)


# ---------------------------------------------------------------- the lock-step bridge


class _Cancelled(Exception):
    """The controller was replaced or closed: unwind the worker."""


class _SimProxy:
    """What the core executor sees as its simulator: one live-session step per ``step``."""

    def __init__(self, bridge: _Lockstep, session: LiveSession) -> None:
        self._bridge = bridge
        self.session = session

    @property
    def true_pose(self) -> np.ndarray:
        return self.session.sim.true_pose

    def step(self, command: Any) -> tuple[dict, float, bool, bool, dict]:
        v, omega = (float(c) for c in np.asarray(command, dtype=np.float64))
        obs = self._bridge.exchange((v, omega))
        sim = self.session.sim
        info = {"true_pose": sim.true_pose.copy(), "step": sim.steps}
        return obs, 0.0, False, False, info

    def __getattr__(self, name: str) -> Any:  # anything else the executor reads
        return getattr(self.session.sim, name)


class _Lockstep:
    """Runs ``routine(proxy, first_obs)`` on a worker thread, one command per ``act``."""

    def __init__(self, owner: object, routine: Callable[[_SimProxy, dict], None]) -> None:
        self._owner = owner
        self._routine = routine
        self._to_sim: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._to_worker: queue.SimpleQueue[dict] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._session: LiveSession | None = None
        self._pending = False
        self._closed = False
        self.done = False
        self.error: str | None = None

    def act(self, session: LiveSession, obs: dict) -> tuple[float, float] | None:
        if self.done:
            return None
        if self._thread is None:
            self._session = session
            proxy = _SimProxy(self, session)
            self._thread = threading.Thread(
                target=self._run, args=(proxy, obs), name="pavlov-navigate", daemon=True
            )
            self._thread.start()
        elif not self._pending:
            self._to_worker.put(obs)
        try:
            kind, value = self._to_sim.get(timeout=STEP_TIMEOUT_S)
        except queue.Empty:  # the worker is slow (a first detector run): stand still
            self._pending = True
            return (0.0, 0.0)
        self._pending = False
        if kind == "command":
            return value
        self.done = True
        return None

    def exchange(self, command: tuple[float, float]) -> dict:
        """Worker side: hand over a command, wait for the observation after it."""
        self._to_sim.put(("command", command))
        while True:
            if self._cancelled():
                raise _Cancelled
            try:
                return self._to_worker.get(timeout=0.25)
            except queue.Empty:
                continue

    def close(self) -> None:
        """Let the worker unwind at its next wait."""
        self._closed = True

    def _cancelled(self) -> bool:
        session = self._session
        return self._closed or (session is not None and session.controller is not self._owner)

    def _run(self, proxy: _SimProxy, obs: dict) -> None:
        try:
            self._routine(proxy, obs)
        except _Cancelled:
            return
        except Exception as error:  # a navigator bug must not hang the sim thread
            log.exception("navigation failed")
            self.error = f"{type(error).__name__}: {error}"
        self._to_sim.put(("done", None))


# ---------------------------------------------------------------- navigation


def start_belief(model: TopologicalModel, odometry: np.ndarray) -> np.ndarray:
    """``(S,)``: START_CONFIDENCE on the odometric state, the rest uniform."""
    belief = uniform(model.n_states) * (1.0 - START_CONFIDENCE)
    belief[true_state(model, odometry)] += START_CONFIDENCE
    return belief


class NavigateController:
    """Drives the live robot to ``goal_node`` on its belief (a :class:`server.live.Controller`).

    Args:
        world: the live map.
        model: its topological model (with ``expected`` features).
        goal_node: the node index to reach.
        rng: unused by the default sources; kept for sources that sample.
        observation_source: the four features at an observation event.
        belief: ``(S,)`` starting belief; None: uniform.
        config: the reactive layer (default ``ExecutorConfig()``).
        max_actions: abstract actions before giving up.
        kidnap_prob: see :data:`KIDNAP_PROB` (0: the plain eq. (1)).
    """

    def __init__(
        self,
        world: World,
        model: TopologicalModel,
        goal_node: int,
        rng: np.random.Generator,
        observation_source: ObservationSource,
        *,
        belief: np.ndarray | None = None,
        config: ExecutorConfig | None = None,
        max_actions: int = MAX_ACTIONS,
        kidnap_prob: float | None = None,
    ) -> None:
        if model.expected is None:
            raise ValueError("the model needs expected features: use TopologicalModel.from_world")
        if not 0 <= goal_node < model.n_nodes:
            raise ValueError(f"goal node must be 0..{model.n_nodes - 1}, got {goal_node}")
        self.world, self.model, self.goal_node, self.rng = world, model, int(goal_node), rng
        self.observation_source = observation_source
        self.config = config
        self.max_actions = max_actions
        self.kidnap_prob = float(kidnap_prob if kidnap_prob is not None else KIDNAP_PROB)
        self.belief = uniform(model.n_states) if belief is None else np.asarray(belief, float)
        self.obs_model = ObservationModel.from_confusion(TABLE1, floor=OBSERVATION_FLOOR)
        self.expected_codes = encode_features(model.expected)
        self._blocked = np.where(model.defined("forward"), BLOCKED_WHERE_OPEN, 1.0)
        self._policy = policy(model, self.goal_node)
        self._looks: list[int] = []
        self._look_base: np.ndarray | None = None
        self._events = 0
        self._entropies: tuple[float, ...] = ()
        self._bridge = _Lockstep(self, self._navigate)

    def act(self, session: LiveSession, obs: dict) -> tuple[float, float] | None:
        """One command for this step, or None when the run is over."""
        command = self._bridge.act(session, obs)
        if command is None and self._bridge.error is not None:
            self.publish(session, "error", None, None, message=self._bridge.error)
        return command

    def close(self, session: LiveSession | None = None, status: str = "stopped") -> None:
        """End the run (its worker unwinds); publish ``status`` if a session is given."""
        self._bridge.close()
        if session is not None:
            self.publish(session, status, None, None)

    # -- the route, on the worker thread (in lock-step with the sim thread) -----------
    def _navigate(self, proxy: _SimProxy, obs: dict) -> None:
        session = proxy.session
        executor = ActionExecutor(proxy, obs, self.config)  # type: ignore[arg-type]
        step_m = executor.config.step_m
        action: str | None = None
        reobserved = 0
        for _ in range(self.max_actions):
            if action is not None:
                outcome = executor.execute(action)
                if outcome.blocked and outcome.odometric_distance_m < 0.5 * step_m:
                    # It could not move: no transition, evidence of a wall ahead.
                    action = None
                    self.belief, _ = update_or_reset(self.belief, None, self._blocked)
                    if self._look_base is not None:
                        self._look_base, _ = update_or_reset(self._look_base, None, self._blocked)
            observed = self._observe_and_update(session, action)
            try:
                chosen = next_action(self.belief, self.model, self.goal_node,
                                     state_policy=self._policy)  # fmt: skip
            except ValueError as error:
                self.publish(session, "unreachable", action, observed, message=str(error))
                return
            at_goal = float(self.belief.reshape(-1, 4)[self.goal_node].sum())
            if chosen is None and at_goal < ARRIVAL_CONFIDENCE and reobserved < MAX_REOBSERVATIONS:
                reobserved += 1
                action = None  # not sure yet: look again from here
                continue
            reobserved = 0
            if chosen is None:
                self.publish(session, "arrived", action, observed)
                return
            self.publish(session, "navigating", action, observed, next_action=chosen)
            action = chosen
        self.publish(session, "gave up", action, None)

    def _observe_and_update(self, session: LiveSession, action: str | None) -> list[int]:
        """Eq. (1) for ``action`` (if any), then eqs. (2)-(3) for the features seen now."""
        transition = None if action is None else self.model.transition(action)
        features = np.asarray(self.observation_source(session), dtype=np.int64)
        code = int(encode_features(features))
        if action is None and self._look_base is not None:
            self._looks.append(code)  # another look from the same pose
        else:
            self._look_base, _ = update_or_reset(self.belief, transition, None)
            if transition is not None and self.kidnap_prob > 0.0:
                self._look_base = (1.0 - self.kidnap_prob) * self._look_base + (
                    self.kidnap_prob / self.model.n_states
                )
            self._looks = [code]
        likelihood = self.obs_model.likelihood_coded(self._looks[0], self.expected_codes)
        for look in self._looks[1:]:
            likelihood = likelihood * self.obs_model.likelihood_coded(look, self.expected_codes)
        self.belief, _ = update_or_reset(self._look_base, None, likelihood)
        self._events += 1
        return [int(f) for f in features]

    def publish(
        self,
        session: LiveSession,
        status: str,
        action: str | None,
        observed: list[int] | None,
        **more: Any,
    ) -> None:
        """Replace ``session.extras["navigation"]`` with the belief and the run's status."""
        belief = self.belief.copy()
        belief.setflags(write=False)
        bits = entropy(belief)
        if observed is not None:
            self._entropies = (*self._entropies, bits)[-ENTROPY_TRACE:]
        best = most_likely(belief)
        route = shortest_route(self.model, TopologicalModel.node_of(best), self.goal_node)
        session.extras[NAVIGATION] = {
            "belief": belief,
            "entropy": bits,
            "most_likely": best,
            "goal": self.goal_node,
            "route": route,
            "status": status,
            "action": action,
            "observation": observed,
            "events": self._events,
            "entropy_trace": self._entropies,
            "step": int(session.sim.steps),
            "seed": int(session.seed),
            **more,
        }


# ---------------------------------------------------------------- recycling


class RecycleController:
    """The trash-can hunt (core behaviours) as a live :class:`server.live.Controller`.

    Args:
        world: the live map, with the can where it stands now.
        rng: the wanderer's generator.
        labeller: trash-can labels of the camera view (default: the oracle's).
    """

    def __init__(
        self,
        world: World,
        rng: np.random.Generator,
        labeller: Labeller | None = None,
        *,
        max_steps: int = RECYCLE_MAX_STEPS,
    ) -> None:
        self.world = world
        self.labeller = labeller or oracle_labeller
        self.behaviours = CoreRecycleController(rng)
        self.max_steps = max_steps
        self.steps = 0
        self.path_m = 0.0
        self._last_xy: np.ndarray | None = None
        can = world.trash_can()
        if can is None:
            raise ValueError("this map has no trash can to hunt")
        self.position, self.can_xy = can.position, np.asarray(can.xy, dtype=np.float64)

    def act(self, session: LiveSession, obs: dict) -> tuple[float, float] | None:
        xy = session.sim.true_pose[:2].copy()
        if self._last_xy is not None:
            self.path_m += float(np.linalg.norm(xy - self._last_xy))
        self._last_xy = xy
        command, behaviour = self.behaviours.act(obs, self.labeller(session.sim))
        distance = float(np.linalg.norm(xy - self.can_xy))
        if behaviour == "announce":
            found = distance <= VERY_NEAR_M
            self.publish(session, "found" if found else "false alarm", behaviour, distance)
            return None
        self.steps += 1
        if self.steps > self.max_steps:
            self.publish(session, "gave up", behaviour, distance)
            return None
        self.publish(session, "hunting", behaviour, distance)
        return float(command[0]), float(command[1])

    def close(self, session: LiveSession | None = None, status: str = "stopped") -> None:
        if session is not None:
            self.publish(session, status, None, None)

    def publish(
        self, session: LiveSession, status: str, behaviour: str | None, distance: float | None
    ) -> None:
        session.extras[RECYCLE] = {
            "status": status,
            "found": status == "found",
            "behaviour": behaviour,
            "position": self.position,
            "can_xy": self.can_xy.tolist(),
            "steps": self.steps,
            "path_m": self.path_m,
            "distance_m": distance,
            "step": int(session.sim.steps),
        }


# ---------------------------------------------------------------- commands (sim thread)


def stop(session: LiveSession) -> bool:
    """End a navigation or hunt this module started, or a built-in mode (wander); the robot
    stops (manual). Another module's controller (teaching) is left driving: its own Stop
    ends it.

    Returns:
        Whether anything was stopped.
    """
    controller = session.controller
    if isinstance(controller, NavigateController | RecycleController):
        controller.close(session)
    elif controller is not None:
        return False
    session.set_mode("manual")
    return True


def current_belief(session: LiveSession, model: TopologicalModel) -> np.ndarray | None:
    """The published belief, if it belongs to this run of the session (else None)."""
    published = session.extras.get(NAVIGATION)
    if not published or published.get("seed") != session.seed:
        return None
    if published.get("step", 0) > session.sim.steps:  # published before a reset
        return None
    belief = published.get("belief")
    if belief is None or len(belief) != model.n_states:
        return None
    return np.array(belief, dtype=np.float64)


def start_navigation(
    session: LiveSession,
    goal_node: int,
    *,
    detector: nn.Module | None = None,
    observations: str = "auto",
    belief: str = "keep",
) -> dict[str, Any]:
    """Install a :class:`NavigateController` for ``goal_node``; the planned route.

    Args:
        detector: the promoted feature detector, used when ``observations`` is
            ``"auto"`` or ``"detector"``.
        observations: ``auto`` (the detector if given, else Table 1), ``detector``,
            ``table1`` or ``oracle``.
        belief: ``keep`` (the published belief, else from odometry), ``odometry``
            or ``uniform``.

    Raises:
        ValueError: a bad goal, source or belief option (no detector for ``detector``).
    """
    model = world_model(session.world)
    if not 0 <= goal_node < model.n_nodes:
        raise ValueError(f"node must be 0..{model.n_nodes - 1}, got {goal_node}")
    rng = np.random.default_rng([session.seed, session.sim.steps, 5])
    source, used = _observation_source(observations, detector, rng)
    start = _starting_belief(session, model, belief)
    stop(session)
    controller = NavigateController(session.world, model, goal_node, rng, source, belief=start)
    controller.publish(session, "navigating", None, None, observations=used)
    session.set_controller("navigate", controller)
    best = most_likely(start)
    return {
        "status": "navigating",
        "goal": int(goal_node),
        "goal_xy": model.nodes_xy[goal_node].tolist(),
        "route": shortest_route(model, TopologicalModel.node_of(best), goal_node),
        "believed_state": best,
        "observations": used,
    }


def _observation_source(
    kind: str, detector: nn.Module | None, rng: np.random.Generator
) -> tuple[ObservationSource, str]:
    if kind == "auto":
        kind = "detector" if detector is not None else "table1"
    if kind == "detector":
        if detector is None:
            raise ValueError("observations 'detector' needs a promoted feature detector; none is")
        return detector_source(detector), kind
    if kind == "table1":
        return table1_source(rng), kind
    if kind == "oracle":
        return oracle_source(), kind
    raise ValueError(f"observations must be auto, detector, table1 or oracle, got {kind!r}")


def _starting_belief(session: LiveSession, model: TopologicalModel, kind: str) -> np.ndarray:
    odometry = session.sim.odometric_pose
    if kind == "uniform":
        return uniform(model.n_states)
    if kind == "odometry":
        return start_belief(model, odometry)
    if kind == "keep":
        kept = current_belief(session, model)
        return kept if kept is not None else start_belief(model, odometry)
    raise ValueError(f"belief must be keep, odometry or uniform, got {kind!r}")


def kidnap(session: LiveSession, rng: np.random.Generator | None = None) -> dict[str, Any]:
    """Teleport the robot to a random node and compass heading, telling nobody.

    The odometry, the occupancy grid and the belief keep believing the old pose. The
    new node is at least 3 m from the old position and 1 m from the trash can.
    """
    rng = rng or np.random.default_rng([session.seed, session.sim.steps, 11])
    xy = session.world.nodes.xy
    here = session.sim.true_pose[:2]
    far = np.linalg.norm(xy - here[None], axis=1) >= 3.0
    for can in session.world.trash_cans:
        far &= np.linalg.norm(xy - np.asarray(can.xy)[None], axis=1) >= 1.0
    candidates = np.flatnonzero(far) if far.any() else np.arange(len(xy))
    node = int(rng.choice(candidates))
    heading = int(rng.integers(4))
    pose = np.array([*xy[node], heading * np.pi / 2.0])
    session.sim.teleport(pose)
    published = session.extras.get(NAVIGATION)
    if published:
        session.extras[NAVIGATION] = {**published, "kidnaps": published.get("kidnaps", 0) + 1}
    return {"status": "kidnapped", "node": node, "heading": heading, "true_pose": pose.tolist()}


def place_trash_can(session: LiveSession, position: str) -> World:
    """Move the can to a named position: swap the live world and the simulator's segments.

    Raises:
        KeyError: an unknown position (the message names the known ones).
    """
    world = session.world.with_trash_can_at(position)
    rebuilt = PavlovSim(world, session.sim.config)
    sim = session.sim
    # Keep the simulator object (pose, odometry, noise state, step count); replace
    # what was built from the obstacle segments.
    sim.world, sim.sonar, sim.ir, sim.drive = world, rebuilt.sonar, rebuilt.ir, rebuilt.drive
    session.world = world
    return world


def start_recycle(
    session: LiveSession, position: str | None = None, labeller: Labeller | None = None
) -> dict[str, Any]:
    """Place the can (if ``position``) and start the hunt from where the robot is."""
    if position is not None:
        place_trash_can(session, position)
    stop(session)
    rng = np.random.default_rng([session.seed, session.sim.steps, 7])
    controller = RecycleController(session.world, rng, labeller)
    controller.publish(session, "hunting", None, None)
    session.set_controller("recycle", controller)
    return {"status": "hunting", "position": controller.position,
            "can_xy": controller.can_xy.tolist()}  # fmt: skip


# ---------------------------------------------------------------- reading (any thread)


def belief_summary(world: World, state: LiveState) -> dict[str, Any]:
    """What ``GET /api/belief`` returns, from one snapshot (uniform before any run of
    this session's current seed, and after a reset)."""
    model = world_model(world)
    true_pose = state.true_pose
    published = state.extras.get(NAVIGATION) or {}
    if published.get("seed") != state.seed or published.get("step", 0) > state.step:
        published = {}  # from before a reset
    belief = published.get("belief")
    if belief is None or len(belief) != model.n_states:
        belief = uniform(model.n_states)
    ids = np.arange(model.n_states)
    best = most_likely(belief)
    truth = true_state(model, true_pose)
    return {
        "n_states": model.n_states,
        "state_ids": ids.tolist(),
        "node": (ids // 4).tolist(),
        "heading": (ids % 4).tolist(),
        "belief": np.asarray(belief, dtype=np.float64).tolist(),
        "entropy": entropy(np.asarray(belief)),
        "most_likely": _state(model, best, float(belief[best])),
        "true_state": _state(model, truth, float(belief[truth])),
        "status": published.get("status", "idle"),
        "goal": published.get("goal"),
        "route": list(published.get("route", [])),
        "events": int(published.get("events", 0)),
        "step": published.get("step"),
    }


def _state(model: TopologicalModel, state: int, probability: float) -> dict[str, Any]:
    node = TopologicalModel.node_of(state)
    return {
        "state": int(state),
        "node": int(node),
        "heading": int(TopologicalModel.heading_of(state)),
        "xy": model.nodes_xy[node].tolist(),
        "probability": probability,
    }


def node_at(world: World, xy: np.ndarray, max_m: float = 0.75) -> int | None:
    """The node within ``max_m`` of a floor point, or None (scene clicks)."""
    node = nearest_node(world_model(world), xy)
    return node if np.linalg.norm(world.nodes.xy[node] - xy[:2]) <= max_m else None
