"""The abstract observation model of the paper's section 2.3 (eq. 3, Table 1).

Four virtual sensors (front, left, back, right; ``core.labels.DIRECTIONS`` order)
each report one of ``core.labels.FEATURES`` (wall, opening, door, undefined). An
abstract observation is the 4-vector of those reports, so there are 4**4 = 256 of
them. Given the feature a state *should* show in each direction, the sensors are
assumed independent (eq. 3)::

    O(o | s) = prod_i v[o_i, expected(s)_i]

where ``v[percept, true_feature]`` is a column-stochastic confusion matrix.

Because a state enters O(o|s) only through its expected-feature 4-vector, and there
are only 256 such vectors too, the model precomputes one (256 observations x 256
expected combinations) table once (65,536 floats, 512 KiB). A state table is then
encoded once as ``expected_codes: (S,) int``, and the likelihood of an observation
over all S states is one row pick plus one gather -- no loop over states and no
(256, S) table, which would cost 245 MB at S = 120,000.

Feature 4-vectors are encoded base 4 with the front sensor most significant:
``code = f[0]*64 + f[1]*16 + f[2]*4 + f[3]``.

``StateObservationModel`` generalises eq. (3) to an uncertain expected feature: where
the robot really stands at an observation event is spread around the node (a few
centimetres along and across the corridor, a degree or two of heading), and near a
threshold of the map oracle (a wall 2.0 m ahead, the corner of a side opening) the
features true *there* differ from the ones true at the node's exact position. With
``F[s, k]`` the expected 4-vector of state ``s`` seen from the node pose displaced by
offset ``k`` of a measured sample (:func:`core.nav.map_model.offset_features`)::

    O(o | s) = sum_k w_k prod_i v[o_i, F[s, k]_i]        ("mean": the pose marginal)
    O(o | s) = max_k prod_i v[o_i, F[s, k]_i]            ("max": profile likelihood)

both equal to eq. (3) when every offset shows the same features. The (s, k) pairs are
deduplicated to the few distinct 4-vectors each state shows, so a likelihood is one
gather of the 256 x 256 table plus one segment sum (or max) -- no loop over states.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from core.labels import FEATURES

N_FEATURES: int = len(FEATURES)
N_SENSORS: int = 4
N_OBSERVATIONS: int = N_FEATURES**N_SENSORS  # 256
_CODE_WEIGHTS = np.array([64, 16, 4, 1], dtype=np.int64)

TABLE1: np.ndarray = np.array(
    [
        # true: wall  opening door  undefined      percept:
        [0.75, 0.20, 0.15, 0.00],  # wall
        [0.20, 0.70, 0.15, 0.00],  # opening
        [0.00, 0.00, 0.69, 0.00],  # door
        [0.05, 0.10, 0.01, 1.00],  # undefined
    ],
    dtype=np.float64,
)
"""Table 1 of the paper: ``TABLE1[percept, true_feature]``, both in FEATURES order.

