"""Observation model: Table 1, eq. (3), the paper's worked example, sampling."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.labels import FEATURE_INDEX
from core.nav.observation import (
    TABLE1,
    ObservationModel,
    StateObservationModel,
    decode_features,
    encode_features,
)

W, O, D, U = (FEATURE_INDEX[f] for f in ("wall", "opening", "door", "undefined"))


def test_table1_is_the_paper_table_and_column_stochastic() -> None:
    assert TABLE1.shape == (4, 4)
    assert TABLE1[W, W] == 0.75 and TABLE1[O, W] == 0.20 and TABLE1[U, W] == 0.05
    assert TABLE1[W, O] == 0.20 and TABLE1[O, O] == 0.70 and TABLE1[U, O] == 0.10
    assert TABLE1[:, D].tolist() == [0.15, 0.15, 0.69, 0.01]
    assert TABLE1[:, U].tolist() == [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_allclose(TABLE1.sum(axis=0), 1.0)


def test_paper_worked_example() -> None:
    """N-S corridor facing north: ideal (opening, wall, opening, wall)."""
    model = ObservationModel.from_table1()
    ideal = np.array([O, W, O, W])
    actual = np.array([W, U, O, W])
    expected = 0.20 * 0.05 * 0.70 * 0.75
    assert model.probability(actual, ideal) == pytest.approx(expected, rel=1e-12)
    lik = model.likelihood(actual, ideal[None, :])
    assert lik.shape == (1,)
    assert lik[0] == pytest.approx(expected, rel=1e-12)


def test_encode_decode_roundtrip() -> None:
    every = np.array(list(itertools.product(range(4), repeat=4)))
    codes = encode_features(every)
    assert sorted(codes.tolist()) == list(range(256))
    np.testing.assert_array_equal(decode_features(codes), every)
    with pytest.raises(ValueError):
        encode_features([0, 1, 4, 0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_states=st.integers(1, 20))
def test_likelihood_matches_product_loop(seed: int, n_states: int) -> None:
    rng = np.random.default_rng(seed)
    confusion = rng.random((4, 4))
    model = ObservationModel(confusion / confusion.sum(axis=0))
    expected = rng.integers(0, 4, size=(n_states, 4))
    observation = rng.integers(0, 4, size=4)
    brute = np.ones(n_states)
    for s in range(n_states):
        for i in range(4):
            brute[s] *= model.confusion[observation[i], expected[s, i]]
    np.testing.assert_allclose(model.likelihood(observation, expected), brute, rtol=1e-12)


def test_every_state_likelihood_sums_to_one_over_observations() -> None:
    model = ObservationModel.from_table1()
    np.testing.assert_allclose(model.table.sum(axis=0), 1.0, atol=1e-12)


def test_from_confusion_normalises_and_floors() -> None:
    counts = np.array([[30, 0, 0, 0], [0, 10, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    model = ObservationModel.from_confusion(counts, floor=1e-3)
    np.testing.assert_allclose(model.confusion.sum(axis=0), 1.0)
    assert model.confusion.min() > 0.0
    assert model.table.min() > 0.0
    np.testing.assert_allclose(model.confusion[:, 2], 0.25)  # never-seen feature: uniform
    with pytest.raises(ValueError):
        ObservationModel(np.ones((4, 4)))  # columns sum to 4


def test_sample_follows_the_confusion_columns() -> None:
    model = ObservationModel.from_table1()
    rng = np.random.default_rng(7)
    truth = np.array([W, O, D, U])
    draws = np.array([model.sample(truth, rng) for _ in range(20000)])
    assert draws.min() >= 0 and draws.max() <= 3
    for i, feature in enumerate(truth):
        freq = np.bincount(draws[:, i], minlength=4) / len(draws)
        np.testing.assert_allclose(freq, TABLE1[:, feature], atol=0.015)
    again = ObservationModel.from_table1().sample(truth, np.random.default_rng(7))
    np.testing.assert_array_equal(again, draws[0])


def _random_confusion(rng: np.random.Generator) -> np.ndarray:
    confusion = rng.random((4, 4)) + 0.01
    return confusion / confusion.sum(axis=0)


def test_state_model_with_one_offset_is_eq3() -> None:
    rng = np.random.default_rng(3)
    confusion = _random_confusion(rng)
    expected = rng.integers(0, 4, size=(50, 4))
    plain = ObservationModel(confusion)
    state = StateObservationModel(confusion, expected[:, None, :])
    for reduce in ("mean", "max"):
        state = StateObservationModel(confusion, expected[:, None, :], reduce)
        for _ in range(5):
            o = rng.integers(0, 4, size=4)
            np.testing.assert_allclose(
                state.likelihood(o), plain.likelihood(o, expected), rtol=1e-12
            )


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_states=st.integers(1, 12),
    k=st.integers(1, 6),
    looks=st.integers(1, 3),
    reduce=st.sampled_from(["mean", "max"]),
)
def test_state_model_matches_brute_force_mixture(
    seed: int, n_states: int, k: int, looks: int, reduce: str
) -> None:
    """sum_k (1/K) prod_j prod_i v[o_ji, F[s,k,i]] (or max over k), by loops."""
    rng = np.random.default_rng(seed)
    confusion = _random_confusion(rng)
    features = rng.integers(0, 3, size=(n_states, k, 4))  # few values: duplicates
    observations = rng.integers(0, 4, size=(looks, 4))
    model = StateObservationModel(confusion, features, reduce)
    brute = np.zeros(n_states)
    for s in range(n_states):
        terms = []
        for kk in range(k):
            p = 1.0
            for o in observations:
                for i in range(4):
                    p *= confusion[o[i], features[s, kk, i]]
            terms.append(p)
        brute[s] = np.mean(terms) if reduce == "mean" else np.max(terms)
    codes = [int(c) for c in encode_features(observations)]
    np.testing.assert_allclose(model.joint_likelihood(codes), brute, rtol=1e-12)
    if looks == 1:
        np.testing.assert_allclose(model.likelihood(observations[0]), brute, rtol=1e-12)


def test_state_model_sums_to_one_over_observations_and_validates() -> None:
    rng = np.random.default_rng(5)
    features = rng.integers(0, 4, size=(7, 5, 4))
    model = StateObservationModel(TABLE1, features)
    total = sum(model.likelihood_coded(code) for code in range(256))
    np.testing.assert_allclose(total, 1.0, atol=1e-12)
    with pytest.raises(ValueError):
        StateObservationModel(TABLE1, features[:, :, :3])
    with pytest.raises(ValueError):
        StateObservationModel(TABLE1, features, reduce="median")
