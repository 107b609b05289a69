"""Belief update (eqs. 1-2) against a textbook histogram filter written with loops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import sparse

from core.nav.belief import (
    BeliefCollapse,
    correct,
    entropy,
    most_likely,
    predict,
    uniform,
    update,
    update_or_reset,
)


def _random_model(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Dense T[s, s'] with some all-zero (undefined) columns, and a likelihood."""
    dense = rng.random((n, n)) * (rng.random((n, n)) < 0.4)
    dense[:, rng.random(n) < 0.25] = 0.0  # action undefined there
    totals = dense.sum(axis=0)
    dense[:, totals > 0] /= totals[totals > 0]
    likelihood = rng.random(n) * (rng.random(n) < 0.8)
    return dense, likelihood


def _brute_force(belief: np.ndarray, dense: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
    n = len(belief)
    predicted = [0.0] * n
    for s in range(n):
        for s_prev in range(n):
            defined = any(dense[k, s_prev] > 0.0 for k in range(n))
            if defined:
                predicted[s] += dense[s, s_prev] * belief[s_prev]
    scale = sum(predicted)
    if scale == 0.0:
        raise BeliefCollapse("predict")
    predicted = [p / scale for p in predicted]
    posterior = [likelihood[s] * predicted[s] for s in range(n)]
    scale = sum(posterior)
    if scale == 0.0:
        raise BeliefCollapse("correct")
    return np.array([p / scale for p in posterior])


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12))
def test_update_matches_brute_force(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    dense, likelihood = _random_model(rng, n)
    belief = rng.random(n) * (rng.random(n) < 0.7)
    if belief.sum() == 0.0:
        belief[0] = 1.0
    belief /= belief.sum()
    before = belief.copy()
    transition = sparse.csr_array(dense)
    try:
        expected = _brute_force(belief, dense, likelihood)
    except BeliefCollapse as collapse:
        with pytest.raises(BeliefCollapse) as raised:
            update(belief, transition, likelihood)
        assert raised.value.stage == collapse.stage
        return
    got = update(belief, transition, likelihood)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert got.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_array_equal(belief, before)  # pure
    two_step = correct(predict(belief, transition), likelihood)
    np.testing.assert_allclose(two_step, expected, rtol=0, atol=1e-9)


def test_none_steps_and_purity() -> None:
    belief = np.array([0.2, 0.3, 0.5])
    same = update(belief, None, None)
    np.testing.assert_array_equal(same, belief)
    assert same is not belief
    np.testing.assert_allclose(update(belief, None, np.array([1.0, 0.0, 1.0])), [2 / 7, 0, 5 / 7])


def test_undefined_action_drops_mass_and_renormalises() -> None:
    # Forward moves 0 -> 1 and 1 -> 2; undefined in state 2 (zero column).
    transition = sparse.csr_array(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]))
    belief = np.array([0.25, 0.25, 0.5])
    np.testing.assert_allclose(predict(belief, transition), [0.0, 0.5, 0.5])
    with pytest.raises(BeliefCollapse) as raised:
        update(np.array([0.0, 0.0, 1.0]), transition, None)
    assert raised.value.stage == "predict"


def test_zero_likelihood_collapse_and_reset() -> None:
    belief = np.array([0.5, 0.5, 0.0, 0.0])
    likelihood = np.array([0.0, 0.0, 1.0, 1.0])
    with pytest.raises(BeliefCollapse) as raised:
        update(belief, None, likelihood)
    assert raised.value.stage == "correct"
    reset, collapsed = update_or_reset(belief, None, likelihood)
    assert collapsed
    np.testing.assert_allclose(reset, [0.5, 0.5, 0.0, 0.0])
    fine, collapsed = update_or_reset(belief, None, np.array([1.0, 3.0, 0.0, 0.0]))
    assert not collapsed
    np.testing.assert_allclose(fine, [0.25, 0.75, 0.0, 0.0])


@pytest.mark.parametrize("n", [1, 4, 1200])
def test_entropy_of_uniform_is_log2_n(n: int) -> None:
    assert entropy(uniform(n)) == pytest.approx(math.log2(n), abs=1e-12)


def test_entropy_and_most_likely_of_point_mass() -> None:
    belief = np.zeros(10)
    belief[7] = 1.0
    assert entropy(belief) == 0.0
    assert most_likely(belief) == 7
