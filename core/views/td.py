"""TD learning with coarse coding (the paper's equation (5)) and the exploration policies.

The state is the set of *active fields*: the stored views feasible from the current pose.
Every active field is updated towards ``r + gamma * V(s')`` where ``V(s')`` is the mean of the
next state's active fields (zero after a terminal step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "TDParams",
    "epsilon_greedy",
    "epsilon_rejection",
    "greedy",
    "rejection_probabilities",
    "state_value",
    "td_update",
]


@dataclass(frozen=True)
class TDParams:
    """Learning parameters (the paper's defaults).

    alpha (learning rate) and epsilon (exploration) are multiplied by ``decay`` after each
    epoch; gamma stays fixed.
    """

    alpha: float = 0.9
    gamma: float = 0.9
    epsilon: float = 0.99
    decay: float = 0.95
    epochs: int = 50
    steps: int = 100

    def at_epoch(self, epoch: int) -> tuple[float, float]:
        """(alpha, epsilon) during epoch ``epoch`` (0-based)."""
        f = self.decay**epoch
        return self.alpha * f, self.epsilon * f


def state_value(values: np.ndarray, active: np.ndarray) -> float:
    """V(s): mean value over the active fields (0.0 when none is active).

    Args:
        values: (V,) one task's values.
        active: (n,) int view indices.
    """
    return float(values[active].mean()) if len(active) else 0.0


def td_update(
    values: np.ndarray,
    active: np.ndarray,
    reward: float,
    next_active: np.ndarray,
    alpha: float,
    gamma: float,
    terminal: bool = False,
) -> None:
    """Equation (5) in place: ``V_i <- (1 - alpha) V_i + alpha (r + gamma V(s'))`` for i active.

    Args:
        values: (V,) float64 one task's values, updated in place.
        active: (n,) int the current state's active fields.
        reward: the teacher's signal r_k.
        next_active: (m,) int the next state's active fields.
        alpha, gamma: learning rate and discount.
        terminal: the episode ended (V(s') = 0).
    """
    nxt = 0.0 if terminal or len(next_active) == 0 else values[next_active].mean()
    values[active] = (1.0 - alpha) * values[active] + alpha * (reward + gamma * nxt)


def greedy(values: np.ndarray, feasible: np.ndarray) -> int:
    """The feasible view with the highest value (the first on ties)."""
    return int(feasible[int(np.argmax(values[feasible]))])


def epsilon_rejection(
    values: np.ndarray, feasible: np.ndarray, epsilon: float, rng: np.random.Generator
) -> int:
    """The paper's epsilon-rejection policy.

    Each feasible view is rejected with probability ``epsilon``; the best remaining view is
    chosen. The paper does not say what happens when every view is rejected; here a feasible
    view is then drawn uniformly (pure exploration, which is what a high epsilon asks for).

    Args:
        values: (V,) one task's values.
        feasible: (n,) int feasible view indices, n >= 1.
        epsilon: rejection probability.
        rng: the run's generator.
    """
    kept = feasible[rng.random(len(feasible)) >= epsilon]
    if len(kept) == 0:
        return int(feasible[rng.integers(len(feasible))])
    return greedy(values, kept)


def epsilon_greedy(
    values: np.ndarray, feasible: np.ndarray, epsilon: float, rng: np.random.Generator
) -> int:
    """Epsilon-greedy baseline: with probability ``epsilon`` a uniformly drawn feasible view,
    otherwise the best one."""
    if rng.random() < epsilon:
        return int(feasible[rng.integers(len(feasible))])
    return greedy(values, feasible)


def rejection_probabilities(values: np.ndarray, epsilon: float) -> np.ndarray:
    """Analytic choice distribution of :func:`epsilon_rejection` over ``n`` distinct values.

    With the views ranked by value (best first), view of rank j (0-based) is chosen with
    ``epsilon**j * (1 - epsilon) + epsilon**n / n``.

    Returns:
        (n,) probabilities in the order of ``values``.
    """
    n = len(values)
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(-np.asarray(values), kind="stable")] = np.arange(n)
    return epsilon**rank * (1.0 - epsilon) + epsilon**n / n
