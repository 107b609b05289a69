"""The navigator's model of the built-in map, the reactive layer and short navigation runs."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels import FEATURE_INDEX
from core.nav.executor import ActionExecutor, estimate_action_model
from core.nav.navigator import Navigator
from core.nav.topology import ActionNoise, TopologicalModel
from core.sim.env import PavlovSim
from core.world import load_world


@pytest.fixture(scope="module")
def world():
    return load_world()


@pytest.fixture(scope="module")
def model(world):
    return TopologicalModel.from_world(world, ActionNoise(0.97, 0.01, 0.02, 0.98))


def test_from_world_state_count_and_node1_features(world, model):
    assert model.n_states == 4 * len(world.nodes) == 1312
    node1 = world.nodes.landmarks["1"]
    f = FEATURE_INDEX
    east = model.expected[model.state_id(node1, 0)]
    assert east.tolist() == [f["opening"], f["wall"], f["opening"], f["wall"]]
    assert model.expected.shape == (1312, 4)


def test_forward_reaches_next_node_and_turn_turns(world):
    sim = PavlovSim(world)
    obs, _ = sim.reset(seed=3, options={"start": "home"})
    executor = ActionExecutor(sim, obs)
    for _ in range(3):
        executor.execute("forward")
    assert np.allclose(sim.true_pose[:2], (13.0, 4.0), atol=0.3)
    executor.execute("turn_left")
    assert abs(sim.true_pose[2] - np.pi / 2) < np.deg2rad(5)


def test_action_model_estimate_in_band(world):
    noise = estimate_action_model(world, seed=0, n_trials=30)
    total = noise.forward_success + noise.forward_overshoot + noise.forward_undershoot
    assert total == pytest.approx(1.0)
    assert 0.8 <= noise.forward_success <= 1.0
    assert 0.5 < noise.turn_success <= 1.0


def test_short_navigation_reaches_goal(world, model):
    goal = world.nodes.landmarks["3"]
    navigator = Navigator(world, model, mode="pomdp", observations="oracle", seed=1)
    result = navigator.run_route([goal], max_actions=30)
    assert result.success
    assert result.arrivals[0]["error_m"] < 0.5
    assert result.localization_accuracy > 0.7


def test_detector_without_checkpoint_errors(world, model):
    with pytest.raises(ValueError, match="checkpoint"):
        Navigator(world, model, observations="detector")