Each column is P(percept | true feature) and sums to 1. Read-only.
"""
TABLE1.setflags(write=False)

DEFAULT_FLOOR: float = 1e-3
"""Probability floor mixed into learned confusion matrices (see ``from_confusion``)."""


def encode_features(features: npt.ArrayLike) -> np.ndarray:
    """Encode feature 4-vectors as integers 0..255.

    Args:
        features: ``(..., 4)`` int, feature indices 0..3 in DIRECTIONS order.

    Returns:
        ``(...)`` int64 codes, ``f[0]*64 + f[1]*16 + f[2]*4 + f[3]``.
    """
    arr = np.asarray(features)
    if arr.shape[-1:] != (N_SENSORS,):
        raise ValueError(f"features must have shape (..., 4), got {arr.shape}")
    if arr.size and (arr.min() < 0 or arr.max() >= N_FEATURES):
        raise ValueError("feature indices must lie in 0..3")
    return arr.astype(np.int64, copy=False) @ _CODE_WEIGHTS


def decode_features(codes: npt.ArrayLike) -> np.ndarray:
    """Inverse of ``encode_features``: ``(...)`` codes -> ``(..., 4)`` int64 features."""
    arr = np.asarray(codes, dtype=np.int64)
    return (arr[..., None] // _CODE_WEIGHTS) % N_FEATURES


class ObservationModel:
    """Sensor model O(o|s) = prod_i v[o_i, expected(s)_i] (paper eq. 3).

    Args:
        confusion: ``(4, 4)`` float, ``confusion[percept, true_feature]``; every
            column must sum to 1 (within 1e-6) and entries must be >= 0.

    Attributes:
        confusion: ``(4, 4)`` float64 read-only copy of the argument.
        table: ``(256, 256)`` float64 read-only, ``table[obs_code, expected_code]``.
    """

    def __init__(self, confusion: npt.ArrayLike) -> None:
        v = np.array(confusion, dtype=np.float64)
        if v.shape != (N_FEATURES, N_FEATURES):
            raise ValueError(f"confusion must be (4, 4), got {v.shape}")
        if not np.all(np.isfinite(v)) or v.min() < 0.0:
            raise ValueError("confusion entries must be finite and non-negative")
        if not np.allclose(v.sum(axis=0), 1.0, atol=1e-6):
            raise ValueError(f"confusion columns must sum to 1, got {v.sum(axis=0)}")
        v.setflags(write=False)
        self.confusion: np.ndarray = v
        # table[a,b,c,d, e,f,g,h] = v[a,e] v[b,f] v[c,g] v[d,h]; C-order reshape
        # makes row = encode(a,b,c,d) and column = encode(e,f,g,h).
        table = np.einsum("ae,bf,cg,dh->abcdefgh", v, v, v, v).reshape(
            N_OBSERVATIONS, N_OBSERVATIONS
        )
        table.setflags(write=False)
        self.table: np.ndarray = table
        self._cdf = np.cumsum(v, axis=0)

    @classmethod
    def from_table1(cls) -> ObservationModel:
        """The paper's empirical model (Table 1), with its exact zeros kept."""
        return cls(TABLE1)

    @classmethod
    def from_confusion(
        cls, confusion: npt.ArrayLike, *, floor: float = DEFAULT_FLOOR
    ) -> ObservationModel:
        """A model from learned confusion counts or probabilities.

        Each column ``c`` (a true feature) is normalised to sum 1, then mixed with a
        floor: ``v[:, c] = (p[:, c] + floor) / (1 + 4 * floor)``. The floor keeps every
        likelihood strictly positive, so a single percept the detector has never
        produced on the validation set cannot zero a state's belief forever. A column
        with no counts at all (a feature never seen) becomes uniform.

        Args:
            confusion: ``(4, 4)`` non-negative counts or probabilities,
                ``[percept, true_feature]``.
            floor: added to every probability before renormalising; ``>= 0``.
        """
        counts = np.array(confusion, dtype=np.float64)
        if counts.shape != (N_FEATURES, N_FEATURES):
            raise ValueError(f"confusion must be (4, 4), got {counts.shape}")
        if not np.all(np.isfinite(counts)) or counts.min() < 0.0:
            raise ValueError("confusion entries must be finite and non-negative")
        if floor < 0.0:
            raise ValueError("floor must be >= 0")
        totals = counts.sum(axis=0)
        probs = np.full_like(counts, 1.0 / N_FEATURES)
        seen = totals > 0.0
        probs[:, seen] = counts[:, seen] / totals[seen]
        return cls((probs + floor) / (1.0 + N_FEATURES * floor))

    def expected_codes(self, expected: npt.ArrayLike) -> np.ndarray:
        """Encode a state table once: ``(S, 4)`` int expected features -> ``(S,)`` codes."""
        return encode_features(expected)

    def likelihood_coded(self, observation_code: int, expected_codes: np.ndarray) -> np.ndarray:
        """Fast path: O(o|s) for all states from precomputed codes.

        Args:
            observation_code: the observation encoded by ``encode_features``, 0..255.
            expected_codes: ``(S,)`` int64 from ``expected_codes``.

        Returns:
            ``(S,)`` float64 likelihoods (one row pick plus one gather).
        """
        return self.table[observation_code].take(expected_codes)

    def likelihood(self, observation: npt.ArrayLike, expected: npt.ArrayLike) -> np.ndarray:
        """O(o|s) = prod_i v[o_i, expected[s, i]] for every state s.

        Args:
            observation: ``(4,)`` int percepts in DIRECTIONS order.
            expected: ``(S, 4)`` int expected feature per direction per state.

        Returns:
            ``(S,)`` float64 likelihoods.
        """
        code = int(encode_features(observation))
        return self.likelihood_coded(code, encode_features(expected))

    def probability(self, observation: npt.ArrayLike, expected_row: npt.ArrayLike) -> float:
        """O(o|s) for one state, given that state's ``(4,)`` expected features."""
        o = np.asarray(observation)
        e = np.asarray(expected_row)
        if o.shape != (N_SENSORS,) or e.shape != (N_SENSORS,):
            raise ValueError("observation and expected_row must both have shape (4,)")
        return float(self.table[int(encode_features(o)), int(encode_features(e))])

    def sample(self, expected_row: npt.ArrayLike, rng: np.random.Generator) -> np.ndarray:
        """Draw one observation for a state with ``(4,)`` expected features.

        Each sensor draws its percept independently from the column
        ``confusion[:, expected_row[i]]``.

        Returns:
            ``(4,)`` int64 percepts in DIRECTIONS order.
        """
        e = np.asarray(expected_row, dtype=np.int64)
        if e.shape != (N_SENSORS,):
            raise ValueError("expected_row must have shape (4,)")
        u = rng.random(N_SENSORS)
        percepts = (u[None, :] >= self._cdf[:, e]).sum(axis=0)
        # cdf[-1] may round to just below 1; never return an index past 'undefined'.
        return np.minimum(percepts, N_FEATURES - 1).astype(np.int64)


