"""Belief-state (histogram) filter over discrete navigation states, paper eqs. (1)-(2).

A belief is an ``(S,)`` float64 probability vector over states. After an abstract
action ``a`` with transition matrix ``T[s, s'] = P(s | s', a)`` (column = where the
robot was, row = where it is now)::

    alpha_post(s) = 1/scale * sum_{s' : a in A(s')} P(s | s', a) alpha_prior(s')   (1)

and after an abstract observation ``o`` with likelihood ``L[s] = O(o | s)``::

    alpha_post(s) = 1/scale * O(o | s) alpha_prior(s)                                (2)

``scale`` makes the result sum to 1. An action undefined in state ``s'`` (e.g.
forward while facing a wall) has an all-zero column ``T[:, s']``, so the mass in
``s'`` is dropped by (1) and the rest renormalised -- that is why the paper
normalises after the action too.

Since both steps are linear before normalisation, ``update`` multiplies through and
normalises once; the result equals normalising after (1) and again after (2).

Collapse: if (1) drops all the mass, or the likelihood is zero on every state that
still has mass, there is nothing to normalise. ``update``/``predict``/``correct``
raise ``BeliefCollapse``; ``update_or_reset`` instead returns a uniform belief over
the support of the *previous* belief (where the robot could have been) and a flag, so
a caller in a control loop can keep going and let later observations re-localise.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse

Transition = sparse.csr_array | sparse.csr_matrix


class BeliefCollapse(ValueError):
    """No probability mass survived an update (all states ruled out).

    Attributes:
        stage: ``"predict"`` (action undefined everywhere the belief had mass) or
            ``"correct"`` (the observation has zero likelihood on the whole support).
    """

    def __init__(self, stage: str) -> None:
        self.stage = stage
        reason = {
            "predict": "the action is undefined in every state the belief allows",
            "correct": "the observation has zero likelihood in every state the belief allows",
        }.get(stage, stage)
        super().__init__(f"belief collapsed at {stage}: {reason}")


def _normalise(unnormalised: np.ndarray, stage: str) -> np.ndarray:
    total = float(unnormalised.sum())
    if not (total > 0.0 and math.isfinite(total)):
        raise BeliefCollapse(stage)
    unnormalised /= total
    return unnormalised


def predict(belief: np.ndarray, transition: Transition) -> np.ndarray:
    """Eq. (1): push the belief through an action.

    Args:
        belief: ``(S,)`` float64, sums to 1.
        transition: ``(S, S)`` CSR, ``T[s, s'] = P(s | s', a)``; zero column where
            the action is undefined.

    Returns:
        New ``(S,)`` float64 belief (the input is not modified).

    Raises:
        BeliefCollapse: the action is undefined on the whole support.
    """
    return _normalise(np.asarray(transition @ belief, dtype=np.float64), "predict")


def correct(belief: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
    """Eq. (2): weight the belief by ``O(o|s)`` and renormalise.

    Args:
        belief: ``(S,)`` float64.
        likelihood: ``(S,)`` float64, ``O(o|s) >= 0``.

    Returns:
        New ``(S,)`` float64 belief.

    Raises:
        BeliefCollapse: the likelihood is zero on the whole support.
    """
    return _normalise(likelihood * belief, "correct")


def update(
    belief: np.ndarray,
    transition: Transition | None,
    likelihood: np.ndarray | None,
) -> np.ndarray:
    """Eq. (1) then eq. (2); either step is skipped when its argument is None.

    Args:
        belief: ``(S,)`` float64 prior, sums to 1.
        transition: ``(S, S)`` CSR ``T[s, s'] = P(s | s', a)`` or None (no action).
        likelihood: ``(S,)`` float64 ``O(o|s)`` or None (no observation).

    Returns:
        New ``(S,)`` float64 posterior summing to 1 (pure: inputs are not modified).

    Raises:
        BeliefCollapse: with ``stage`` naming the step that removed all mass.
    """
    posterior = belief if transition is None else transition @ belief
    if likelihood is not None:
        posterior = likelihood * posterior
    elif posterior is belief:
        posterior = belief.copy()
    total = float(posterior.sum())
    if not (total > 0.0 and math.isfinite(total)):
        # Only on failure: find out which step lost the mass, for the message.
        lost_in_predict = transition is not None and not (transition @ belief).sum() > 0.0
        raise BeliefCollapse("predict" if lost_in_predict else "correct")
    posterior /= total
    return posterior


def update_or_reset(
    belief: np.ndarray,
    transition: Transition | None,
    likelihood: np.ndarray | None,
) -> tuple[np.ndarray, bool]:
    """``update``, but on collapse return a reset belief instead of raising.

    The reset is uniform over the support of the previous belief (``belief > 0``):
    the robot is somewhere it could have been, with no preference.

    Returns:
        ``(posterior (S,), collapsed)``; ``collapsed`` is True when reset.
    """
    try:
        return update(belief, transition, likelihood), False
    except BeliefCollapse:
        support = belief > 0.0
        if not support.any():
            support = np.ones_like(support)
        reset = support.astype(np.float64)
        reset /= reset.sum()
        return reset, True


def uniform(n_states: int) -> np.ndarray:
    """``(n_states,)`` uniform belief."""
    return np.full(n_states, 1.0 / n_states)


def entropy(belief: np.ndarray) -> float:
    """Shannon entropy in bits, ``-sum_s p log2 p`` (0 log 0 = 0)."""
    p = belief[belief > 0.0]
    return float(-(p * np.log2(p)).sum())


def most_likely(belief: np.ndarray) -> int:
    """Index of the most probable state (the first one on ties)."""
    return int(np.argmax(belief))
