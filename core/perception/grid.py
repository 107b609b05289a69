"""The robot-centred local occupancy grid built from the sonar ring (the paper's Figure 7).

The grid is 32 x 32 cells of 0.2 m (a 6.4 m square, 1,024 cells) centred on the
robot and expressed in the robot's heading frame (x forward, y left, metres).
It holds log-odds ``l = log(p / (1 - p))`` of occupancy as float32; 0 is unknown.

Array convention: ``logodds[r, c]``. Row 0 is the FRONT edge (x_robot = +3.2 m)
and rows go backwards; column 0 is the LEFT edge (y_robot = +3.2 m) and columns
go right. The centre of cell ``(r, c)`` is at::

    x_robot = 3.2 - (r + 0.5) * 0.2        y_robot = 3.2 - (c + 0.5) * 0.2

so the robot sits at the corner shared by cells (15, 15), (15, 16), (16, 15) and
(16, 16). Drawn as an image (row 0 at the top) the robot faces up.

Inverse sensor model, per sonar cone, for a reading ``z`` (metres along the beam
from the transducer on the rim), adding to each cell of the cone at range ``r``::

    echo (min_range <= z < max_range):
        r < z - ECHO_HALF_THICKNESS            l += L_FREE  (the beam passed through)
        |r - z| <= ECHO_HALF_THICKNESS         l += L_OCC   (something echoed there)
        r > z + ECHO_HALF_THICKNESS            nothing      (hidden behind the echo)
    no echo (z >= max_range, specular loss or dropout):
        r < NO_ECHO_FREE_RANGE                 l += L_FREE
        otherwise                              nothing; never occupied

then ``l`` is clipped to ``[-LOGODDS_LIMIT, LOGODDS_LIMIT]``. A reading that is
not a number adds nothing. Marking free space in front of a no-echo reading is
deliberate: a smooth wall met obliquely gives no echo, so the cone over it turns
white; that is how specular walls vanish from the paper's grids (its Figure 9),
and the feature detector has to learn to see through it. The free marking
stops at 3 m, a little short of the grid edge, so a lost echo does not wipe out
the whole cone.

A cell belongs to a sonar's cone when it overlaps the cone: its centre lies
within half the beam width of the sonar axis plus the angle half a cell subtends
from the transducer (so the narrow near field has no holes), ahead of the
transducer and at least ``min_range`` from it.
The cones of the fixed ring are precomputed once in the robot frame, so a scan
is one gather and one ``np.bincount``.
"""

from __future__ import annotations

import cv2
import numpy as np

from core.sim.sonar import SonarConfig

GRID_SIZE = 32
"""Cells per side."""
CELL_SIZE = 0.2
"""Metres per cell side."""
HALF_EXTENT = GRID_SIZE * CELL_SIZE / 2.0
"""3.2 m: from the robot to each edge of the grid."""

L_FREE = -0.4
"""Log-odds added to a cell the beam passed through."""
L_OCC = 0.85
"""Log-odds added to a cell at the echo."""
ECHO_HALF_THICKNESS = 0.15
"""Metres: cells whose range is within this of the reading are at the echo."""
NO_ECHO_FREE_RANGE = 3.0
"""Metres: a no-echo reading marks its cone free up to this range."""
LOGODDS_LIMIT = 3.5
"""Log-odds are clipped to +-this (p in [0.03, 0.97]), so the grid can still change its mind."""


def cell_centres() -> np.ndarray:
    """(32, 32, 2) float64: the robot-frame ``(x, y)`` of every cell centre, metres."""
    offsets = HALF_EXTENT - (np.arange(GRID_SIZE) + 0.5) * CELL_SIZE
    x = np.repeat(offsets[:, None], GRID_SIZE, axis=1)  # varies with the row
    y = np.repeat(offsets[None, :], GRID_SIZE, axis=0)  # varies with the column
    return np.stack([x, y], axis=-1)


