"""Topological model: transition matrices, action-noise estimation, feature tables."""

from __future__ import annotations

import numpy as np
import pytest

from core.labels import FEATURE_INDEX
from core.nav.observation import ObservationModel
from core.nav.topology import (
    ACTIONS,
    ActionNoise,
    TopologicalModel,
    estimate_action_noise,
    grid_layout,
    neighbor_features,
)

NOISE = ActionNoise(
    forward_success=0.7, forward_overshoot=0.2, forward_undershoot=0.1, turn_success=0.9
)


def _corridor(n: int) -> TopologicalModel:
    """n nodes in a line running north (node i+1 north of node i)."""
    xy, nb = grid_layout(n, 1)
    return TopologicalModel(xy, nb, NOISE)


def test_columns_are_stochastic_or_zero_where_undefined() -> None:
    xy, nb = grid_layout(4, 5)
    model = TopologicalModel(xy, nb, NOISE)
    for action in ACTIONS:
        sums = model.transition(action).sum(axis=0)
        defined = model.defined(action)
        np.testing.assert_allclose(sums[defined], 1.0)
        np.testing.assert_array_equal(sums[~defined], 0.0)
        assert model.transition(action).shape == (model.n_states, model.n_states)


def test_forward_success_overshoot_undershoot() -> None:
    model = _corridor(4)
    north = 1
    t = model.transition("forward").toarray()
    start = model.state_id(0, north)
    assert t[model.state_id(1, north), start] == pytest.approx(0.7)
    assert t[model.state_id(2, north), start] == pytest.approx(0.2)
    assert t[start, start] == pytest.approx(0.1)
    # One node before the end: no overshoot possible, that mass stops at the last node.
    near_end = model.state_id(2, north)
    assert t[model.state_id(3, north), near_end] == pytest.approx(0.9)
    # Facing the end wall, or east in a N-S corridor: undefined.
    assert t[:, model.state_id(3, north)].sum() == 0.0
    assert t[:, model.state_id(1, 0)].sum() == 0.0


def test_turns_change_heading() -> None:
    model = _corridor(2)
    s = model.state_id(1, 0)  # facing east
    left = model.transition("turn_left").toarray()[:, s]
    right = model.transition("turn_right").toarray()[:, s]
    around = model.transition("turn_around").toarray()[:, s]
    assert left[model.state_id(1, 1)] == pytest.approx(0.9)  # north
    assert right[model.state_id(1, 3)] == pytest.approx(0.9)  # south
    assert around[model.state_id(1, 2)] == pytest.approx(0.9)  # west
    assert left[s] == pytest.approx(0.1)


def test_expected_features_from_neighbour_oracle() -> None:
    model = _corridor(3)
    expected = model.expected_features(neighbor_features(model.node_neighbors))
    assert expected.shape == (12, 4)
    w, o = FEATURE_INDEX["wall"], FEATURE_INDEX["opening"]
    # Middle of a N-S corridor facing north: the paper's ideal report.
    np.testing.assert_array_equal(expected[model.state_id(1, 1)], [o, w, o, w])
    lik = ObservationModel.from_table1().likelihood([w, 3, o, w], expected)
    assert lik[model.state_id(1, 1)] == pytest.approx(0.20 * 0.05 * 0.70 * 0.75)


def test_estimate_action_noise_recovers_probabilities() -> None:
    rng = np.random.default_rng(1234)
    truth = np.array([0.15, 0.75, 0.10])  # P(achieved = 0, 1, 2)
    achieved = rng.choice(3, size=5000, p=truth)
    noise = estimate_action_noise([(1, int(k)) for k in achieved])
    got = [noise.forward_undershoot, noise.forward_success, noise.forward_overshoot]
    np.testing.assert_allclose(got, truth, atol=0.02)
    assert sum(got) == pytest.approx(1.0, abs=1e-12)


def test_estimate_action_noise_laplace_prior() -> None:
    noise = estimate_action_noise([(1, 1)] * 7)
    assert noise.forward_success == pytest.approx(8 / 10)
    assert noise.forward_overshoot == pytest.approx(1 / 10)
    assert estimate_action_noise([]).forward_success == pytest.approx(1 / 3)
    with pytest.raises(ValueError):
        estimate_action_noise([(2, 2)])
    with pytest.raises(ValueError):
        estimate_action_noise([(1, 3)])


def test_action_noise_validates() -> None:
    with pytest.raises(ValueError):
        ActionNoise(forward_success=0.9, forward_overshoot=0.2, forward_undershoot=0.0)
