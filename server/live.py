"""The live session: one simulated robot stepped at a steady rate on its own thread.

Everything that changes the robot goes through :meth:`LiveSession.submit`, which
queues a command and returns a :class:`concurrent.futures.Future`; the simulation
thread applies queued commands between steps, so the simulator, the grid and the
wanderer are only ever touched by that one thread. Readers (the API, the viser
adapter) take :meth:`LiveSession.snapshot`, an immutable copy made under a lock,
or register a listener that is called on the simulation thread after each step
with the new snapshot (listeners must be quick and must not block).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from core.perception import OccupancyGrid, oracle_features
from core.sim.env import PavlovSim, SimConfig
from core.sim.wander import Wanderer
from core.world.model import World

log = logging.getLogger(__name__)

MODES = ("manual", "wander")
"""How the robot is driven: by the teacher's commands or by the wander behaviour.

A :class:`Controller` installed with :meth:`LiveSession.set_controller` adds a mode
of its own name (``navigate``, ``recycle``, ``teach``)."""

MIN_RATE_HZ, MAX_RATE_HZ = 0.5, 50.0
"""The simulation rates a session accepts, steps per second."""


def checked_rate(rate_hz: float) -> float:
    """``rate_hz`` as a float, or ValueError when it lies outside
    [:data:`MIN_RATE_HZ`, :data:`MAX_RATE_HZ`] (NaN included)."""
    if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
        raise ValueError(
            f"rate must be between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz, got {rate_hz}"
        )
    return float(rate_hz)


class Controller(Protocol):
    """A behaviour that drives the live robot one step at a time (on the sim thread).

    ``act`` gets the session and the latest observation and returns ``(v, omega)``,
    or None when it is done (the session then goes back to manual and stops).
    """

    def act(
        self, session: LiveSession, obs: dict[str, np.ndarray]
    ) -> tuple[float, float] | None: ...


MAX_SPEED = 0.6
"""m/s: the largest forward speed a command may ask for (the robot's limit)."""
MAX_TURN_RATE = 1.5
"""rad/s: the largest turn rate a command may ask for."""


@dataclass(frozen=True)
class LiveState:
    """What the robot and its perception look like after one step (read-only copies).

    Attributes:
        step: simulator steps since the last reset.
        seed: the seed of the current run.
        true_pose, odometric_pose: (3,) x, y (m), theta (rad).
        sonar, true_ranges: (16,) float32 metres; specular: (16,) bool.
        bumpers: (8,) bool.
        grid: (32, 32) float32 log-odds of the local occupancy grid (robot frame).
        oracle: (4,) int, the oracle's feature per direction at the true pose.
        mode, paused, rate_hz, velocity: how the session is being driven.
        achieved_hz: the measured step rate over the last second.
    """

    step: int
    seed: int
    true_pose: np.ndarray
    odometric_pose: np.ndarray
    sonar: np.ndarray
    true_ranges: np.ndarray
    specular: np.ndarray
    bumpers: np.ndarray
    grid: np.ndarray
    oracle: np.ndarray
    mode: str
    paused: bool
    rate_hz: float
    velocity: tuple[float, float]
    achieved_hz: float
    extras: dict[str, Any] = field(default_factory=dict)


Command = Callable[["LiveSession"], Any]
"""A command is a function applied to the session on the simulation thread."""


class LiveSession:
    """Owns the simulator, the local grid and the drive mode; steps them on a thread."""

    def __init__(
        self,
        world: World,
        *,
        seed: int = 0,
        rate_hz: float = 10.0,
        sim_config: SimConfig | None = None,
    ) -> None:
        self.world = world
        self.sim = PavlovSim(world, sim_config)
        self.grid = OccupancyGrid(self.sim.config.sonar)
        self.rate_hz = checked_rate(rate_hz)
        self.mode = "manual"
        self.controller: Controller | None = None
        self.paused = False
        self.velocity = (0.0, 0.0)
        self.seed = seed
        self._commands: queue.SimpleQueue[tuple[Command, Future]] = queue.SimpleQueue()
        self._listeners: list[Callable[[LiveState], None]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._step_times: list[float] = []
        self._state: LiveState | None = None
        self.step_hooks: list[Callable[[LiveSession, dict], None]] = []
        self.extras: dict[str, Any] = {}
        """Read-only facts controllers publish with each snapshot (belief, target view...)."""
        self._reset(seed)

    # ------------------------------------------------------------ thread control

    def start(self) -> None:
        """Start stepping on a daemon thread."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="pavlov-sim", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread; commands still queued are cancelled."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        while True:
            try:
                _, future = self._commands.get_nowait()
            except queue.Empty:
                break
            future.cancel()

    @property
    def running(self) -> bool:
        """Whether the simulation thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def submit(self, command: Command) -> Future:
        """Queue a command for the simulation thread; the future gets its return value.

        When the thread is not running (tests, the CLI), the command runs at once.
        """
        future: Future = Future()
        if not self.running:
            self._apply(command, future)
        else:
            self._commands.put((command, future))
        return future

    def call(self, command: Command, timeout: float = 5.0) -> Any:
        """Submit a command and wait for its result."""
        return self.submit(command).result(timeout)

    def snapshot(self) -> LiveState:
        """The state after the latest step."""
        with self._lock:
            assert self._state is not None
            return self._state

    def add_listener(self, listener: Callable[[LiveState], None]) -> None:
        """Call ``listener(state)`` on the simulation thread after every step and reset."""
        self._listeners.append(listener)

    # ------------------------------------------------------------ commands (sim thread)

    def set_velocity(self, v: float, omega: float) -> None:
        """Drive by hand at ``(v m/s, omega rad/s)`` until told otherwise."""
        self.mode = "manual"
        self.controller = None
        self.velocity = (float(v), float(omega))
        self._publish()

    def set_mode(self, mode: str) -> None:
        """``manual`` or ``wander``."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.mode = mode
        self.controller = None
        if mode == "manual":
            self.velocity = (0.0, 0.0)
        self._publish()

    def set_controller(self, name: str, controller: Controller) -> None:
        """Drive by ``controller`` from the next step on; the mode becomes ``name``."""
        if name in MODES:
            raise ValueError(f"a controller cannot take the built-in mode name {name!r}")
        self.controller = controller
        self.mode = name
        self._publish()

    def set_paused(self, paused: bool) -> None:
        """Pause or resume stepping (commands are still applied while paused)."""
        self.paused = bool(paused)
        self._publish()

    def set_rate(self, rate_hz: float) -> None:
        """Steps per second (:data:`MIN_RATE_HZ` to :data:`MAX_RATE_HZ`)."""
        self.rate_hz = checked_rate(rate_hz)
        self._publish()

    def reset(self, seed: int | None = None) -> None:
        """Start a new run (a new seed if given)."""
        self._reset(self.seed if seed is None else int(seed))

    def step_once(self) -> LiveState:
        """One step now, paused or not."""
        self._step()
        return self.snapshot()

    # ------------------------------------------------------------ internals

    def _reset(self, seed: int) -> None:
        self.seed = seed
        self.controller = None
        self.mode = "manual"
        obs, info = self.sim.reset(seed=seed)
        self.wanderer = Wanderer(np.random.default_rng([seed, 1]))
        self.grid.reset()
        self.grid.integrate(obs["sonar"])
        self.velocity = (0.0, 0.0)
        self._obs, self._info = obs, info
        self._publish()

    def _step(self) -> None:
        if self.controller is not None:
            action = self.controller.act(self, self._obs)
            if action is None:  # the behaviour is done
                self.set_mode("manual")
                action = self.velocity
        elif self.mode == "wander":
            action = self.wanderer.act(self._obs)
        else:
            action = self.velocity
        obs, _, _, _, info = self.sim.step(action)
        self.grid.move(obs["odometry_delta"])
        self.grid.integrate(obs["sonar"])
        self._obs, self._info = obs, info
        now = time.perf_counter()
        self._step_times = [t for t in self._step_times if now - t < 1.0] + [now]
        for hook in self.step_hooks:
            hook(self, obs)
        self._publish()

    def _publish(self) -> None:
        obs, info = self._obs, self._info
        state = LiveState(
            step=int(info["step"]),
            seed=self.seed,
            true_pose=info["true_pose"].copy(),
            odometric_pose=obs["odometry"].copy(),
            sonar=obs["sonar"].copy(),
            true_ranges=np.asarray(info["true_ranges"]).copy(),
            specular=np.asarray(info["specular"]).copy(),
            bumpers=obs["bumpers"].copy(),
            grid=self.grid.logodds.copy(),
            oracle=oracle_features(self.world, info["true_pose"]),
            mode=self.mode,
            paused=self.paused,
            rate_hz=self.rate_hz,
            velocity=self.velocity,
            achieved_hz=float(len(self._step_times)),
            extras=dict(self.extras),
        )
        with self._lock:
            self._state = state
        for listener in list(self._listeners):
            try:
                listener(state)
            except Exception:  # a broken view must not stop the robot
                log.exception("live-session listener failed")

    def _apply(self, command: Command, future: Future) -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(command(self))
        except Exception as exc:  # the caller sees the error; the session goes on
            future.set_exception(exc)

    def _drain(self) -> None:
        while True:
            try:
                command, future = self._commands.get_nowait()
            except queue.Empty:
                return
            self._apply(command, future)

    def _run(self) -> None:
        next_tick = time.perf_counter()
        while not self._stop.is_set():
            self._drain()
            if not self.paused:
                try:
                    self._step()
                except Exception:
                    log.exception("simulation step failed; pausing")
                    self.paused = True
            next_tick += 1.0 / self.rate_hz
            delay = next_tick - time.perf_counter()
            if delay < -0.5:  # fell far behind: don't try to catch up in a burst
                next_tick = time.perf_counter()
                delay = 0.0
            # Wake early for queued commands so the teacher's clicks feel immediate.
            deadline = time.perf_counter() + max(delay, 0.0)
            while not self._stop.is_set():
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                self._drain()
                self._stop.wait(min(remaining, 0.01))
