"""A second pose-difference estimate from column profiles at known ranges (no features).

The floor is flat and every wall stands on it, so each panorama column with a known range
(:func:`core.views.outline.column_ranges`, camera heights) is a wall point
``(rho cos phi, rho sin phi)`` in the robot frame. Its appearance is read at fixed heights on
the wall, ``z`` = 0.2 .. 1.95 camera heights (row offset ``v = (1 - z) f / rho`` below the
horizon), as ``log(grey + 8)`` minus its mean: a *column profile* that looks the same from
any distance and under a global change of brightness. The skirting (``z`` < 0.2) is left out:
it makes every column look structured.

Estimate (:func:`column_pose_difference`):

1. **Correspondences.** Every second structured column of the current panorama (known range,
   profile RMS above :data:`MIN_STRUCTURE`) is paired with its 3 nearest stored columns by
   profile distance, kept below :data:`MATCH_RMS`.
2. **Votes.** Each pair ``(p stored, q current)`` votes ``t = q - R(rot) p`` for 120 rotations
   (3 degrees apart) on a 65 x 65 grid of 0.4 camera heights; one vote per current column and
   cell. The 24 most voted cells, scored by their 3 x 3 x 3 neighbourhood, give up to 4 peaks.
3. **Verification.** Every stored column with a known range is mapped by a peak's
   ``(rot, t)``; it *fits* where the current range in its predicted column agrees within 10%
   (``geometric``, counted as distinct current columns) and *agrees* where the profiles match
   too and either side is structured (``agreeing``). One Procrustes refit on the agreeing
   pairs is kept if it agrees more.
4. **Feasible** when the best peak has at least :data:`MIN_AGREEING` agreeing and
   :data:`MIN_GEOMETRIC` geometric columns, and at most :data:`MAX_CONFLICTING` *conflicting*
   ones: current columns in which a mapped stored wall point lies inside the floor the
   current panorama sees as free (nearer than its range by more than :data:`FREE_TOL` in
   log range). A wall may hide behind a nearer one, never stand in free floor: a stored room
   smaller than the current one (room B seen from room A), whose corner fits, puts its
   other walls there. On the built-in map this removes 44% of the column check's pairs
   without line of sight -- every one from room A to a view in room B -- and 3.4% of those
   in line of sight. ``t`` is the stored view's position in the
   current frame: the direction and the distance (camera heights); ``rot`` is
   ``theta_i - theta_k``.

On the built-in map, over 28,044 capture pairs, this check OR the feature gate makes 0.74 of
the line-of-sight pairs 3.5-5 m apart feasible (the feature gate alone: 0.27) at the same rate
of false feasibility (3.5%), for about 1.6 ms per pair. The thresholds were chosen on those
pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.views import stable
from core.views.panorama import COLUMN_COS, COLUMN_RAD, COLUMN_SIN, FOCAL_PX, HEIGHT, WIDTH

__all__ = [
    "ColumnEstimate",
    "ColumnFeatures",
    "MAX_CONFLICTING",
    "MIN_AGREEING",
    "MIN_GEOMETRIC",
    "column_features",
    "column_pose_difference",
    "feasible_counts",
]

WALL_HEIGHTS = np.linspace(0.2, 1.95, 18)
"""Heights on the wall (camera heights) at which a column's profile is read."""
MIN_STRUCTURE = 0.08
"""Profile RMS (log grey) above which a column takes part in the correspondences."""
MIN_STRUCTURE_VERIFY = 0.03
"""Profile RMS above which an agreeing column counts in the verification."""
MATCH_RMS = 0.06
"""Largest RMS profile difference of two corresponding columns."""
PROFILE_QUANTUM = 2.0**-12
"""The column profiles are rounded to multiples of this (log grey): far below
:data:`MATCH_RMS`, and it makes their products exact. Profile values lie within
``log(263 / 8) < 3.5`` of zero, so in float64 every product is a multiple of ``2**-24`` below
12.25 and every sum of :data:`WALL_HEIGHTS`' 18 products is exact, whatever order the
BLAS kernel the CPU gets sums them in (an AVX-512 kernel and an AVX2 one summed the
unrounded float32 products differently, and correspondences at the threshold flipped)."""
RANGE_TOL = 0.1
"""Largest ``|log(rho_observed / rho_predicted)|`` of a geometric fit."""
MIN_AGREEING = 70
MIN_GEOMETRIC = 200
MAX_CONFLICTING = 30
"""Most current columns in which the mapped stored walls may stand in free floor."""
FREE_TOL = 0.25
"""``log(rho_observed / rho_predicted)`` above which a mapped stored wall point stands in the
current free floor (it should have hidden the floor seen beyond it)."""
N_ROT, CELL, HALF = 120, 0.4, 32
"""Rotation bins, translation cell (camera heights) and half-width (cells) of the votes."""
_NB = 2 * HALF + 1
_TH = np.arange(N_ROT) * (2.0 * np.pi / N_ROT)
_CT, _ST = np.cos(_TH)[:, None], np.sin(_TH)[:, None]


