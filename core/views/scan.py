"""The scan: which stored views are feasible for the current panorama (paper's equation (2)).

A bag of visual words (:mod:`core.views.vocabulary`) ranks the stored views by the distinctive
ORB features they share with the current panorama; only the best ``top_k`` are verified with
the full pose difference (:mod:`core.views.posediff`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from core.views.posediff import (
    MIN_INLIERS,
    PanoramaFeatures,
    PoseDiff,
    match_features,
    pose_from_matches,
)
from core.views.vocabulary import Vocabulary

__all__ = ["TOP_K", "StoredViewIndex", "scan"]

TOP_K = 16
"""Stored views verified by default. On the built-in map the 16 best-ranked of 43 hold 0.95
of the feasible ones, the 8 best 0.83 (:mod:`core.views.vocabulary`)."""

_NO_MATCHES = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class StoredViewIndex:
    """The stored views' features, with their bag-of-words vectors stacked for a fast filter.

    Attributes:
        features: one :class:`PanoramaFeatures` per stored view.
        vocabulary: the words drawn from these views (:class:`Vocabulary`).
        vectors: (V, W) float32 the views' unit bag-of-words vectors.
    """

    features: tuple[PanoramaFeatures, ...]
    vocabulary: Vocabulary
    vectors: np.ndarray

    @classmethod
    def build(
        cls, features: Sequence[PanoramaFeatures], rng: np.random.Generator
    ) -> StoredViewIndex:
        """Draw the vocabulary from ``features`` with ``rng`` and stack the views' vectors
        (about 2 ms per view)."""
        feats = tuple(features)
        return cls(feats, *Vocabulary.sample(feats, rng))

    def __len__(self) -> int:
        return len(self.features)

    def ranking(self, current: PanoramaFeatures) -> np.ndarray:
        """(V,) int64 the stored views, best first: by the cosine of their bag-of-words
        vectors with the current panorama's, ties in index order."""
        score = self.vectors @ self.vocabulary.vector(current)
        return np.argsort(-score, kind="stable")


def scan(
    current: PanoramaFeatures, index: StoredViewIndex, *, top_k: int = TOP_K
) -> dict[int, PoseDiff]:
    """The feasible stored views for the current panorama.

    The views are ranked by :meth:`StoredViewIndex.ranking` and only the ``top_k`` best
    are verified with the pose difference (all of them, without ranking, when ``top_k`` is
    at least their number); a candidate with fewer
    feature matches than :data:`~core.views.posediff.MIN_INLIERS` skips the feature
    geometry right after matching (it cannot be feasible by its features; the column check
    still may make it so), which gives the same feasible views, rotations and directions as
    :func:`~core.views.posediff.pose_difference`.

    Returns:
        view index -> estimate, for the feasible views only.
    """
    n = len(index)
    if n == 0:
        return {}
    cand = index.ranking(current)[:top_k] if top_k < n else np.arange(n)
    out: dict[int, PoseDiff] = {}
    if len(current.descriptors) < 2:
        return out
    for i in cand:
        view = index.features[int(i)]
        if len(view.descriptors) < 2:
            continue
        qi, ti = match_features(current, view)
        if len(qi) < MIN_INLIERS:
            qi = ti = _NO_MATCHES
        d = pose_from_matches(view, current, qi, ti)
        if d.feasible:
            out[int(i)] = d
    return out
