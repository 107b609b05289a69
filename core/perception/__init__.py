"""Perception: the local occupancy grid from sonar, its quadrants, and the feature oracle."""

from core.perception.grid import CELL_SIZE, GRID_SIZE, OccupancyGrid
from core.perception.oracle import oracle_features, oracle_features_batch
from core.perception.quadrants import quadrants

__all__ = [
    "CELL_SIZE",
    "GRID_SIZE",
    "OccupancyGrid",
    "oracle_features",
    "oracle_features_batch",
    "quadrants",
]