@dataclass(frozen=True)
class ColumnFeatures:
    """One panorama's columns for :func:`column_pose_difference` (~0.5 ms to build).

    Attributes:
        rho: (W,) float64 range per column, camera heights (NaN unknown).
        known: (W,) bool, ``rho`` is known.
        profiles: (W, Z) float32 column profiles (zero where the range is unknown).
        xy: (W, 2) float64 wall points in the robot frame, camera heights.
        structured: (W,) bool, known and profile RMS above :data:`MIN_STRUCTURE_VERIFY`.
        chosen: (C,) int64 the columns used for correspondences.
    """

    rho: np.ndarray
    known: np.ndarray
    profiles: np.ndarray
    xy: np.ndarray
    structured: np.ndarray
    chosen: np.ndarray

    @property
    def chosen_profiles(self) -> np.ndarray:
        """(C, Z) profiles of the chosen columns."""
        return self.profiles[self.chosen]


def column_features(panorama: np.ndarray, rho: np.ndarray) -> ColumnFeatures:
    """Column profiles of a (120, 720) uint8 panorama with its (720,) ranges ``rho``."""
    rho = np.asarray(rho, dtype=np.float64)
    known = np.isfinite(rho)
    v = (1.0 - WALL_HEIGHTS[None, :]) * FOCAL_PX / np.where(known, rho, 1.0)[:, None]
    rows = np.clip(np.rint(v + HEIGHT / 2 - 0.5).astype(np.intp), 0, HEIGHT - 1)
    logs = np.log(panorama.astype(np.float32) + 8.0)
    prof = logs[rows, np.arange(WIDTH)[:, None]]  # (W, Z)
    prof -= prof.mean(axis=1, keepdims=True)
    prof[~known] = 0.0
    prof = np.round(prof / PROFILE_QUANTUM) * PROFILE_QUANTUM  # exact: a power of two
    rms = np.sqrt((prof**2).mean(axis=1))
    chosen = np.flatnonzero(known & (rms > MIN_STRUCTURE))
    r = np.where(known, rho, 0.0)
    xy = np.column_stack([r * COLUMN_COS, r * COLUMN_SIN])
    return ColumnFeatures(
        rho, known, prof.astype(np.float32), xy, known & (rms > MIN_STRUCTURE_VERIFY),
        chosen[chosen % 2 == 0],
    )  # fmt: skip