def sonar_cone_cells(config: SonarConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells of every sonar's cone in the robot frame.

    Returns:
        cell: (N,) int64 flat cell index ``r * 32 + c``.
        cell_range: (N,) float32 metres from the sonar's transducer to the cell centre.
        sonar: (N,) int64 which sonar (0..count-1) the entry belongs to.
        A cell inside two cones appears once per cone.
    """
    centres = cell_centres().reshape(-1, 2)
    half_beam = np.deg2rad(config.cone_deg) / 2.0
    cells, ranges, owners = [], [], []
    for k, angle in enumerate(config.angles):
        axis = np.array([np.cos(angle), np.sin(angle)])
        rel = centres - config.mount_radius * axis
        along = rel @ axis
        across = rel[:, 0] * axis[1] - rel[:, 1] * axis[0]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        bearing = np.arctan2(np.abs(across), along)
        # A cell counts when it overlaps the cone: its centre may lie outside the
        # beam by up to the angle half a cell subtends (wide near the transducer).
        inside = bearing <= half_beam + np.arctan2(CELL_SIZE / 2.0, dist)
        inside &= (along > 0.0) & (dist >= config.min_range)
        index = np.flatnonzero(inside)
        cells.append(index)
        ranges.append(dist[index])
        owners.append(np.full(index.size, k))
    return (
        np.concatenate(cells).astype(np.int64),
        np.concatenate(ranges).astype(np.float32),
        np.concatenate(owners).astype(np.int64),
    )


def _pixel_from_metric() -> np.ndarray:
    """3x3 homogeneous map from robot-frame ``(x, y)`` to image ``(col, row)`` coordinates."""
    s = 1.0 / CELL_SIZE
    offset = HALF_EXTENT * s - 0.5
    # col = (3.2 - y) / 0.2 - 0.5 ; row = (3.2 - x) / 0.2 - 0.5
    return np.array([[0.0, -s, offset], [-s, 0.0, offset], [0.0, 0.0, 1.0]])


class OccupancyGrid:
    """A robot-centred 32 x 32 log-odds occupancy grid (see the module docstring).

    Attributes:
        logodds: (32, 32) float32 log-odds, ``[row, col]`` with row 0 the front
            edge and column 0 the left edge.
        config: the sonar ring geometry the inverse sensor model assumes.
    """

    def __init__(
        self, config: SonarConfig | None = None, interpolation: int = cv2.INTER_LINEAR
    ) -> None:
        """Build an empty grid and the cone tables for a sonar ring.

        Args:
            config: sonar geometry (defaults to the simulator's ring).
            interpolation: cv2 interpolation flag for :meth:`move`. Linear keeps
                sub-cell motion but blurs a little each step; ``cv2.INTER_NEAREST``
                stays crisp but snaps to whole cells.
        """
        self.config = config if config is not None else SonarConfig()
        self.interpolation = int(interpolation)
        self.logodds = np.zeros((GRID_SIZE, GRID_SIZE), dtype=np.float32)
        self._cell, self._cell_range, self._sonar = sonar_cone_cells(self.config)
        self._zone_logodds = np.array([L_FREE, L_OCC, 0.0])
        self._pix_from_metric = _pixel_from_metric()
        self._metric_from_pix = np.linalg.inv(self._pix_from_metric)

    def reset(self) -> None:
        """Forget everything: all cells unknown (log-odds 0)."""
        self.logodds.fill(0.0)

    def integrate(self, sonar_ranges: np.ndarray) -> None:
        """Add one scan of the ring with the inverse sensor model.

        Args:
            sonar_ranges: (count,) metres from each transducer; ``>= max_range``
                (or inf) means no echo; NaN means no reading.
        """
        cfg = self.config
        z_all = np.asarray(sonar_ranges, dtype=np.float32)
        if z_all.shape != (cfg.count,):
            raise ValueError(f"expected ({cfg.count},) sonar ranges, got shape {z_all.shape}")
        valid = ~np.isnan(z_all)
        echo = valid & (z_all < cfg.max_range)
        z_all = np.maximum(np.where(echo, z_all, 0.0), cfg.min_range)
        # Per sonar, the cone splits at two ranges: free up to `free_end`, occupied
        # up to `occ_end`, untouched beyond. No echo: both at NO_ECHO_FREE_RANGE
        # (never occupied); no reading: both below every cell (untouched).
        free_end = np.where(
            echo, z_all - ECHO_HALF_THICKNESS, np.where(valid, NO_ECHO_FREE_RANGE, -1.0)
        ).astype(np.float32)
        occ_end = np.where(echo, z_all + ECHO_HALF_THICKNESS, free_end).astype(np.float32)
        r, s = self._cell_range, self._sonar
        # 0 free, 1 occupied, 2 untouched; one table lookup gives each entry's weight.
        zone = (r > free_end[s]).view(np.int8) + (r > occ_end[s]).view(np.int8)
        weights = self._zone_logodds[zone]
        delta = np.bincount(self._cell, weights, minlength=GRID_SIZE * GRID_SIZE)
        self.logodds += delta.reshape(GRID_SIZE, GRID_SIZE).astype(np.float32)
        np.clip(self.logodds, -LOGODDS_LIMIT, LOGODDS_LIMIT, out=self.logodds)

    def move(self, delta_pose_robot_frame: tuple[float, float, float] | np.ndarray) -> None:
        """Carry the grid with the robot by odometry.

        Args:
            delta_pose_robot_frame: ``(dx, dy, dtheta)``, the robot's new pose in
                its old frame (metres, radians). A point fixed in the world at
                ``p_old`` in the old frame is at ``R(-dtheta) (p_old - d)`` in the
                new one. Cells that come in from outside are unknown (0).
        """
        dx, dy, dtheta = (float(v) for v in delta_pose_robot_frame)
        c, s = np.cos(dtheta), np.sin(dtheta)
        old_from_new = np.array([[c, -s, dx], [s, c, dy], [0.0, 0.0, 1.0]])
        # For each destination pixel: pixel -> metric (new frame) -> old frame -> pixel.
        src_from_dst = self._pix_from_metric @ old_from_new @ self._metric_from_pix
        self.logodds = cv2.warpAffine(
            self.logodds,
            src_from_dst[:2],
            (GRID_SIZE, GRID_SIZE),
            flags=self.interpolation | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0.0,
        )

    def probability(self) -> np.ndarray:
        """(32, 32) float32 occupancy probabilities in [0, 1]; 0.5 is unknown."""
        return (1.0 / (1.0 + np.exp(-self.logodds))).astype(np.float32)

    def as_image(self) -> np.ndarray:
        """(32, 32) uint8 greyscale as in the paper: white free, black occupied, grey unknown."""
        return np.round(255.0 * (1.0 - self.probability())).astype(np.uint8)
