"""The navigator's model of a floor plan: topology, expected features, true states.

``world_model(world, noise)`` builds a :class:`~core.nav.topology.TopologicalModel` on
``world.nodes`` (S = 4 N states, id ``node * 4 + heading``) and tabulates, for every
state, the feature the map oracle reports at the node's position facing compass
heading ``k`` (angle ``k * pi/2``): ``expected: (S, 4) int64`` in DIRECTIONS order.

``offset_features(world, model, offsets)`` softens that table: ``(S, K, 4)``, the
oracle at the poses where the robot really is when it makes an observation at a node
(``offsets`` measured from simulator runs, :func:`pose_offsets`). See
:class:`core.nav.observation.StateObservationModel`.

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


def state_poses(model: TopologicalModel, offsets: np.ndarray) -> np.ndarray:
    """``(S, K, 3)`` poses: every state's node pose displaced by each offset.

    Args:
        offsets: ``(K, 3)`` ``(along, left, dtheta)`` in the state's own frame (metres
            ahead along its heading, metres to its left, radians CCW).
    """
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    theta = (np.arange(model.n_states) % N_HEADINGS) * (np.pi / 2.0)
    xy = np.repeat(model.nodes_xy, N_HEADINGS, axis=0)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x = xy[:, :1] + off[None, :, 0] * c - off[None, :, 1] * s
    y = xy[:, 1:] + off[None, :, 0] * s + off[None, :, 1] * c
    return np.stack([x, y, theta[:, None] + off[None, :, 2]], axis=-1)


def offset_features(world: World, model: TopologicalModel, offsets: np.ndarray) -> np.ndarray:
    """``(S, K, 4)`` int64: the oracle's features of every state seen from its node pose
    displaced by each of ``offsets``.

    Args:
        offsets: ``(K, 3)`` ``(along, left, dtheta)``, e.g. a sample of
            :func:`pose_offsets` of real observation events; include ``(0, 0, 0)``
            to keep the node's own pose.
    """
    poses = state_poses(model, offsets)
    s_count, k = poses.shape[:2]
    return oracle_features_batch(world, poses.reshape(-1, 3)).reshape(s_count, k, 4)


def pose_offsets(model: TopologicalModel, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where true poses lie relative to their true states (evaluation/calibration only).

    Args:
        poses: ``(P, 3)`` true poses ``(x, y, theta)``.

    Returns:
        ``(states (P,) int64, offsets (P, 3))`` with ``offsets`` the ``(along, left,
        dtheta)`` of each pose from its nearest node, in the frame of its nearest
        compass heading.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    d = np.linalg.norm(poses[:, None, :2] - model.nodes_xy[None], axis=2)
    node = np.argmin(d, axis=1)
    heading = np.round(poses[:, 2] / (np.pi / 2.0)).astype(np.int64) % N_HEADINGS
    theta = heading * (np.pi / 2.0)
    rel = poses[:, :2] - model.nodes_xy[node]
    along = rel[:, 0] * np.cos(theta) + rel[:, 1] * np.sin(theta)
    left = -rel[:, 0] * np.sin(theta) + rel[:, 1] * np.cos(theta)
    dtheta = np.arctan2(np.sin(poses[:, 2] - theta), np.cos(poses[:, 2] - theta))
    return node * N_HEADINGS + heading, np.column_stack([along, left, dtheta])


def world_model(
    world: World, noise: ActionNoise | None = None, offsets: np.ndarray | None = None
) -> TopologicalModel:
    """The topological model of ``world`` with ``model.expected`` filled in.

    Args:
        world: the floor plan (its ``nodes`` define the states).
        noise: action outcome probabilities (default ``ActionNoise()``; estimate
            them with :func:`core.nav.executor.estimate_action_model`).
        offsets: ``(K, 3)`` pose spread at observation events; when given,
            ``model.offset_features`` is filled by :func:`offset_features`.

    Returns:
        ``TopologicalModel`` with ``expected: (S, 4) int64`` (and ``offset_features``).
    """
    model = TopologicalModel(world.nodes.xy, world.nodes.neighbors, noise)
    model.expected = expected_features(world, model)
    if offsets is not None:
        model.offset_features = offset_features(world, model, offsets)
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