def _peaks(view: ColumnFeatures, cur: ColumnFeatures) -> list[tuple[float, np.ndarray]]:
    """Up to 4 ``(rotation, t)`` hypotheses voted by the column correspondences."""
    a, b = cur.chosen, view.chosen
    if len(a) < 3 or len(b) < 3:
        return []
    pa = cur.chosen_profiles.astype(np.float64)
    pb = view.chosen_profiles.astype(np.float64)
    # exact in float64 in any summation order (PROFILE_QUANTUM): the same on every CPU
    dist = (pa**2).sum(1)[:, None] + (pb**2).sum(1)[None] - 2.0 * (pa @ pb.T)
    m = min(3, len(b))
    # a stable sort, not argpartition: NumPy's partition differs by CPU (AVX-512 sorts) in
    # which of equal distances it keeps, and repeated textures give equal ones
    near = np.argsort(dist, axis=1, kind="stable")[:, :m]
    good = (np.take_along_axis(dist, near, 1) < len(WALL_HEIGHTS) * MATCH_RMS**2).ravel()
    ia = np.repeat(np.arange(len(a)), m)[good]
    ib = near.ravel()[good]
    if len(ia) < 3:
        return []
    q, p = cur.xy[a[ia]], view.xy[b[ib]]
    gx = np.rint((q[None, :, 0] - (_CT * p[None, :, 0] - _ST * p[None, :, 1])) / CELL)
    gy = np.rint((q[None, :, 1] - (_ST * p[None, :, 0] + _CT * p[None, :, 1])) / CELL)
    gx, gy = gx.astype(np.int64) + HALF, gy.astype(np.int64) + HALF
    inside = (gx >= 0) & (gx < _NB) & (gy >= 0) & (gy < _NB)
    cell = (np.arange(N_ROT)[:, None] * _NB + gy) * _NB + gx
    voted = _one_vote_per_column(np.where(inside, cell, -1), ia, m)
    cells, votes = np.unique(voted, return_counts=True)  # the voted cells, ascending
    top = cells[np.sort(np.argsort(-votes, kind="stable")[:24])]  # ties: the lower cell
    r0, y0, x0 = np.unravel_index(top, (N_ROT, _NB, _NB))
    # each top cell's votes summed over its 3 x 3 x 3 neighbourhood (rotation wraps, the
    # translation grid's edge repeats): the (3, 3, 3, T) neighbours looked up in ``cells``
    step = np.array([-1, 0, 1])[:, None]
    rr = (r0[None] + step) % N_ROT
    yy = np.clip(y0[None] + step, 0, _NB - 1)
    xx = np.clip(x0[None] + step, 0, _NB - 1)
    near = (rr[:, None, None] * _NB + yy[None, :, None]) * _NB + xx[None, None, :]
    at = np.minimum(np.searchsorted(cells, near), len(cells) - 1)
    found = np.where(cells[at] == near, votes[at], 0)
    score = found.sum(axis=(0, 1, 2)).astype(np.float64)  # integers: exact
    out: list[tuple[float, np.ndarray]] = []
    for j in np.argsort(-score, kind="stable"):
        if len(out) >= 4 or score[j] <= 0:
            break
        rot = float(_TH[r0[j]])
        t = np.array([(x0[j] - HALF) * CELL, (y0[j] - HALF) * CELL])
        if any(abs((rot - o + np.pi) % (2 * np.pi) - np.pi) < 0.1 and np.hypot(*(t - ot)) < 1.2
               for o, ot in out):  # fmt: skip
            continue
        out.append((rot, t))
    return out


def _one_vote_per_column(cell: np.ndarray, ia: np.ndarray, per_column: int) -> np.ndarray:
    """The cells voted, once per current column and cell.

    Equal to ``np.unique((cell * n + ia)[cell >= 0]) // n`` as a multiset (a cell's index
    holds its rotation, so no two rows share a cell), without sorting all the votes. A
    column's pairs are adjacent in ``ia``, at most ``per_column`` of them (its nearest stored
    columns), so a vote can repeat only within such a run: each vote is kept where no
    earlier pair of the same column voted the same cell in the same rotation.

    Args:
        cell: (R, M) int64 cells voted per rotation and pair, -1 outside the grid.
        ia: (M,) the current column of each pair, ascending.
        per_column: the most pairs any column has.
    """
    keep = cell >= 0
    for lag in range(1, min(per_column, cell.shape[1])):  # look back within a column's run
        same_col = ia[lag:] == ia[:-lag]  # (M - lag,)
        dup = (cell[:, lag:] == cell[:, :-lag]) & same_col[None]
        keep[:, lag:] &= ~dup
    return cell[keep]


