"""Planner: routes on a grid and reaching a goal by following next_action."""

from __future__ import annotations

import numpy as np
import pytest

from core.nav.belief import update
from core.nav.planner import (
    ARRIVED,
    UNREACHABLE,
    distances_to_goal,
    next_action,
    policy,
    shortest_route,
)
from core.nav.topology import ActionNoise, TopologicalModel, grid_layout

EXACT = ActionNoise(
    forward_success=1.0, forward_overshoot=0.0, forward_undershoot=0.0, turn_success=1.0
)


def test_shortest_route_and_distances() -> None:
    xy, nb = grid_layout(3, 4)
    model = TopologicalModel(xy, nb, EXACT)
    route = shortest_route(model, 0, 11)
    assert route[0] == 0 and route[-1] == 11 and len(route) == 6
    for a, b in zip(route, route[1:], strict=False):
        assert b in nb[a]
    assert distances_to_goal(model, 11)[0] == pytest.approx(5.0)


@pytest.mark.parametrize("method", ["vote", "most_likely"])
def test_following_next_action_reaches_goal(method: str) -> None:
    xy, nb = grid_layout(4, 5)
    model = TopologicalModel(xy, nb, EXACT)
    goal = 19
    start = model.state_id(0, 2)  # south-west corner, facing west (a wall)
    belief = np.zeros(model.n_states)
    belief[start] = 1.0
    codes = policy(model, goal)
    for _ in range(30):
        action = next_action(belief, model, goal, method=method, state_policy=codes)
        if action is None:
            break
        belief = update(belief, model.transition(action), None)
    assert action is None
    assert model.node_of(int(np.argmax(belief))) == goal


def test_vote_follows_probability_mass() -> None:
    xy, nb = grid_layout(1, 5)  # an east-west corridor
    model = TopologicalModel(xy, nb, EXACT)
    belief = np.zeros(model.n_states)
    belief[model.state_id(1, 0)] = 0.3  # facing east: forward
    belief[model.state_id(2, 0)] = 0.3  # facing east: forward
    belief[model.state_id(3, 2)] = 0.4  # facing west: turn around
    assert next_action(belief, model, 4, method="vote") == "forward"
    assert next_action(belief, model, 4, method="most_likely") == "turn_around"


def test_unreachable_goal_raises() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    nb = np.array([[1, -1, -1, -1], [-1, -1, 0, -1], [-1, -1, -1, -1]])
    model = TopologicalModel(xy, nb, EXACT)
    codes = policy(model, 2)
    assert set(codes[:8].tolist()) == {UNREACHABLE}
    assert set(codes[8:].tolist()) == {ARRIVED}
    belief = np.zeros(model.n_states)
    belief[0] = 1.0
    with pytest.raises(ValueError, match="unreachable"):
        next_action(belief, model, 2)
