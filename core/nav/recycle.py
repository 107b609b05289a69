"""The recycling task's behaviour-based controller (paper section 2.4, Figure 4).

Behaviours, highest priority first (subsumption):

1. **announce**: the can is ``very_near`` -- stop and report success.
2. **escape**: after a bump, back off and turn (the wanderer's reflex).
3. **camera turn**: the can is seen -- turn towards it (``left``/``right``) and drive
   at it when ``front``, slowing near obstacles that are not the can.
4. **look around**: every ``scan_every`` steps without a sighting, spin on the spot
   for a full turn, since the camera sees only 60 degrees.
5. **wander**: :class:`core.sim.wander.Wanderer` (drive, bend away from near
   readings, turn when blocked).

The trash-can labels (left, front, right, far, near, very_near) come from a
``labeller(sim) -> (6,) bool``: by default the oracle,
``trashcan_labels(*visible_can(world, pose))`` -- the camera's ground truth, which
stands in for a trained trash-can net until one exists.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core.learn.hsi import trashcan_labels
from core.sim.camera import visible_can
from core.sim.env import PavlovSim
from core.sim.wander import Wanderer
from core.world.model import World

Labeller = Callable[[PavlovSim], np.ndarray]
LEFT, FRONT, RIGHT, FAR, NEAR, VERY_NEAR = range(6)


def oracle_labeller(sim: PavlovSim) -> np.ndarray:
    """(6,) bool trash-can labels of the camera view at the true pose (the camera's truth)."""
    seen = visible_can(sim.world, sim.true_pose)
    return trashcan_labels(*seen) if seen is not None else trashcan_labels(None, None)


@dataclass
class RecycleResult:
    """Outcome of one hunt."""

    success: bool
    steps: int
    path_length_m: float
    final_distance_m: float
    trace: list[list[float]] = field(default_factory=list)
    behaviours: dict[str, int] = field(default_factory=dict)


@dataclass
class RecycleController:
    """Chooses ``(v, omega)`` each step from sensors and the trash-can labels."""

    rng: np.random.Generator
    approach_speed: float = 0.35
    turn_rate: float = 0.8
    scan_every: int = 120  # steps of wandering between look-around spins
    wanderer: Wanderer = field(init=False)
    _since_seen: int = 0
    _scan_left: int = 0

    def __post_init__(self) -> None:
        self.wanderer = Wanderer(self.rng)

    def act(self, obs: dict[str, np.ndarray], labels: np.ndarray) -> tuple[np.ndarray, str]:
        """One command and the name of the behaviour that produced it."""
        if labels[VERY_NEAR]:
            return np.zeros(2), "announce"
        if obs["bumpers"].any() or self.wanderer._backing > 0:
            return self.wanderer.act(obs), "escape"
        if labels[LEFT] or labels[RIGHT] or labels[FRONT]:
            self._since_seen, self._scan_left = 0, 0
            return self._camera_turn(obs, labels), "camera_turn"
        self._since_seen += 1
        if self._scan_left == 0 and self._since_seen >= self.scan_every:
            self._scan_left = int(2 * np.pi / (self.turn_rate * 0.1)) + 1
            self._since_seen = 0
        if self._scan_left > 0:
            self._scan_left -= 1
            return np.array([0.0, self.turn_rate]), "look_around"
        return self.wanderer.act(obs), "wander"

    def _camera_turn(self, obs: dict[str, np.ndarray], labels: np.ndarray) -> np.ndarray:
        turn = 0.0
        if labels[LEFT] and not labels[FRONT]:
            turn = self.turn_rate
        elif labels[RIGHT] and not labels[FRONT]:
            turn = -self.turn_rate
        elif labels[LEFT]:
            turn = 0.3 * self.turn_rate
        elif labels[RIGHT]:
            turn = -0.3 * self.turn_rate
        if not labels[FRONT]:
            return np.array([0.05, turn])
        ir = obs["ir"].astype(np.float64)
        front = float(min(ir[[15, 0, 1]].min(), float(np.min(obs["sonar"][[15, 0, 1]]))))
        # The can itself is ahead: keep going but slow down as the range closes.
        speed = self.approach_speed if labels[FAR] else 0.6 * self.approach_speed
        if front < 0.3:
            speed = 0.05
        side = float(ir[[2, 3]].min() - ir[[13, 14]].min())  # push off a near side wall
        return np.array([speed, turn + 0.4 * np.tanh(side)])


def run_recycle(
    world: World,
    *,
    seed: int,
    start: str = "lab",
    max_steps: int = 4000,
    labeller: Labeller = oracle_labeller,
) -> RecycleResult:
    """One hunt from ``world.starts[start]``; success when the controller announces.

    The announcement is judged against the truth: the can must really be within the
    ``very_near`` range (1.2 m) of the robot.
    """
    sim = PavlovSim(world)
    obs, info = sim.reset(seed=seed, options={"start": start})
    controller = RecycleController(np.random.default_rng(seed + 1_000_003))
    can_xy = np.asarray(world.trash_can().xy)
    trace = [info["true_pose"].tolist()]
    counts: dict[str, int] = {}
    path = 0.0
    success = False
    for _ in range(max_steps):
        command, behaviour = controller.act(obs, labeller(sim))
        counts[behaviour] = counts.get(behaviour, 0) + 1
        if behaviour == "announce":
            success = float(np.linalg.norm(sim.true_pose[:2] - can_xy)) <= 1.25
            break
        before = sim.true_pose[:2].copy()
        obs, _, _, _, info = sim.step(command)
        path += float(np.linalg.norm(info["true_pose"][:2] - before))
        trace.append(info["true_pose"].tolist())
    final = float(np.linalg.norm(sim.true_pose[:2] - can_xy))
    return RecycleResult(success, sim.steps, path, final, trace, counts)
