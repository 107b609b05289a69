"""The moving part of the teacher scene: robot, ghost, trails, sonar cones, local grid.

Node paths (all under ``/world``)::

    /world/robot                 frame at the TRUE pose (T_world_robot)
    /world/robot/body            cylinder (turns red while a bumper is pressed)
    /world/robot/heading         marker on top, pointing along +x (forward)
    /world/robot/sonar           line segments: each cone's edges and an arc at its reading
    /world/ghost                 frame at the ODOMETRIC pose, translucent body + heading
    /world/trails/true           line segments of the last TRAIL_POINTS true positions
    /world/trails/odometric      the same for the odometric pose
    /world/grid                  frame at the true pose: the local grid is in the robot frame
    /world/grid/occupancy        one point cloud of square cells (unlit, so its colours are
                                 exact): free white, occupied near black, unknown not drawn
    /world/grid/quadrants        the grid's outline and the cross that halves it
    /world/grid/labels/<dir>     per direction: the oracle's feature (and the detector's)
    /world/grid/agreement/<dir>  per direction, while a prediction is shown: a dot, green
                                 where the detector agrees with the oracle, red where not

Sonar colours: green an echo, red a specular reading (lost or too long), grey no
echo within the maximum range.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping

import numpy as np
import viser

from core.labels import DIRECTIONS, FEATURES
from core.perception.grid import CELL_SIZE, GRID_SIZE, HALF_EXTENT, cell_centres
from core.sim.sonar import SonarConfig
from server.live import LiveState
from server.scene import frames
from server.scene.world import WALL_DISPLAY_HEIGHT

ROBOT_HEIGHT = 0.45
"""Metres: the body cylinder (a Nomad 200 is taller; this keeps the floor readable)."""
GRID_Z = WALL_DISPLAY_HEIGHT + 0.04
"""Metres: the local grid floats just above the drawn walls, so that its occupied cells
(which lie on the walls) stay visible; the robot's body pokes through it."""
SONAR_Z = GRID_Z + 0.05
"""Metres: the height the sonar fans are drawn at (just over the grid)."""
TRAIL_Z = GRID_Z + 0.02
"""Metres: the trails are drawn over the grid too."""
UNKNOWN_LOGODDS = 0.05
"""Cells with |log-odds| below this are unknown and not drawn (the floor shows through)."""
TRAIL_POINTS = 600
"""The trails keep this many positions (the oldest drop off)."""
TRAIL_STEP = 0.03
"""Metres the robot must move before a new trail point is added."""
ARC_SEGMENTS = 4
"""Line segments in the arc that closes each sonar cone at its reading."""
LABEL_OFFSET = HALF_EXTENT - 0.35
"""Metres from the robot to each direction's label (inside the grid's edge)."""
AGREEMENT_OFFSET = LABEL_OFFSET - 0.5
"""Metres from the robot to each direction's agreement dot (just inside its label)."""
DISAGREE_MARK = "\u2717"
"""Put before the detector's feature in a label where it differs from the oracle's."""
DIRECTION_ANGLES = np.arange(len(DIRECTIONS)) * (np.pi / 2)
"""Heading offset of each direction of DIRECTIONS: front 0, left pi/2, back pi, right -pi/2."""


