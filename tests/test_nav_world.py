"""The navigator's model of the built-in map, the reactive layer and short navigation runs."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels import FEATURE_INDEX
from core.nav.belief import entropy
from core.nav.executor import ActionExecutor, estimate_action_model, estimate_odometry_scale
from core.nav.map_model import pose_offsets, state_poses, world_model
from core.nav.navigator import Navigator, calibrate_observations, default_observation_model
from core.nav.observation import StateObservationModel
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
    assert abs(sim.true_pose[2]) < np.deg2rad(4)  # aligned on the axis before observing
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


def test_odometry_scale_calibration_finds_the_bias(world):
    scale = estimate_odometry_scale(world, seed=0, n_trials=24)
    assert 1.005 < scale < 1.04  # the simulator's default odometry reads 2% long


def test_pose_offsets_inverts_state_poses(model):
    offsets = np.array([[0.0, 0.0, 0.0], [0.1, -0.05, 0.03], [-0.2, 0.1, -0.04]])
    poses = state_poses(model, offsets)  # (S, 3, 3)
    states, back = pose_offsets(model, poses[::97].reshape(-1, 3))
    np.testing.assert_array_equal(states, np.repeat(np.arange(model.n_states)[::97], 3))
    np.testing.assert_allclose(back, np.tile(offsets, (len(poses[::97]), 1)), atol=1e-9)


def test_calibrate_observations_oracle_is_exact_and_spread_small(world, model):
    calibration = calibrate_observations(world, model, "oracle", seed=0, n_trials=12)
    counts = calibration.confusion_counts
    assert counts.sum() == len(calibration.offsets) * 4 > 0
    assert np.count_nonzero(counts - np.diag(np.diag(counts))) == 0
    assert np.percentile(np.abs(calibration.offsets[:, 0]), 90) < 0.3
    assert set(calibration.as_dict()) >= {"confusion_counts", "mismatch_counts", "events"}


def test_short_table1_navigation_with_pose_spread(world):
    spread = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.02], [-0.08, 0.05, -0.02]])
    soft = world_model(world, ActionNoise(0.985, 0.005, 0.01, 0.99), spread)
    obs_model = default_observation_model(soft)
    assert isinstance(obs_model, StateObservationModel)
    goal = world.nodes.landmarks["3"]
    navigator = Navigator(world, soft, observations="table1", seed=2, observation_model=obs_model)
    result = navigator.run_route([goal], max_actions=30)
    assert result.success
    assert result.localization_accuracy > 0.7


def test_an_unknown_start_begins_uniform_and_observations_localise(world, model):
    navigator = Navigator(world, model, mode="pomdp", observations="oracle", seed=1)
    untouched = navigator.run_route([0], max_actions=0, initial_belief="uniform")
    assert not untouched.success
    np.testing.assert_allclose(navigator.belief, 1.0 / model.n_states)
    goal = world.nodes.landmarks["3"]
    navigator.run_route([goal], max_actions=30, initial_belief="uniform")
    assert entropy(navigator.belief) < np.log2(model.n_states) - 4  # it has localised
    with pytest.raises(ValueError, match="initial_belief"):
        navigator.run_route([goal], initial_belief="somewhere")
