"""The simulator with a Gymnasium-style interface.

``reset(*, seed=None, options=None) -> (obs, info)`` and
``step(action) -> (obs, reward, terminated, truncated, info)``.

Observations (what the robot senses; all a learner may see):

============== ================ ===========================================
key            shape, dtype     meaning
============== ================ ===========================================
sonar          (16,) float32    sonar ranges, metres; 6.5 means no echo
ir             (16,) float32    IR ranges, metres; 0.8 means nothing near
bumpers        (8,) bool        bumper sectors hit this step, 0 = front
odometry       (3,) float64     odometric pose x, y (m), theta (rad)
odometry_delta (3,) float64     measured motion this step in the previous
                                robot frame: dx, dy (m), dtheta (rad)
camera         (100,100,3) u8   colour camera, RGB (only with cameras on)
panorama       (120,720) u8     panoramic grey image (only with cameras on)
============== ================ ===========================================

``info`` carries the ground truth the learners never see: ``true_pose``,
``true_ranges`` and ``specular`` per sonar, and ``step``.

The action is ``(v, omega)``: forward speed in m/s and turn rate in rad/s, clipped
to the robot's limits. The reward is always 0; tasks add rewards as wrappers.
One ``numpy.random.Generator`` per run is made from the seed at ``reset``; every
random draw of the run comes from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.sim.camera import render_camera, render_panorama
from core.sim.lighting import Lighting
from core.sim.robot import (
    Drive,
    OdometryConfig,
    RobotConfig,
    integrate_odometry,
    obstacle_segments,
)
from core.sim.sonar import IRConfig, IRRing, SonarConfig, SonarRing, SonarScan
from core.world.model import Pose, World


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulator run besides the map and the seed."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    ir: IRConfig = field(default_factory=IRConfig)
    cameras: bool = False  # render camera and panorama into every observation
    noise: bool = True  # sensor and odometry noise; False gives a noise-free run


class PavlovSim:
    """A simulated Nomad 200 on a floor plan."""

    def __init__(self, world: World, config: SimConfig | None = None) -> None:
        self.world = world
        self.config = config or SimConfig()
        segments = obstacle_segments(world)
        self.sonar = SonarRing(segments, self.config.sonar)
        self.ir = IRRing(segments, self.config.ir, self.config.robot.radius)
        self.drive = Drive(segments, self.config.robot, self.config.odometry)
        self.rng = np.random.default_rng(0)
        self.true_pose = np.zeros(3)
        self.odometric_pose = np.zeros(3)
        self.steps = 0
        self.last_scan: SonarScan | None = None
        self.lighting = Lighting.neutral()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start a run. ``options``: ``start`` (a start name or a Pose / (x, y, theta))."""
        options = options or {}
        self.rng = np.random.default_rng(seed)
        start = options.get("start", "home" if "home" in self.world.starts else None)
        if start is None:
            start = next(iter(self.world.starts))
        if isinstance(start, str):
            if start not in self.world.starts:
                raise KeyError(f"unknown start {start!r}; known: {sorted(self.world.starts)}")
            start = self.world.starts[start]
        pose = start.as_array() if isinstance(start, Pose) else np.asarray(start, dtype=np.float64)
        self.true_pose = pose.copy()
        self.odometric_pose = pose.copy()
        self.steps = 0
        self.lighting = self._sample_lighting()
        obs = self._observe(np.zeros(8, dtype=bool), np.zeros(3))
        return obs, self._info()

    def step(
        self, action: np.ndarray | tuple[float, float]
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Drive for one step of ``config.robot.dt`` seconds with ``(v, omega)``."""
        command = np.asarray(action, dtype=np.float64)
        if command.shape != (2,) or not (math.isfinite(command[0]) and math.isfinite(command[1])):
            raise ValueError(f"action must be two finite numbers (v, omega), got {action!r}")
        rng = self.rng if self.config.noise else None
        self.true_pose, bumpers, measured = self.drive.move(self.true_pose, command, rng)
        self.odometric_pose, delta = integrate_odometry(self.odometric_pose, measured)
        self.steps += 1
        obs = self._observe(bumpers, delta)
        return obs, 0.0, False, False, self._info()

    def teleport(self, pose: np.ndarray) -> None:
        """Move the robot without telling its odometry (a "kidnap")."""
        self.true_pose = np.asarray(pose, dtype=np.float64).copy()

    def render_camera(self) -> np.ndarray:
        """The colour camera image at the true pose, (100, 100, 3) uint8 RGB."""
        return render_camera(self.world, self.true_pose, self.lighting)

    def render_panorama(self) -> np.ndarray:
        """The panoramic grey image at the true pose, (120, 720) uint8."""
        return render_panorama(self.world, self.true_pose, self.lighting)

    def _sample_lighting(self) -> Lighting:
        return Lighting.sample(self.rng) if self.config.noise else Lighting.neutral()

    def _observe(self, bumpers: np.ndarray, delta: np.ndarray) -> dict[str, np.ndarray]:
        rng = self.rng if self.config.noise else None
        # One call reads both rings (sonar draws first, then IR, as separate reads would).
        self.last_scan, ir = self.sonar.scan_with_ir(self.true_pose, rng, self.ir)
        obs = {
            "sonar": self.last_scan.ranges,
            "ir": ir,
            "bumpers": bumpers,
            "odometry": self.odometric_pose.copy(),
            "odometry_delta": np.asarray(delta, dtype=np.float64),
        }
        if self.config.cameras:
            obs["camera"] = self.render_camera()
            obs["panorama"] = self.render_panorama()
        return obs

    def _info(self) -> dict[str, Any]:
        scan = self.last_scan
        return {
            "true_pose": self.true_pose.copy(),
            "true_ranges": scan.true_ranges if scan is not None else None,
            "specular": scan.specular if scan is not None else None,
            "step": self.steps,
        }