class RobotView:
    """Creates the moving nodes once and updates them from a :class:`LiveState`."""

    def __init__(
        self, server: viser.ViserServer, sonar: SonarConfig, robot_radius: float = 0.25
    ) -> None:
        self._server = server
        self._sonar = sonar
        scene = server.scene
        self.robot = scene.add_frame("/world/robot", show_axes=False)
        self.body = scene.add_cylinder(
            "/world/robot/body",
            radius=robot_radius,
            height=ROBOT_HEIGHT,
            color=frames.ROBOT,
            position=(0.0, 0.0, ROBOT_HEIGHT / 2),
        )
        self.heading = scene.add_box(
            "/world/robot/heading",
            color=frames.ROBOT_HEADING,
            dimensions=(robot_radius, 0.08, 0.04),
            position=(robot_radius / 2, 0.0, ROBOT_HEIGHT + 0.02),
        )
        self.sonar = scene.add_line_segments(
            "/world/robot/sonar",
            points=np.zeros((sonar.count * (2 + ARC_SEGMENTS), 2, 3), dtype=np.float32),
            colors=np.zeros((sonar.count * (2 + ARC_SEGMENTS), 2, 3), dtype=np.uint8),
            thickness=0.025,
        )
        self.ghost = scene.add_frame("/world/ghost", show_axes=False)
        self.ghost_body = scene.add_cylinder(
            "/world/ghost/body",
            radius=robot_radius,
            height=ROBOT_HEIGHT,
            color=frames.GHOST,
            opacity=0.3,
            position=(0.0, 0.0, ROBOT_HEIGHT / 2),
            cast_shadow=False,
        )
        self.ghost_heading = scene.add_box(
            "/world/ghost/heading",
            color=frames.GHOST,
            dimensions=(robot_radius, 0.08, 0.04),
            opacity=0.5,
            position=(robot_radius / 2, 0.0, ROBOT_HEIGHT + 0.02),
        )
        self._trail_true: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._trail_odom: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self.trail_true = scene.add_line_segments(
            "/world/trails/true", _segments([]), colors=frames.TRAIL_TRUE, thickness=0.04
        )
        self.trail_odom = scene.add_line_segments(
            "/world/trails/odometric", _segments([]), colors=frames.TRAIL_ODOM, thickness=0.03
        )
        self._add_grid()
        self._oracle: tuple[str, ...] = ("undefined",) * len(DIRECTIONS)
        self._prediction: tuple[tuple[str, float | None], ...] | None = None
        self._last_run: tuple[int, int] = (-1, -1)  # (seed, step): a reset starts new trails

    def _add_grid(self) -> None:
        scene = self._server.scene
        self.grid = scene.add_frame("/world/grid", show_axes=False)
        self.occupancy = scene.add_point_cloud(
            "/world/grid/occupancy",
            *occupancy_points(np.zeros((GRID_SIZE, GRID_SIZE), dtype=np.float32)),
            point_size=CELL_SIZE * 0.94,
            point_shape="square",
            point_shading="flat",
            precision="float32",
        )
        h, z = HALF_EXTENT, GRID_Z + 0.012
        corners = [(h, h), (-h, h), (-h, -h), (h, -h)]
        lines = [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
        lines += [((h, 0.0), (-h, 0.0)), ((0.0, h), (0.0, -h))]
        points = np.array([[[a[0], a[1], z], [b[0], b[1], z]] for a, b in lines], dtype=np.float32)
        self.quadrants = scene.add_line_segments(
            "/world/grid/quadrants", points, colors=frames.QUADRANT, thickness=0.035
        )
        self.direction_labels = {
            direction: scene.add_label(
                f"/world/grid/labels/{direction}",
                f"{direction}: ?",
                position=(
                    float(LABEL_OFFSET * np.cos(angle)),
                    float(LABEL_OFFSET * np.sin(angle)),
                    GRID_Z + 0.1,
                ),
                anchor="center-center",
                font_screen_scale=0.85,
            )
            for direction, angle in zip(DIRECTIONS, DIRECTION_ANGLES, strict=True)
        }
        self.agreement = {
            direction: scene.add_icosphere(
                f"/world/grid/agreement/{direction}",
                radius=0.12,
                color=frames.PREDICTION_AGREES,
                subdivisions=2,
                position=(
                    float(AGREEMENT_OFFSET * np.cos(angle)),
                    float(AGREEMENT_OFFSET * np.sin(angle)),
                    GRID_Z + 0.1,
                ),
                visible=False,
                cast_shadow=False,
                receive_shadow=False,
            )
            for direction, angle in zip(DIRECTIONS, DIRECTION_ANGLES, strict=True)
        }

    # ------------------------------------------------------------------ updates

    def update(self, state: LiveState) -> None:
        """Move every node to ``state``; call inside ``server.atomic()``."""
        T_world_robot = frames.T_world_robot(state.true_pose)
        T_world_odom = frames.T_world_robot(state.odometric_pose)
        self.robot.wxyz, self.robot.position = T_world_robot.wxyz, T_world_robot.position
        self.ghost.wxyz, self.ghost.position = T_world_odom.wxyz, T_world_odom.position
        self.grid.wxyz, self.grid.position = T_world_robot.wxyz, T_world_robot.position
        self.body.color = (200, 60, 50) if bool(np.any(state.bumpers)) else frames.ROBOT

        points, colours = sonar_fans(state.sonar, state.specular, self._sonar)
        self.sonar.points, self.sonar.colors = points, colours
        self.occupancy.points, self.occupancy.colors = occupancy_points(state.grid)
        self._update_trails(state)
        self._oracle = tuple(FEATURES[int(i)] for i in state.oracle)
        self._update_labels()

    def set_prediction(
        self, labels: Mapping[str, str] | None, confidences: Mapping[str, float] | None = None
    ) -> None:
        """Show the detector's feature per direction beside the oracle's (None hides it)."""
        if labels is None:
            self._prediction = None
        else:
            confidences = confidences or {}
            self._prediction = tuple(
                (labels.get(direction, "undefined"), confidences.get(direction))
                for direction in DIRECTIONS
            )
        self._update_labels()

    def disagreements(self) -> tuple[str, ...]:
        """The directions where the shown prediction differs from the oracle's feature."""
        if self._prediction is None:
            return ()
        return tuple(
            direction
            for k, direction in enumerate(DIRECTIONS)
            if self._prediction[k][0] != self._oracle[k]
        )

    def _update_labels(self) -> None:
        for k, direction in enumerate(DIRECTIONS):
            text = f"{direction}: {self._oracle[k]}"
            dot = self.agreement[direction]
            if self._prediction is None:
                dot.visible = False
            else:
                feature, confidence = self._prediction[k]
                agrees = feature == self._oracle[k]
                text += "  | net: " if agrees else f"  | {DISAGREE_MARK} net: "
                text += feature
                if confidence is not None:
                    text += f" {confidence:.0%}"
                dot.color = frames.PREDICTION_AGREES if agrees else frames.PREDICTION_DISAGREES
                dot.visible = True
            self.direction_labels[direction].text = text

    def _update_trails(self, state: LiveState) -> None:
        seed, step = self._last_run
        if state.seed != seed or state.step < step:
            self._trail_true.clear()
            self._trail_odom.clear()
        self._last_run = (state.seed, state.step)
        changed = _append_if_moved(self._trail_true, state.true_pose)
        changed |= _append_if_moved(self._trail_odom, state.odometric_pose)
        if changed:
            self.trail_true.points = _segments(self._trail_true)
            self.trail_odom.points = _segments(self._trail_odom)


_CELL_CENTRES = cell_centres().reshape(-1, 2).astype(np.float32)


def occupancy_points(logodds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The known cells of a (32, 32) grid as points in the grid frame (= robot frame).

    Returns:
        points (K, 3) float32 metres at ``z = GRID_Z`` and colours (K, 3) uint8, for the
        K cells with ``|log-odds| >= UNKNOWN_LOGODDS`` (one unknown cell when none is known,
        so the node always has a point).
    """
    flat = np.asarray(logodds, dtype=np.float32).reshape(-1)
    known = np.flatnonzero(np.abs(flat) >= UNKNOWN_LOGODDS)
    if known.size == 0:
        known = np.array([0])
    points = np.column_stack([_CELL_CENTRES[known], np.full(known.size, GRID_Z, np.float32)])
    return points.astype(np.float32), frames.logodds_colours(flat[known])


def _append_if_moved(trail: deque[np.ndarray], pose: np.ndarray) -> bool:
    xy = np.asarray(pose[:2], dtype=np.float64)
    if trail and float(np.hypot(*(xy - trail[-1]))) < TRAIL_STEP:
        return False
    trail.append(xy.copy())
    return True


def _segments(trail: deque[np.ndarray] | list[np.ndarray], z: float = TRAIL_Z) -> np.ndarray:
    """(max(N-1, 1), 2, 3) float32 segments joining consecutive trail points."""
    if len(trail) < 2:
        xy = trail[0] if trail else np.zeros(2)
        return np.array([[[xy[0], xy[1], z], [xy[0], xy[1], z]]], dtype=np.float32)
    xy = np.asarray(trail)
    xyz = np.column_stack([xy, np.full(len(xy), z)])
    return np.stack([xyz[:-1], xyz[1:]], axis=1).astype(np.float32)


def sonar_fans(
    ranges: np.ndarray, specular: np.ndarray, config: SonarConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Each sonar's cone as line segments in the robot frame.

    Args:
        ranges: (16,) readings, metres from the transducer on the rim (NaN: no reading).
        specular: (16,) bool, True where the reading was specular (lost or too long).

    Returns:
        points (16 * (2 + ARC_SEGMENTS), 2, 3) float32 and colours of the same shape,
        uint8: per sonar its two cone edges from the rim to the reading, then the arc.
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    no_reading = ~np.isfinite(ranges)
    z = np.clip(np.where(no_reading, config.max_range, ranges), 0.0, config.max_range)
    axis = config.angles
    half = np.deg2rad(config.cone_deg) / 2
    origin = config.mount_radius * np.stack([np.cos(axis), np.sin(axis)], axis=1)  # (16, 2)
    spread = np.linspace(-half, half, ARC_SEGMENTS + 1)  # (A+1,)
    bearing = axis[:, None] + spread[None, :]  # (16, A+1)
    arc = origin[:, None, :] + z[:, None, None] * np.stack(
        [np.cos(bearing), np.sin(bearing)], axis=-1
    )  # (16, A+1, 2)
    starts = np.concatenate(
        [origin[:, None, :], origin[:, None, :], arc[:, :-1]], axis=1
    )  # (16, 2+A, 2)
    ends = np.concatenate([arc[:, :1], arc[:, -1:], arc[:, 1:]], axis=1)
    seg = np.stack([starts, ends], axis=2)  # (16, 2+A, 2, 2)
    points = np.concatenate([seg, np.full(seg.shape[:-1] + (1,), SONAR_Z)], axis=-1)

    max_range = no_reading | (z >= config.max_range - 1e-6)
    colour = np.where(
        np.asarray(specular, dtype=bool)[:, None],
        frames.SONAR_SPECULAR,
        np.where(max_range[:, None], frames.SONAR_MAX, frames.SONAR_ECHO),
    )  # (16, 3)
    colours = np.broadcast_to(colour[:, None, None, :], seg.shape[:-1] + (3,))
    return (
        points.reshape(-1, 2, 3).astype(np.float32),
        np.ascontiguousarray(colours.reshape(-1, 2, 3), dtype=np.uint8),
    )
