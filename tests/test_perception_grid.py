"""The local occupancy grid: inverse sensor model and odometry motion."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.perception.grid import (
    CELL_SIZE,
    GRID_SIZE,
    L_FREE,
    L_OCC,
    LOGODDS_LIMIT,
    NO_ECHO_FREE_RANGE,
    OccupancyGrid,
    cell_centres,
    sonar_cone_cells,
)
from core.sim.sonar import SonarConfig, SonarRing
from core.world import load_world

NO_READING = np.float32(np.nan)


def test_cell_centres_follow_the_documented_convention():
    centres = cell_centres()
    assert centres.shape == (GRID_SIZE, GRID_SIZE, 2)
    np.testing.assert_allclose(centres[0, 0], [3.1, 3.1])  # front-left corner
    np.testing.assert_allclose(centres[31, 31], [-3.1, -3.1])  # back-right corner
    np.testing.assert_allclose(centres[15, 16], [0.1, -0.1])  # just ahead, right of the robot


def test_single_echo_on_sonar_0_frees_the_beam_and_marks_the_echo():
    grid = OccupancyGrid()
    ranges = np.full(16, NO_READING, dtype=np.float32)
    ranges[0] = 2.0  # echo 2.0 m from the transducer at x = 0.25, so at x = 2.25
    grid.integrate(ranges)
    column = grid.logodds[:, 15:17]  # the two columns along +x (y = +-0.1 m)
    # Rows 6..13 have centres at x = 1.9 .. 0.5: between the sensor and the echo.
    np.testing.assert_allclose(column[6:14], L_FREE)
    # Row 4 (x = 2.3) is at the echo.
    np.testing.assert_allclose(column[4], L_OCC)
    # Beyond the echo (x >= 2.5) nothing is known.
    np.testing.assert_array_equal(column[0:4], 0.0)
    # Only sonar 0's cone is touched: nothing behind the robot or to its sides.
    assert np.all(grid.logodds[16:] == 0.0)
    assert np.all(grid.logodds[:, :8] == 0.0) and np.all(grid.logodds[:, 24:] == 0.0)


def test_max_range_reading_marks_nothing_occupied():
    config = SonarConfig()
    grid = OccupancyGrid(config)
    for value in (config.max_range, np.inf, 9.0):
        grid.integrate(np.full(16, value, dtype=np.float32))
    assert grid.logodds.max() == 0.0
    assert grid.logodds.min() < 0.0  # the cones are freed up to NO_ECHO_FREE_RANGE
    far = np.linalg.norm(cell_centres(), axis=-1) > NO_ECHO_FREE_RANGE + config.mount_radius + 0.2
    assert np.all(grid.logodds[far] == 0.0)


def test_cone_tables_cover_the_ring():
    config = SonarConfig()
    cell, cell_range, sonar = sonar_cone_cells(config)
    assert cell.shape == cell_range.shape == sonar.shape
    assert set(np.unique(sonar).tolist()) == set(range(config.count))
    assert cell_range.min() >= config.min_range
    covered = np.zeros(GRID_SIZE * GRID_SIZE, dtype=bool)
    covered[cell] = True
    # Only the cells under the robot's body are outside every cone.
    body = np.linalg.norm(cell_centres().reshape(-1, 2), axis=1) < config.mount_radius + 0.2
    assert np.all(covered[~body])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 8.0), min_size=16, max_size=16), min_size=1, max_size=12))
def test_logodds_stay_bounded_and_occupancy_needs_an_echo(scans):
    config = SonarConfig()
    grid = OccupancyGrid(config)
    cell, _, sonar = sonar_cone_cells(config)
    echoed_cells = np.zeros(GRID_SIZE * GRID_SIZE, dtype=bool)
    for scan in scans:
        ranges = np.asarray(scan, dtype=np.float32)
        grid.integrate(ranges)
        echoed_cells[cell[ranges[sonar] < config.max_range]] = True
    assert np.all(np.abs(grid.logodds) <= LOGODDS_LIMIT + 1e-6)
    assert not np.any(grid.logodds.reshape(-1)[~echoed_cells] > 0.0)
    p = grid.probability()
    assert p.shape == (32, 32) and np.all((p >= 0.0) & (p <= 1.0))


def _one_cell(r: int, c: int) -> OccupancyGrid:
    grid = OccupancyGrid()
    grid.logodds[r, c] = 2.0
    return grid


def test_forward_translation_shifts_cells_backwards():
    grid = _one_cell(10, 20)
    grid.move((2 * CELL_SIZE, 0.0, 0.0))  # drive 0.4 m forward
    assert np.unravel_index(np.argmax(grid.logodds), grid.logodds.shape) == (12, 20)
    assert np.isclose(grid.logodds[12, 20], 2.0, atol=1e-4)
    assert np.isclose(grid.logodds.sum(), 2.0, atol=1e-4)


def test_sideways_translation_shifts_cells_across():
    grid = _one_cell(10, 20)
    grid.move((-CELL_SIZE, 3 * CELL_SIZE, 0.0))  # back 0.2 m, left 0.6 m
    assert np.unravel_index(np.argmax(grid.logodds), grid.logodds.shape) == (9, 23)
    assert np.isclose(grid.logodds[9, 23], 2.0, atol=1e-4)


def test_turning_left_by_90_degrees_rotates_the_grid_clockwise():
    rng = np.random.default_rng(0)
    grid = OccupancyGrid()
    grid.logodds[:] = rng.uniform(-3, 3, (32, 32)).astype(np.float32)
    before = grid.logodds.copy()
    grid.move((0.0, 0.0, np.pi / 2))
    # What was ahead is now on the robot's right.
    np.testing.assert_allclose(grid.logodds, np.rot90(before, k=-1), atol=1e-4)


def test_moving_out_of_the_grid_leaves_it_unknown_and_round_trips_keep_cells():
    grid = _one_cell(10, 20)
    grid.move((0.6, -0.4, 0.0))
    grid.move((-0.6, 0.4, 0.0))
    assert np.isclose(grid.logodds[10, 20], 2.0, atol=1e-4)
    grid.move((10.0, 0.0, 0.0))
    assert np.all(grid.logodds == 0.0)
    grid.logodds[3, 3] = 1.0
    grid.reset()
    assert np.all(grid.logodds == 0.0)


def test_simulated_scan_in_the_corridor_shows_the_side_walls():
    world = load_world()
    ring = SonarRing(world.segments)
    grid = OccupancyGrid(ring.config)
    grid.integrate(ring.scan(np.array([10.0, 4.0, 0.0]), rng=None).ranges)
    # The south corridor is 2 m wide: walls 1 m to the left and right (cells 10-11, 20-21).
    assert np.all(grid.logodds[15:17, 10:12] > 0.0)
    assert np.all(grid.logodds[15:17, 20:22] > 0.0)
    assert np.all(grid.logodds[15:17, 12:14] < 0.0)  # free between robot and left wall
    image = grid.as_image()
    assert image.dtype == np.uint8 and image[15, 10] < 128 < image[15, 13]
