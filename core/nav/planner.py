"""Route planning over the node graph and action choice under a belief.

``distances_to_goal`` runs Dijkstra (edge length = Euclidean distance between node
positions, metres) backwards from the goal. ``policy`` turns that into the best
abstract action for every (node, heading) state: go forward if the neighbour ahead
lies on a shortest route, otherwise turn towards one (left/right preferred to
turn_around on ties). ``next_action`` then picks one action for the whole belief:

* ``"vote"`` (default): each state votes for its own best action with weight equal
  to its probability; the action with the most probability mass wins. Robust when
  the belief is spread over states that agree on what to do, which is common in
  corridors (the QMDP-like "voting" heuristic of Koenig & Simmons / Cassandra et al.).
* ``"most_likely"``: the best action of the single most probable state.

States at the goal node vote for ``ARRIVED``; states that cannot reach the goal do
not vote.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from core.nav.belief import most_likely
from core.nav.topology import ACTIONS, N_HEADINGS, TopologicalModel

ARRIVED: int = -1
"""Policy code: the state is at the goal node; stop."""
UNREACHABLE: int = -2
"""Policy code: no route from this state's node to the goal."""

_MIN_EDGE_M = 1e-9  # csgraph treats zero weights as missing edges
# Turn needed to face relative heading offset d = 0..3, and its tie-break cost.
_TURN_FOR_OFFSET = np.array(
    [
        ACTIONS.index("forward"),
        ACTIONS.index("turn_left"),
        ACTIONS.index("turn_around"),
        ACTIONS.index("turn_right"),
    ]
)
_TIE_BREAK = np.array([0.0, 1.0, 2.0, 1.0]) * 1e-6


def _edge_graph(model: TopologicalModel) -> sparse.csr_array:
    src, heading = np.nonzero(model.node_neighbors >= 0)
    dst = model.node_neighbors[src, heading]
    length = np.linalg.norm(model.nodes_xy[dst] - model.nodes_xy[src], axis=1)
    shape = (model.n_nodes, model.n_nodes)
    return sparse.csr_array((np.maximum(length, _MIN_EDGE_M), (src, dst)), shape=shape)


def distances_to_goal(model: TopologicalModel, goal_node: int) -> np.ndarray:
    """``(N,)`` float64 shortest route length in metres from each node to the goal (inf if none)."""
    # Distances *to* the goal are distances *from* it on the reversed graph.
    reversed_graph = _edge_graph(model).T.tocsr()
    return csgraph.dijkstra(reversed_graph, directed=True, indices=goal_node)


def shortest_route(model: TopologicalModel, start_node: int, goal_node: int) -> list[int]:
    """Node indices of a shortest route from start to goal, both included ([] if none)."""
    _, predecessors = csgraph.dijkstra(
        _edge_graph(model), directed=True, indices=start_node, return_predecessors=True
    )
    if start_node != goal_node and predecessors[goal_node] < 0:
        return []
    route = [goal_node]
    while route[-1] != start_node:
        route.append(int(predecessors[route[-1]]))
    return route[::-1]


def policy(model: TopologicalModel, goal_node: int, *, turn_cost_m: float = 0.0) -> np.ndarray:
    """Best action per state for reaching ``goal_node``.

    Args:
        model: the topology.
        goal_node: target node index.
        turn_cost_m: cost of one turn action in metres of travel (0 = shortest route).

    Returns:
        ``(S,)`` int64: an index into ACTIONS, ``ARRIVED`` or ``UNREACHABLE``.
    """
    dist = distances_to_goal(model, goal_node)
    nb = model.node_neighbors
    has = nb >= 0
    safe = np.where(has, nb, 0)
    step = np.linalg.norm(model.nodes_xy[safe] - model.nodes_xy[:, None, :], axis=2)
    via = np.where(has, step + dist[safe], np.inf)  # (N, 4) cost via compass heading k
    offsets = np.arange(N_HEADINGS)
    compass = (offsets[:, None] + offsets[None, :]) % N_HEADINGS  # [heading, rel offset]
    turn = np.where(offsets == 0, 0.0, turn_cost_m) + _TIE_BREAK
    score = via[:, compass] + turn  # (N, heading, offset)
    best_offset = np.argmin(score, axis=2)
    actions = _TURN_FOR_OFFSET[best_offset].astype(np.int64)
    actions[~np.isfinite(dist)] = UNREACHABLE
    actions[goal_node] = ARRIVED
    return actions.reshape(-1)


def next_action(
    belief: np.ndarray,
    model: TopologicalModel,
    goal_node: int,
    *,
    method: Literal["vote", "most_likely"] = "vote",
    state_policy: np.ndarray | None = None,
) -> str | None:
    """Choose the abstract action to execute now.

    Args:
        belief: ``(S,)`` float64 over states.
        model: the topology the belief lives on.
        goal_node: target node index.
        method: ``"vote"`` (probability-weighted vote) or ``"most_likely"``.
        state_policy: ``(S,)`` from ``policy`` to reuse across calls (it depends only
            on the goal); computed if None.

    Returns:
        An action name from ACTIONS, or None when the winning choice is "arrived".

    Raises:
        ValueError: no state with probability mass can reach the goal.
    """
    codes = policy(model, goal_node) if state_policy is None else state_policy
    if method == "most_likely":
        choice = int(codes[most_likely(belief)])
    elif method == "vote":
        # Shift codes by 2 so ARRIVED/UNREACHABLE become bins 1/0; drop bin 0.
        votes = np.bincount(codes + 2, weights=belief, minlength=len(ACTIONS) + 2)
        votes[UNREACHABLE + 2] = 0.0
        choice = int(np.argmax(votes)) - 2 if votes.max() > 0.0 else UNREACHABLE
    else:
        raise ValueError(f"unknown method {method!r}")
    if choice == UNREACHABLE:
        raise ValueError(f"goal node {goal_node} is unreachable from the believed state")
    return None if choice == ARRIVED else ACTIONS[choice]
