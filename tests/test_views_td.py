"""TD update (equation (5)) and the exploration policies."""

from __future__ import annotations

import numpy as np

from core.views.td import (
    TDParams,
    epsilon_greedy,
    epsilon_rejection,
    rejection_probabilities,
    td_update,
)
from core.views.values import init_values


def test_td_update_matches_hand_computation():
    v = np.array([1.0, 2.0, 3.0, 4.0])
    td_update(v, np.array([0, 1]), reward=-1.0, next_active=np.array([2, 3]), alpha=0.5, gamma=0.9)
    nxt = (3.0 + 4.0) / 2  # mean over next active fields
    assert np.allclose(
        v, [0.5 * 1 + 0.5 * (-1 + 0.9 * nxt), 0.5 * 2 + 0.5 * (-1 + 0.9 * nxt), 3.0, 4.0]
    )


def test_td_update_terminal_ignores_next():
    v = np.array([1.0, 5.0])
    td_update(v, np.array([0]), 3.0, np.array([1]), alpha=0.9, gamma=0.9, terminal=True)
    assert np.isclose(v[0], 0.1 * 1.0 + 0.9 * 3.0)
    assert v[1] == 5.0


def test_epsilon_rejection_distribution_matches_analytic():
    rng = np.random.default_rng(123)
    values = np.array([0.3, -0.2, 0.9, 0.1])
    feasible = np.arange(4)
    eps, n = 0.6, 40_000
    counts = np.bincount(
        [epsilon_rejection(values, feasible, eps, rng) for _ in range(n)], minlength=4
    )
    p = rejection_probabilities(values, eps)
    assert np.isclose(p.sum(), 1.0)
    bound = 4.0 * np.sqrt(p * (1 - p) / n)  # 4 sigma
    assert np.all(np.abs(counts / n - p) < bound)


def test_epsilon_greedy_distribution():
    rng = np.random.default_rng(5)
    values = np.array([0.0, 1.0, 0.5])
    eps, n = 0.3, 30_000
    counts = np.bincount(
        [epsilon_greedy(values, np.arange(3), eps, rng) for _ in range(n)], minlength=3
    )
    p = np.array([eps / 3, 1 - eps + eps / 3, eps / 3])
    assert np.all(np.abs(counts / n - p) < 4.0 * np.sqrt(p * (1 - p) / n))


def test_params_decay_and_init():
    a, e = TDParams().at_epoch(2)
    assert np.isclose(a, 0.9 * 0.95**2) and np.isclose(e, 0.99 * 0.95**2)
    v = init_values(3, 43, np.random.default_rng(0))
    assert v.shape == (3, 43) and np.all(np.abs(v) <= 1e-7)