class StateObservationModel:
    """Eq. (3) mixed over the pose spread at observation events (module docstring).

    Args:
        confusion: ``(4, 4)`` column-stochastic ``v[percept, true_feature]``.
        features: ``(S, K, 4)`` int expected features of each state from each of ``K``
            pose offsets (``K = 1``: plain eq. (3) on ``features[:, 0]``).
        reduce: ``"mean"`` (equal-weight marginal over the offsets) or ``"max"``.

    Attributes:
        base: the :class:`ObservationModel` of ``confusion`` (its 256 x 256 table).
        state, code, weight: ``(M,)`` the distinct (state, expected code) pairs, sorted
            by state, and the fraction of offsets showing each.
    """

    def __init__(self, confusion: npt.ArrayLike, features: npt.ArrayLike, reduce: str = "mean"):
        if reduce not in ("mean", "max"):
            raise ValueError(f"reduce must be 'mean' or 'max', got {reduce!r}")
        self.base = ObservationModel(confusion)
        self.confusion = self.base.confusion
        f = np.asarray(features, dtype=np.int64)
        if f.ndim != 3 or f.shape[2] != N_SENSORS or f.shape[1] < 1:
            raise ValueError(f"features must have shape (S, K, 4), got {f.shape}")
        self.n_states, k = f.shape[:2]
        self.reduce = reduce
        keys = np.arange(self.n_states)[:, None] * N_OBSERVATIONS + encode_features(f)
        unique, counts = np.unique(keys.reshape(-1), return_counts=True)
        self.state = unique // N_OBSERVATIONS
        self.code = unique % N_OBSERVATIONS
        self.weight = counts / float(k)
        self._starts = np.flatnonzero(np.r_[True, np.diff(self.state) > 0])

    def likelihood(self, observation: npt.ArrayLike) -> np.ndarray:
        """``(S,)`` float64 O(o|s) for a ``(4,)`` int observation in DIRECTIONS order."""
        return self.likelihood_coded(int(encode_features(observation)))

    def likelihood_coded(self, observation_code: int) -> np.ndarray:
        """``likelihood`` of an observation encoded by ``encode_features``."""
        return self.joint_likelihood([observation_code])

    def joint_likelihood(self, observation_codes: list[int]) -> np.ndarray:
        """``(S,)`` O(o_1, ..., o_n | s) of several looks from the *same* pose.

        The looks share the unknown pose offset, so they are multiplied inside the
        mixture: ``sum_k w_k prod_j prod_i v[o_ji, F[s, k]_i]`` (max for "max").
        Multiplying ``likelihood`` of each look instead would count the pose
        spread once per look and drive the belief off a node whose features are
        borderline.
        """
        if not observation_codes:
            raise ValueError("need at least one observation")
        per_code = self.base.table[int(observation_codes[0])].take(self.code)
        for code in observation_codes[1:]:
            per_code = per_code * self.base.table[int(code)].take(self.code)
        if self.reduce == "max":
            return np.maximum.reduceat(per_code, self._starts)
        return np.bincount(self.state, weights=per_code * self.weight, minlength=self.n_states)
