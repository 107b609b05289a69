"""A round robot driven by velocity commands: kinematics, bumpers and drifting odometry.

The true pose moves by the unicycle model and stops at walls (the bumpers fire).
The odometric pose integrates what the wheel encoders measure: the true motion
with a systematic error (distance scale, heading drift per metre travelled, turn
scale) and a random one, so the two separate over a run (the paper's Figure 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.geometry import point_segment_distance, wrap_angle
from core.world.model import KIND_WALL, SegmentArrays, World


@dataclass(frozen=True)
class RobotConfig:
    """Body and drive limits (metres, seconds, radians)."""

    radius: float = 0.25
    max_speed: float = 0.6  # m/s; commands are clipped to this
    max_turn_rate: float = 1.5  # rad/s
    dt: float = 0.1  # seconds per simulator step
    bumper_count: int = 8  # sectors around the rim, sector 0 centred straight ahead


@dataclass(frozen=True)
class OdometryConfig:
    """Odometry errors. Systematic parts are biases; random parts are standard deviations."""

    distance_scale: float = 0.02  # measured distance = true * (1 + this)
    drift_per_m: float = np.deg2rad(0.6)  # heading error added per metre travelled, rad/m
    turn_scale: float = 0.01  # measured turn = true * (1 + this)
    distance_sd: float = 0.02  # per sqrt(m) travelled
    heading_sd: float = np.deg2rad(0.5)  # per sqrt(m) travelled and per sqrt(rad) turned

    @staticmethod
    def perfect() -> OdometryConfig:
        """Odometry without error, for tests and references."""
        return OdometryConfig(0.0, 0.0, 0.0, 0.0, 0.0)


def obstacle_segments(world: World) -> SegmentArrays:
    """The map's solid segments plus each trash can as a rough octagon."""
    seg = world.segments
    extra_a, extra_b = [], []
    for can in world.trash_cans:
        angles = np.arange(9) * (2 * np.pi / 8)
        ring = np.asarray(can.xy)[None] + can.radius * np.stack([np.cos(angles), np.sin(angles)], 1)
        extra_a.append(ring[:-1])
        extra_b.append(ring[1:])
    if not extra_a:
        return seg
    a = np.concatenate([seg.a, *extra_a])
    b = np.concatenate([seg.b, *extra_b])
    n = len(a) - len(seg.a)
    return SegmentArrays(
        a=a,
        b=b,
        smooth=np.concatenate([seg.smooth, np.zeros(n, bool)]),
        kind=np.concatenate([seg.kind, np.full(n, KIND_WALL, np.int8)]),
        texture=np.concatenate([seg.texture, np.full(n, -2, np.int32)]),
        offset=np.concatenate([seg.offset, np.zeros(n)]),
        length=np.linalg.norm(b - a, axis=1),
    )


@dataclass
class Drive:
    """Moves the true pose and integrates the odometric pose."""

    segments: SegmentArrays
    config: RobotConfig
    odometry: OdometryConfig

    def __post_init__(self) -> None:
        seg = self.segments
        lo, hi = np.minimum(seg.a, seg.b), np.maximum(seg.a, seg.b)
        # Bounding boxes as one (S, 4) array: a segment can touch the robot only if
        # lo <= target + reach and -hi <= -(target - reach) (see move).
        self._box = np.concatenate([lo, -hi], axis=1)

    def move(
        self, pose: np.ndarray, command: np.ndarray, rng: np.random.Generator | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Apply ``command = (v m/s, omega rad/s)`` for one step.

        Returns:
            new true pose (3,), bumpers (bumper_count,) bool, and the measured motion
            ``(distance m, turn rad)`` the odometry saw.
        """
        cfg = self.config
        # Python min/max clip scalars exactly as np.clip does, without its overhead.
        v = min(max(float(command[0]), -cfg.max_speed), cfg.max_speed)
        omega = min(max(float(command[1]), -cfg.max_turn_rate), cfg.max_turn_rate)
        turn = omega * cfg.dt
        heading = pose[2] + turn / 2.0
        step = v * cfg.dt * np.array([np.cos(heading), np.sin(heading)])
        target = pose[:2] + step
        bumpers = np.zeros(cfg.bumper_count, dtype=bool)
        moved = abs(v) * cfg.dt
        if v != 0.0:
            nearest = self._touching(target)
            if nearest >= 0:
                bumpers[self._bumper_sector(pose, nearest)] = True
                target = pose[:2].copy()
                moved = 0.0
        new_pose = np.array([target[0], target[1], _wrap(float(pose[2]) + turn)])
        return new_pose, bumpers, self._measure(math.copysign(moved, v) if v else 0.0, turn, rng)

    def _touching(self, centre: np.ndarray) -> int:
        """Index of the nearest segment closer than the radius to ``centre``, or -1.

        Only segments whose bounding box comes near are measured (usually none). The
        margin keeps every segment whose computed distance is under the radius, so
        the answer, ties included, is the one over all segments.
        """
        reach = self.config.radius + 0.05
        x, y = float(centre[0]), float(centre[1])
        close = (self._box <= np.array([x + reach, y + reach, reach - x, reach - y])).all(axis=1)
        candidates = np.flatnonzero(close)
        if candidates.size == 0:
            return -1
        seg = self.segments
        dist = point_segment_distance(centre[None], seg.a[candidates], seg.b[candidates])[0]
        best = int(np.argmin(dist))
        return int(candidates[best]) if dist[best] < self.config.radius else -1

    def _bumper_sector(self, pose: np.ndarray, segment: int) -> int:
        a, b = self.segments.a[segment], self.segments.b[segment]
        edge = b - a
        s = np.clip(np.dot(pose[:2] - a, edge) / np.dot(edge, edge), 0.0, 1.0)
        contact = a + s * edge - pose[:2]
        bearing = float(wrap_angle(np.arctan2(contact[1], contact[0]) - pose[2]))
        width = 2 * np.pi / self.config.bumper_count
        return int(np.round(bearing / width)) % self.config.bumper_count

    def _measure(self, distance: float, turn: float, rng: np.random.Generator | None) -> np.ndarray:
        odo = self.odometry
        measured_distance = distance * (1.0 + odo.distance_scale)
        measured_turn = turn * (1.0 + odo.turn_scale) + odo.drift_per_m * abs(distance)
        if rng is not None:
            # One draw of two normals gives the same numbers as two scalar draws.
            spread = odo.heading_sd * math.sqrt(abs(distance) + abs(turn))
            noise = rng.normal(0.0, (odo.distance_sd * math.sqrt(abs(distance)), spread))
            measured_distance += noise[0]
            measured_turn += noise[1]
        return np.array([measured_distance, measured_turn])


def _wrap(angle: float) -> float:
    """:func:`core.geometry.wrap_angle` for one Python float (Python's % matches numpy's)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def integrate_odometry(
    odometric_pose: np.ndarray, measured: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Advance the odometric pose by a measured ``(distance, turn)``.

    Returns:
        the new odometric pose (3,) and the motion in the previous robot frame
        ``(dx, dy, dtheta)`` (metres, radians), which carries the local grid along.
    """
    distance, turn = float(measured[0]), float(measured[1])
    mid = turn / 2.0
    delta_robot = np.array([distance * np.cos(mid), distance * np.sin(mid), turn])
    c, s = np.cos(odometric_pose[2]), np.sin(odometric_pose[2])
    new = odometric_pose + np.array(
        [c * delta_robot[0] - s * delta_robot[1], s * delta_robot[0] + c * delta_robot[1], turn]
    )
    new[2] = float(wrap_angle(new[2]))
    return new, delta_robot
