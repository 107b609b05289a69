"""Topological state space and noisy abstract actions for the belief filter.

The map is a graph of N nodes (``nodes_xy: (N, 2) float metres``) whose adjacency
is ``node_neighbors: (N, 4) int``: the node reached by moving in compass heading
``k`` (0 = east, 1 = north, 2 = west, 3 = south; counter-clockwise), ``-1`` where
there is none. A state is a (node, heading) pair with id ``node * 4 + heading``;
heading ``k`` means the robot faces compass direction ``k``. So S = 4 N.

Relative sensor direction ``d`` (``core.labels.DIRECTIONS``: front, left, back,
right = 0..3, counter-clockwise) of a robot facing ``h`` looks along compass
direction ``(h + d) % 4``.

Abstract actions (``ACTIONS``) and their noise (``ActionNoise``):

* forward: to the neighbour ahead with ``forward_success``, two nodes ahead with
  ``forward_overshoot`` (if that node does not exist the robot stops at the first
  one: the overshoot mass joins success), stay with ``forward_undershoot``.
  Undefined (all-zero column) where there is no neighbour ahead.
* turn_left / turn_right / turn_around: heading +1 / -1 / +2 (mod 4) with
  ``turn_success``; otherwise the turn fails and the heading is unchanged.

Each transition matrix is an ``(S, S)`` CSR with ``T[s, s'] = P(s | s', a)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy import sparse

if TYPE_CHECKING:
    from core.world.model import World

ACTIONS: tuple[str, ...] = ("forward", "turn_left", "turn_right", "turn_around")
"""Abstract actions, in index order 0..3."""
ACTION_INDEX: dict[str, int] = {name: i for i, name in enumerate(ACTIONS)}
N_HEADINGS: int = 4
_TURN_OFFSETS: dict[str, int] = {"turn_left": 1, "turn_right": -1, "turn_around": 2}


@dataclass(frozen=True)
class ActionNoise:
    """Outcome probabilities of the abstract actions (estimate with simulator runs)."""

    forward_success: float = 0.8  # P(reach the next node)
    forward_overshoot: float = 0.1  # P(go one node too far)
    forward_undershoot: float = 0.1  # P(stay at the current node)
    turn_success: float = 0.95  # P(the turn happens); otherwise the heading is kept

    def __post_init__(self) -> None:
        probs = (
            self.forward_success,
            self.forward_overshoot,
            self.forward_undershoot,
            self.turn_success,
        )
        if any(not 0.0 <= p <= 1.0 for p in probs):
            raise ValueError(f"probabilities must lie in [0, 1]: {self}")
        forward_total = self.forward_success + self.forward_overshoot + self.forward_undershoot
        if abs(forward_total - 1.0) > 1e-9:
            raise ValueError(f"forward probabilities must sum to 1, got {forward_total}")


def estimate_action_noise(
    outcomes: Sequence[tuple[int, int]],
    *,
    prior_count: float = 1.0,
    turn_success: float = ActionNoise.turn_success,
) -> ActionNoise:
    """Estimate the forward-action noise from observed outcomes.

    With counts ``n_k`` of achieved steps ``k`` in {0, 1, 2} out of ``n`` single-step
    moves, a symmetric Dirichlet (Laplace, ``prior_count = 1``) prior gives the
    posterior-mean estimate ``p_k = (n_k + prior_count) / (n + 3 * prior_count)``;
    ``prior_count = 0`` is the plain maximum-likelihood ``n_k / n``. The prior keeps
    unseen outcomes (often overshoot) possible, so the filter never rules them out.

    Args:
        outcomes: ``(intended_steps, achieved_steps)`` pairs; intended must be 1 and
            achieved in {0, 1, 2}.
        prior_count: pseudo-count added to each outcome, ``>= 0``.
        turn_success: carried into the result unchanged.

    Returns:
        ``ActionNoise`` with ``forward_undershoot = p_0``, ``forward_success = p_1``,
        ``forward_overshoot = p_2``.
    """
    if prior_count < 0.0:
        raise ValueError("prior_count must be >= 0")
    counts = np.zeros(3, dtype=np.float64)
    for intended, achieved in outcomes:
        if intended != 1:
            raise ValueError(f"only single-step moves are modelled, got intended={intended}")
        if achieved not in (0, 1, 2):
            raise ValueError(f"achieved steps must be 0, 1 or 2, got {achieved}")
        counts[achieved] += 1.0
    total = counts.sum() + 3.0 * prior_count
    if total <= 0.0:
        raise ValueError("no outcomes and no prior: nothing to estimate")
    p = (counts + prior_count) / total
    # Let success absorb the rounding so that the three sum to exactly 1.
    return ActionNoise(
        forward_success=1.0 - p[0] - p[2],
        forward_overshoot=float(p[2]),
        forward_undershoot=float(p[0]),
        turn_success=turn_success,
    )


def grid_layout(rows: int, cols: int, spacing_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A full rectangular grid graph, for tests and benchmarks.

    Node ``r * cols + c`` sits at ``(c * spacing_m, r * spacing_m)``; north is +y.

    Returns:
        ``nodes_xy: (rows*cols, 2) float64 metres``, ``node_neighbors: (rows*cols, 4) int64``.
    """
    r, c = np.divmod(np.arange(rows * cols), cols)
    nodes_xy = np.stack([c * spacing_m, r * spacing_m], axis=1).astype(np.float64)
    idx = np.arange(rows * cols)
    neighbors = np.full((rows * cols, 4), -1, dtype=np.int64)
    neighbors[:, 0] = np.where(c + 1 < cols, idx + 1, -1)  # east
    neighbors[:, 1] = np.where(r + 1 < rows, idx + cols, -1)  # north
    neighbors[:, 2] = np.where(c > 0, idx - 1, -1)  # west
    neighbors[:, 3] = np.where(r > 0, idx - cols, -1)  # south
    return nodes_xy, neighbors


