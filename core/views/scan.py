"""The scan: which stored views are feasible for the current panorama (paper's equation (2)).

A cheap rotation-invariant signature (:attr:`core.views.posediff.PanoramaFeatures.signature`)
ranks the stored views; only the best ``top_k`` are verified with the full pose difference
(:mod:`core.views.posediff`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.views.posediff import (
    MIN_INLIERS,
    PanoramaFeatures,
    PoseDiff,
    match_features,
    pose_from_matches,
)

__all__ = ["StoredViewIndex", "scan"]

_NO_MATCHES = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class StoredViewIndex:
    """The stored views' features, with their signatures stacked for a fast filter.

    Attributes:
        features: one :class:`PanoramaFeatures` per stored view.
        signatures: (V, S) float32 unit signatures.
    """

    features: tuple[PanoramaFeatures, ...]
    signatures: np.ndarray

    @classmethod
    def build(
        cls, features: list[PanoramaFeatures] | tuple[PanoramaFeatures, ...]
    ) -> StoredViewIndex:
        """Stack the signatures of ``features``."""
        feats = tuple(features)
        sig = np.stack([f.signature for f in feats]) if feats else np.zeros((0, 1), np.float32)
        return cls(feats, np.ascontiguousarray(sig, dtype=np.float32))

    def __len__(self) -> int:
        return len(self.features)


def scan(
    current: PanoramaFeatures, index: StoredViewIndex, *, top_k: int = 8
) -> dict[int, PoseDiff]:
    """The feasible stored views for the current panorama.

    The views are ranked by signature distance (one (V, S) matrix-vector product) and only
    the ``top_k`` nearest are verified with the pose difference; a candidate with fewer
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
    score = index.signatures @ current.signature
    k = min(top_k, n)
    cand = np.argpartition(-score, k - 1)[:k] if k < n else np.arange(n)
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
