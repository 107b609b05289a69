"""The navigator's model of a floor plan: topology, expected features, true states.

``world_model(world, noise)`` builds a :class:`~core.nav.topology.TopologicalModel` on
``world.nodes`` (S = 4 N states, id ``node * 4 + heading``) and tabulates, for every
state, the feature the map oracle reports at the node's position facing compass
heading ``k`` (angle ``k * pi/2``): ``expected: (S, 4) int64`` in DIRECTIONS order.

``true_state(model, pose)`` maps a continuous pose to the state the robot is really
in (nearest node, heading rounded to the nearest compass direction). Only
evaluation and action-model estimation may call it; the navigator never does.
"""

from __future__ import annotations

import numpy as np

from core.nav.topology import N_HEADINGS, ActionNoise, TopologicalModel
from core.perception.oracle import oracle_features_batch
from core.world.model import World


def expected_features(world: World, model: TopologicalModel) -> np.ndarray:
    """``(S, 4)`` int64 oracle features at every (node, heading) state of ``model``."""
    heading = np.tile(np.arange(N_HEADINGS), model.n_nodes) * (np.pi / 2.0)
    xy = np.repeat(model.nodes_xy, N_HEADINGS, axis=0)
    poses = np.column_stack([xy, heading])
    return oracle_features_batch(world, poses)


def world_model(world: World, noise: ActionNoise | None = None) -> TopologicalModel:
    """The topological model of ``world`` with ``model.expected`` filled in.

    Args:
        world: the floor plan (its ``nodes`` define the states).
        noise: action outcome probabilities (default ``ActionNoise()``; estimate
            them with :func:`core.nav.executor.estimate_action_model`).

    Returns:
        ``TopologicalModel`` with ``expected: (S, 4) int64``.
    """
    model = TopologicalModel(world.nodes.xy, world.nodes.neighbors, noise)
    model.expected = expected_features(world, model)
    return model


def heading_index(theta: float) -> int:
    """Compass heading 0..3 nearest to angle ``theta`` (radians, CCW from east)."""
    return int(np.round(theta / (np.pi / 2.0))) % N_HEADINGS


def nearest_node(model: TopologicalModel, xy: np.ndarray) -> int:
    """Index of the node nearest to ``xy`` (metres)."""
    d = np.linalg.norm(model.nodes_xy - np.asarray(xy, dtype=np.float64)[None, :2], axis=1)
    return int(np.argmin(d))


def true_state(model: TopologicalModel, pose: np.ndarray) -> int:
    """State id of a pose ``(x, y, theta)``: nearest node, nearest compass heading."""
    return TopologicalModel.state_id(nearest_node(model, pose[:2]), heading_index(pose[2]))
