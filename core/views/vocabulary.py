"""A vocabulary of binary visual words: the scan's cheap filter.

A panorama's ORB descriptors (:func:`core.views.posediff.extract_features`) are each
assigned to the nearest of ``W`` *words* by Hamming distance; the words are ``W`` descriptors
drawn from the stored views themselves. A panorama is then a bag of words: the square roots of
its word counts times each word's inverse document frequency over the stored views
(``log((V + 1) / (df + 1))``), unit-norm. The cosine of two such vectors grows with the
distinctive features the panoramas share -- what the pose difference's feasibility mostly
rests on -- and does not depend on the headings (ORB descriptors do not see a horizontal
shift of the panorama).

Measured on the built-in map (328 capture poses with fresh headings against 43 stored views,
739 feasible pairs by the full pose difference, 2.3 per pose; recall is the fraction of the
feasible pairs among the ``k`` best-ranked views):

=================================================  ===========  ===========  =====  ===========
ranking                                            k = 4        k = 8        k = 12 k = 16
=================================================  ===========  ===========  =====  ===========
column-profile Fourier magnitudes (before)         0.39         0.55         0.67   0.72
feature matches counted (cross-checked, ~1 ms)     0.59         0.75         0.85   0.89
these words, vocabulary seeds 0-3                  0.63-0.66    0.82-0.84    0.91   0.95-0.96
=================================================  ===========  ===========  =====  ===========

Against 1,000 views at random nodes (30 poses, 9-295 feasible views each, 138 on average), 0.92
of the 8 best-ranked and 0.91 of the 16 best are feasible. Words trained by k-majority
(3 rounds) instead of drawn ranked no better (0.83 / 0.92 / 0.96 at k = 8 / 12 / 16 of 43),
nor did assigning each current feature to its 2 nearest words.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from core.views import stable
from core.views.posediff import PanoramaFeatures

__all__ = ["QUANTUM", "WORDS", "Vocabulary"]

WORDS = 1024
"""Words in the vocabulary (fewer if the stored views hold fewer descriptors). 512 ranked a
little worse (0.80 at k = 8), 2048 no better and twice as slow to assign."""


QUANTUM = 2.0**-11
"""The vectors' entries are rounded to multiples of this. They are not negative and a
vector's norm is about 1, so every partial sum of the products of two vectors is a multiple
of ``2**-22`` below 2, exact in float32: the scan's ranking is the same whatever order the
CPU's BLAS kernel sums in (a cosine moves by about 1e-3)."""


@dataclass(frozen=True)
class Vocabulary:
    """Binary visual words and their weights over a set of stored views.

    Attributes:
        right: (259, W) float32 ``[-2 words^T; 0; popcount; 0]``: a panorama's
            :meth:`~core.views.posediff.PanoramaFeatures.hamming_right` transposed,
            ``[bits, popcount, 1, 1]``, times this is each feature's Hamming distance to each
            word less the feature's own popcount (the same for all words of a feature).
        idf: (W,) float32 inverse document frequency of each word over the stored views.
    """

    right: np.ndarray
    idf: np.ndarray

    @classmethod
    def sample(
        cls,
        features: Sequence[PanoramaFeatures],
        rng: np.random.Generator,
        size: int = WORDS,
    ) -> tuple[Vocabulary, np.ndarray]:
        """Draw ``size`` words from the descriptors of ``features`` (without replacement),
        weigh them by their document frequency over the same panoramas, and give those
        panoramas' vectors (each panorama's words assigned once).

        Args:
            features: the stored views' features.
            rng: draws the words.
            size: words wanted (at most the number of descriptors; at least one word is
                kept so that every panorama has a vector, zero without descriptors).

        Returns:
            (the vocabulary, (V, W) float32 the unit vectors of ``features``, as
            :meth:`vector` gives them).
        """
        bits = [f.bits for f in features if len(f.bits)]
        if bits:
            pool = np.concatenate(bits)
            pick = rng.choice(len(pool), size=min(size, len(pool)), replace=False)
            words = pool[np.sort(pick)]
        else:
            words = np.zeros((1, 256), np.float32)
        right = np.zeros((words.shape[1] + 3, len(words)), np.float32)
        right[:-3] = -2.0 * words.T
        right[-2] = words.sum(axis=1)
        unweighted = cls(right, np.ones(len(words), np.float32))
        counts = np.zeros((len(features), len(words)), np.int64)
        for i, f in enumerate(features):
            counts[i] = np.bincount(unweighted.assign(f), minlength=len(words))
        df = (counts > 0).sum(axis=0)
        vocab = cls(right, stable.log((len(features) + 1.0) / (df + 1.0)).astype(np.float32))
        vectors = np.zeros(counts.shape, np.float32)
        for i, c in enumerate(counts):
            vectors[i] = vocab._unit(c)
        return vocab, vectors

    def __len__(self) -> int:
        return self.right.shape[1]

    def assign(self, features: PanoramaFeatures) -> np.ndarray:
        """(F,) int64 the nearest word of each feature (the first on ties)."""
        if len(features.bits) == 0:
            return np.zeros(0, np.int64)
        return np.argmin(features.hamming_right().T @ self.right, axis=1)

    def vector(self, features: PanoramaFeatures) -> np.ndarray:
        """(W,) float32 the panorama's unit bag-of-words vector (zero without features):
        square-rooted word counts times :attr:`idf`. About 2 ms for 400 features and 1024
        words."""
        return self._unit(np.bincount(self.assign(features), minlength=len(self)))

    def _unit(self, counts: np.ndarray) -> np.ndarray:
        """(W,) float32 unit ``sqrt(counts) * idf`` of (W,) word counts (zero if none),
        rounded to multiples of :data:`QUANTUM`."""
        vec = np.sqrt(counts.astype(np.float32)) * self.idf
        norm = float(np.sqrt((vec.astype(np.float64) ** 2).sum()))  # not BLAS: the same anywhere
        if norm == 0.0:
            return vec
        return (np.round(vec / norm / QUANTUM) * QUANTUM).astype(np.float32)