def neighbor_features(node_neighbors: np.ndarray) -> Callable[[int, int], np.ndarray]:
    """A simple feature oracle: opening where a neighbour exists, wall elsewhere.

    Returns:
        ``feature_fn(node, heading) -> (4,) int`` in DIRECTIONS order (FEATURES
        indices: wall = 0, opening = 1).
    """
    offsets = np.arange(N_HEADINGS)

    def feature_fn(node: int, heading: int) -> np.ndarray:
        compass = (heading + offsets) % N_HEADINGS
        return (node_neighbors[node, compass] >= 0).astype(np.int64)

    return feature_fn


class TopologicalModel:
    """States (node, heading) of a node graph and their per-action transitions.

    Args:
        nodes_xy: ``(N, 2)`` float node positions, metres.
        node_neighbors: ``(N, 4)`` int, neighbour per compass heading, -1 if none.
        noise: action outcome probabilities.

    Attributes:
        n_nodes, n_states: N and S = 4 N.
        transitions: dict action name -> ``(S, S)`` CSR ``T[s, s'] = P(s | s', a)``.
    """

    def __init__(
        self,
        nodes_xy: npt.ArrayLike,
        node_neighbors: npt.ArrayLike,
        noise: ActionNoise | None = None,
    ) -> None:
        self.nodes_xy = np.asarray(nodes_xy, dtype=np.float64)
        self.node_neighbors = np.asarray(node_neighbors, dtype=np.int64)
        n = self.node_neighbors.shape[0]
        if self.node_neighbors.shape != (n, N_HEADINGS) or self.nodes_xy.shape != (n, 2):
            raise ValueError("need nodes_xy (N, 2) and node_neighbors (N, 4)")
        if n and (self.node_neighbors.min() < -1 or self.node_neighbors.max() >= n):
            raise ValueError("node_neighbors entries must be -1 or a node index")
        self.noise = noise if noise is not None else ActionNoise()
        self.expected: np.ndarray | None = None  # (S, 4) expected features, if tabulated
        # (S, K, 4) expected features from K measured pose offsets about each node
        self.offset_features: np.ndarray | None = None
        self.n_nodes: int = n
        self.n_states: int = n * N_HEADINGS
        self.transitions: dict[str, sparse.csr_array] = {
            "forward": self._forward_matrix(),
            **{name: self._turn_matrix(k) for name, k in _TURN_OFFSETS.items()},
        }

    @classmethod
    def from_world(cls, world: World, noise: ActionNoise | None = None) -> TopologicalModel:
        """The model on ``world.nodes``, with ``expected: (S, 4)`` oracle features set.

        See :func:`core.nav.map_model.world_model`.
        """
        from core.nav.map_model import world_model

        return world_model(world, noise)

    # --- state ids -------------------------------------------------------------
    @staticmethod
    def state_id(node: int, heading: int) -> int:
        """State id of (node, heading): ``node * 4 + heading``."""
        return node * N_HEADINGS + heading

    @staticmethod
    def node_of(state: int) -> int:
        return state // N_HEADINGS

    @staticmethod
    def heading_of(state: int) -> int:
        return state % N_HEADINGS

    def transition(self, action: str) -> sparse.csr_array:
        """``(S, S)`` CSR for an action name in ACTIONS."""
        return self.transitions[action]

    def defined(self, action: str) -> np.ndarray:
        """``(S,)`` bool: where the action is defined (its column is non-zero)."""
        if action != "forward":
            return np.ones(self.n_states, dtype=bool)
        return (self.node_neighbors >= 0).reshape(-1)

    def expected_features(self, feature_fn: Callable[[int, int], npt.ArrayLike]) -> np.ndarray:
        """Tabulate the map oracle: ``(S, 4)`` int64 expected feature per direction.

        Args:
            feature_fn: ``feature_fn(node_index, heading) -> (4,) int`` features in
                DIRECTIONS order for a robot at that node facing that heading.
        """
        expected = np.empty((self.n_states, 4), dtype=np.int64)
        for node in range(self.n_nodes):  # build-time only; the filter never loops
            for heading in range(N_HEADINGS):
                expected[self.state_id(node, heading)] = feature_fn(node, heading)
        return expected

    # --- transition matrices -----------------------------------------------------
    def _forward_matrix(self) -> sparse.csr_array:
        noise, s_count = self.noise, self.n_states
        heading = np.tile(np.arange(N_HEADINGS), self.n_nodes)
        node = np.repeat(np.arange(self.n_nodes), N_HEADINGS)
        source = np.arange(s_count)
        ahead = self.node_neighbors[node, heading]
        ok = ahead >= 0
        ahead2 = np.where(ok, self.node_neighbors[np.maximum(ahead, 0), heading], -1)
        over = ok & (ahead2 >= 0)
        # Where two ahead does not exist the robot stops at the first node.
        p_one = noise.forward_success + np.where(over, 0.0, noise.forward_overshoot)
        one_ahead = ahead[ok] * N_HEADINGS + heading[ok]
        two_ahead = ahead2[over] * N_HEADINGS + heading[over]
        rows = np.concatenate([source[ok], one_ahead, two_ahead])
        cols = np.concatenate([source[ok], source[ok], source[over]])
        vals = np.concatenate(
            [
                np.full(ok.sum(), noise.forward_undershoot),
                p_one[ok],
                np.full(over.sum(), noise.forward_overshoot),
            ]
        )
        return self._csr(rows, cols, vals)

    def _turn_matrix(self, offset: int) -> sparse.csr_array:
        source = np.arange(self.n_states)
        turned = (source // N_HEADINGS) * N_HEADINGS + (source + offset) % N_HEADINGS
        rows = np.concatenate([turned, source])
        cols = np.concatenate([source, source])
        p = self.noise.turn_success
        vals = np.concatenate([np.full(self.n_states, p), np.full(self.n_states, 1.0 - p)])
        return self._csr(rows, cols, vals)

    def _csr(self, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray) -> sparse.csr_array:
        keep = vals > 0.0  # no explicit zeros: keeps matvecs short
        shape = (self.n_states, self.n_states)
        matrix = sparse.coo_array((vals[keep], (rows[keep], cols[keep])), shape=shape).tocsr()
        matrix.sum_duplicates()
        return matrix