def _verify(
    view: ColumnFeatures, cur: ColumnFeatures, rot: float, t: np.ndarray
) -> tuple[int, int, int, np.ndarray, np.ndarray]:
    """(geometric, agreeing, conflicting, stored points, current points of the agreeing
    pairs)."""
    idx = np.flatnonzero(view.known)
    p = view.xy[idx]
    c, s = np.cos(rot), np.sin(rot)
    qx = c * p[:, 0] - s * p[:, 1] + t[0]
    qy = s * p[:, 0] + c * p[:, 1] + t[1]
    col = np.rint(stable.arctan2(qy, qx) / COLUMN_RAD).astype(np.int64) % WIDTH
    seen = cur.known[col]
    ratio = np.hypot(qx, qy) / np.where(seen, cur.rho[col], 1.0)
    log_ratio = stable.log(np.maximum(ratio, 1e-9))
    fits = np.flatnonzero(seen & (np.abs(log_ratio) < RANGE_TOL))
    conflicting = _distinct_columns(col[seen & (log_ratio < -FREE_TOL)])
    cols = col[fits]
    diff = ((view.profiles[idx[fits]] - cur.profiles[cols]) ** 2).mean(axis=1)
    agree = (diff < MATCH_RMS**2) & (view.structured[idx[fits]] | cur.structured[cols])
    geometric = _distinct_columns(cols)
    agreeing = _distinct_columns(cols[agree])
    return geometric, agreeing, conflicting, p[fits[agree]], cur.xy[cols[agree]]


def _distinct_columns(cols: np.ndarray) -> int:
    """``len(np.unique(cols))`` for column indices in ``[0, WIDTH)``, without sorting."""
    marks = np.zeros(WIDTH, dtype=bool)
    marks[cols] = True
    return int(np.count_nonzero(marks))


def _procrustes(p: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray]:
    """The 2-D rotation and translation taking points ``p`` (n, 2) onto ``q`` (n, 2)."""
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    pp, qq = p - pc, q - qc
    rot = stable.arctan2((pp[:, 0] * qq[:, 1] - pp[:, 1] * qq[:, 0]).sum(), (pp * qq).sum())
    c, s = np.cos(rot), np.sin(rot)
    return rot, qc - np.array([c * pc[0] - s * pc[1], s * pc[0] + c * pc[1]])


@dataclass(frozen=True)
class ColumnEstimate:
    """The best column hypothesis.

    Attributes:
        rotation: theta_i - theta_k, radians in [-pi, pi).
        translation: (2,) the stored view's position in the current frame, camera heights.
        geometric, agreeing, conflicting: the verification counts (see the module
            docstring).
    """

    rotation: float
    translation: np.ndarray
    geometric: int
    agreeing: int
    conflicting: int = 0

    @property
    def consistent(self) -> bool:
        """No more than :data:`MAX_CONFLICTING` columns put stored walls in free floor."""
        return self.conflicting <= MAX_CONFLICTING

    @property
    def feasible(self) -> bool:
        return bool(feasible_counts(self.agreeing, self.geometric, self.conflicting))


def feasible_counts(agreeing, geometric, conflicting):
    """Whether a hypothesis with these verification counts is feasible on its own: at least
    :data:`MIN_AGREEING` agreeing and :data:`MIN_GEOMETRIC` geometric columns, at most
    :data:`MAX_CONFLICTING` conflicting ones. Scalars give a bool, arrays a bool array (NaN
    counts are not feasible)."""
    return (
        (np.asarray(agreeing) >= MIN_AGREEING)
        & (np.asarray(geometric) >= MIN_GEOMETRIC)
        & (np.asarray(conflicting) <= MAX_CONFLICTING)
    )


def column_pose_difference(view: ColumnFeatures, current: ColumnFeatures) -> ColumnEstimate | None:
    """The best verified ``(rotation, translation)`` of ``view`` seen from ``current``, or
    None when no hypothesis was voted (about 1.1 ms here)."""
    best: ColumnEstimate | None = None
    for rot, t in _peaks(view, current):
        geometric, agreeing, conflicting, p, q = _verify(view, current, rot, t)
        if agreeing >= 6:
            rot2, t2 = _procrustes(p, q)
            g2, a2, c2, _, _ = _verify(view, current, rot2, t2)
            if a2 > agreeing:
                rot, t, geometric, agreeing, conflicting = rot2, t2, g2, a2, c2
        if best is None or agreeing > best.agreeing:
            rot = float((rot + np.pi) % (2.0 * np.pi) - np.pi)
            t = np.asarray(t, dtype=np.float64)
            best = ColumnEstimate(rot, t, geometric, agreeing, conflicting)
    return best
