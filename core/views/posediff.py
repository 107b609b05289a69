"""The pose difference D(z_i, z_k) from two panoramas alone, and its reliability.

Method (image only; the camera's own geometry -- focal length and the horizon row -- is the
only calibration used):

1. **Rotation.** The panoramas' column profiles (column mean and column standard deviation,
   each zero-mean) are circularly cross-correlated by FFT; the peak, refined to sub-column
   precision by a parabola, is the rotation ``theta_i - theta_k``.
2. **Direction of translation.** ORB features (detected on a circularly padded panorama)
   are matched (Hamming, cross-checked). A feature at column ``j`` and row offset ``v``
   below the horizon has bearing ``j * 2 pi / W`` and ``tan(elevation) = -v / f``. For a
   3-D point seen at horizontal distances ``rho_k`` and ``rho_i``, ``v_k rho_k = v_i rho_i``,
   so with ``r = v_k / v_i`` and the bearings ``u_k`` and ``u_i`` (rotated into k's frame)
   the translation is ``t = rho_k (u_k - r u_i)``: each match gives the direction of ``t``,
   sign included (this is the planar epipolar constraint with the rotation known, solved
   for one point). A 1-point RANSAC over the informative matches keeps the largest set of
   matches agreeing within :data:`INLIER_DEG`; the direction is the sum of their vectors.
3. **Reliability.** The number of RANSAC inliers and their fraction. A pair is *feasible*
   (the current pose lies in the view's area X_i) when there are at least
   :data:`MIN_INLIERS` inliers making at least :data:`MIN_INLIER_FRACTION` of the informative
   matches -- or when the matched features show no parallax (see 5) -- and the column
   check below fits at least :data:`MIN_SUPPORTING_COLUMNS` of its walls, where it has
   :data:`MIN_JUDGING_COLUMNS` to judge with (features alias repeated texture: two corridors
   alike in shape). A pair the features
   reject is feasible still when the column-profile check of :mod:`core.views.columns`
   (wall appearance at known ranges, no features) verifies a pose for it
   (:data:`COLUMN_CHECK`); its rotation, direction and distance are then the check's.
   When both reject a pair, it is feasible still where their two best hypotheses *agree*
   (:data:`CONSENSUS`): the same rotation within :data:`CONSENSUS_ROTATION_DEG` and the same
   direction within :data:`CONSENSUS_DIRECTION_DEG`, from at least
   :data:`CONSENSUS_MIN_INLIERS` feature inliers and :data:`CONSENSUS_MIN_GEOMETRIC`
   geometric columns. The two methods fail in different ways (features alias repeated
   texture, columns alias repeated room shapes), so their agreement is evidence neither
   gives alone: across a doorway or along a corridor, where each has too little support.
   Where the columns put the view nearer than :data:`CONSENSUS_NEAR` camera heights, the
   features' direction is also sought at the *columns'* rotation (the features' own rotation
   is the weak part across a doorway: right for 0.34 of the door links, the columns' for
   0.47), and agreement there counts too. A pair these two column routes make feasible at
   least :data:`FREE_FLOOR_MIN_DISTANCE` camera heights apart must also pass the
   *free-floor test* (:data:`FREE_FLOOR`, :func:`free_floor_between`): each panorama sees
   free floor towards the other pose for :data:`FREE_FLOOR_FRACTION` of the distance. The
   column routes link aliases through walls (room A's shape seen in the Lab's; on the
   built-in map, of the 357 feasible capture pairs without line of sight, the consensus made
   230 and the column check 63); the test removes 127 of them and 18 others.
4. **Distance, from dense column ranges.** The floor is flat and every wall, door or can
   stands on it, so in each column the *floor edge* (the first pixel above the image bottom
   that is not its row's floor grey) lies ``v = f c / rho`` pixels below the horizon:
   ``rho = f / v`` is the column's horizontal range in camera heights (the unit; its value
   is never needed). The ranges make a 2-D outline of the visible floor. The stored view's
   outline, turned by the rotation, is slid along the estimated direction over a score
   field of the current outline (distance transform of the outline, minus a penalty inside
   the floor seen as free): the best offset is the distance (:func:`distance_along`; the
   outline itself is :mod:`core.views.outline`).
5. **At the view.** Little parallax means either the poses coincide or only far features
   matched (a corridor seen along its axis, whose floor outline also matches itself shifted
   along it). Only near-identical panoramas (lighting-free profile correlation at least
   :data:`AT_VIEW_SIMILARITY`) are at the view; other pairs without parallax are infeasible.
   A pair with a direction is at the view when its distance is below
   :data:`AT_VIEW_DISTANCE` and the panoramas are near-identical too (along a corridor
   the outline fits best at no shift wherever the view is).

Hamming distances come from one matrix product (:mod:`core.views.hamming`). A bag of
visual words (:mod:`core.views.vocabulary`) ranks the stored views for a scan; only the
best few are verified (:func:`core.views.scan.scan`).

Frames: ``direction`` is the bearing of the stored view's position seen from the current
pose, in the current robot frame (radians, CCW from the heading); ``rotation`` is the stored
view's heading minus the current heading (radians); ``distance`` is in camera heights.

Tried and not kept (on the built-in map): registering the two outlines alone over all
translations and rotations (corridors alias along their axis, rooms A and Lab are the same
rectangle, and the appearance checks tried did not separate the false fits), and gating
feasibility on the outline fit (:data:`GEOMETRY_GATE`; it removed more true pairs than
false ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from scipy.ndimage import uniform_filter1d

from core.geometry import wrap_angle
from core.views import stable
from core.views.columns import (
    ColumnEstimate,
    ColumnFeatures,
    column_features,
    column_pose_difference,
)
from core.views.hamming import hamming_left, hamming_right, mutual_nearest, scratch
from core.views.outline import (
    column_ranges,
    free_ranges,
    known_ranges,
    outline_points,
    score_fields,
    slide_outline,
)
from core.views.panorama import COLUMN_RAD, HEIGHT, WIDTH

__all__ = [
    "ESTIMATOR_VERSION",
    "CONSENSUS",
    "FREE_FLOOR",
    "INLIER_DEG",
    "MIN_INLIERS",
    "MIN_INLIER_FRACTION",
    "MIN_JUDGING_COLUMNS",
    "MIN_SUPPORTING_COLUMNS",
    "PanoramaFeatures",
    "PoseDiff",
    "AT_VIEW_DISTANCE",
    "AT_VIEW_SIMILARITY",
    "column_ranges",
    "distance_along",
    "extract_features",
    "match_bearings",
    "match_features",
    "estimate_rotation",
    "estimates_agree",
    "free_floor_between",
    "view_similarity",
    "pose_difference",
    "pose_from_matches",
    "with_column_estimate",
]

PAD = 24
"""Columns copied from the other end before detecting features (the panorama wraps)."""

MIN_ROW_OFFSET_PX = 4.0
"""Features this close to the horizon carry no distance ratio and are skipped."""
MIN_PARALLAX = 0.06
"""A match is informative when ``|u_k - r u_i|`` (translation over distance) exceeds this."""
INLIER_DEG = 12.0
MIN_INLIERS = 24
MIN_INLIER_FRACTION = 0.3
AT_VIEW_PARALLAX = 0.03
"""Median ``|u_k - r u_i|`` below which the two poses are taken to coincide."""


MIN_GEOMETRY = 0.3
"""Fraction of the stored view's floor-outline points that must land on the current outline
(at the best distance along the estimated direction) for a feasible pair."""
MAX_CONFLICT = 0.1
"""Most stored outline points allowed inside the current free floor, over the inliers."""
GEOMETRY_GATE = False
"""Whether the outline fit gates feasibility. Off: on the built-in map it rejected more
true pairs than false ones (the free-floor test is noisy at door gaps and corners), so the
distance is estimated but the feature test alone decides."""
COLUMN_CHECK = True
"""Whether, by default, a pair the features reject may still be made feasible by the
column-profile check (:mod:`core.views.columns`)."""
CONSENSUS = True
"""Whether, by default, a pair both tests reject is feasible where the features' and the
columns' best hypotheses agree (see the module docstring, 3)."""
CONSENSUS_ROTATION_DEG = 6.0
CONSENSUS_DIRECTION_DEG = 20.0
CONSENSUS_MIN_INLIERS = 6
CONSENSUS_MIN_GEOMETRIC = 60
CONSENSUS_NEAR = 2.0
"""Camera heights: nearer than this (by the columns) the features are also tried at the
columns' rotation. Across a doorway (1-1.4 m) this links the corridor to door A for every one
of 12 drawn pairs of headings (the features' own rotation: 8 of 12); over all pairs of the
built-in map it adds 91 feasible pairs, 0.3% more of them without line of sight."""
FREE_FLOOR = True
"""Whether, by default, a far pair that the column check or the consensus makes feasible
must also pass the free-floor test (:func:`free_floor_between`; the module docstring, 3)."""
FREE_FLOOR_MIN_DISTANCE = 3.5
"""Camera heights: the free-floor test applies to the column routes' pairs at least this far
apart (nearer, a doorway's jamb or a corner hides the floor between the two poses from one of
them, and the test would cut the links through doors)."""
FREE_FLOOR_FRACTION = 0.6
"""Fraction of the estimated distance that each panorama must see free floor for, towards
the other pose (the distance is a rough estimate; a little farther than half the way)."""
FREE_FLOOR_COLUMNS = 2
"""Columns on either side of the estimated bearing (half a degree each: +-1 degree) over
which the largest free range counts."""
MIN_SUPPORTING_COLUMNS = 1
"""Geometric columns (:mod:`core.views.columns`) that the column check's best hypothesis must
fit for a pair the *features* find feasible to stay feasible (with :data:`COLUMN_CHECK`),
where the current panorama has at least :data:`MIN_JUDGING_COLUMNS` columns to vote with.
Features alias repeated texture: the north and south corridors of the built-in map, alike in
shape, matched each other by their features while the walls' column profiles matched not at
all. With estimator 8, 77 of the built-in map's 107,256 capture pairs were feasible, joined two
corridors and were false (no line of sight, or the direction more than 45 degrees off); 51 of
them had no geometric column, against 49 of the 6,008 right pairs the features made feasible."""
MIN_JUDGING_COLUMNS = 6
"""Columns the current panorama must have chosen for correspondences
(:attr:`~core.views.columns.ColumnFeatures.chosen`) for the column check's lack of support to
count against the features (:data:`MIN_SUPPORTING_COLUMNS`): plain walls give the check
nothing to vote with, and its silence there is no evidence. On the paper-like floor
(``docs/results/teach/paper_map``) the corridor at x = 22 m has 3, and without this rule the
features' links along it were lost (the Lab's homing bound fell from 0.988 to 0.435). On the
built-in map, 2.4% of the capture poses have fewer than 6; with 6 the rule rejects 40 of the
77 corridor aliases (51 without it) and loses 16 right pairs (49)."""
ESTIMATOR_VERSION = "11"
"""Names what :func:`pose_difference` computes, for caches of its estimates: change it
with anything that changes an estimate (3: features, floor outline and column check; 4: the
floor grey of a row voted by the columns still showing floor; 5: the features' and the
columns' agreement makes a pair feasible; 6: the column check rejects stored walls in free
floor; 7: near pairs also agree at the columns' rotation; 8: independent of NumPy's CPU loops --
ties in the column check broken by index, transcendental results rounded,
:mod:`core.views.stable`; 9: the features' feasible pairs need the columns' support,
:data:`MIN_SUPPORTING_COLUMNS`, where the columns can judge, :data:`MIN_JUDGING_COLUMNS`;
10: independent of the BLAS kernel picked for the CPU -- no matrix products or BLAS norms of
inexact floats, the column profiles rounded so that their product is exact,
:data:`core.views.columns.PROFILE_QUANTUM`; 11: the column routes' far pairs pass the
free-floor test, :data:`FREE_FLOOR`)."""
AT_VIEW_DISTANCE = 0.5
"""Estimated distance (camera heights) below which the robot is at the view."""

_ORB = None


def _orb() -> cv2.ORB:
    global _ORB  # a stateless detector, created once; no random state
    if _ORB is None:
        _ORB = cv2.ORB_create(
            nfeatures=1000,
            scaleFactor=1.25,
            nlevels=5,
            edgeThreshold=15,
            patchSize=15,
            fastThreshold=3,
        )
    return _ORB


@dataclass(frozen=True)
class PanoramaFeatures:
    """What the pose difference needs from one panorama, computed once.

    Attributes:
        profile: (2, W) float32 zero-mean unit-norm column profiles (mean, std).
        profile_fft: (2, W // 2 + 1) complex64 their real FFTs.
        columns: (F,) float64 feature columns (0..W, sub-pixel).
        rows: (F,) float64 feature row offsets below the horizon, pixels.
        descriptors: (F, 32) uint8 ORB descriptors.
        bits: (F, 256) float32 the descriptors' bits (Hamming distances by one matmul).
        popcount: (F,) float32 set bits per descriptor.
        rho: (W,) float32 range per column from the floor edge (camera heights), NaN
            where unknown.
        points: (M, 2) float32 the floor outline in the robot frame (camera heights).
        detail_fft: (W // 2 + 1,) complex128 real FFT of the high-passed, unit-norm mean
            column profile: the place's fine structure with the slow lighting removed.
        wall_columns: the column profiles at known ranges (:mod:`core.views.columns`).
        free: (W,) float32 how far the floor is seen free per column (camera heights; 0 at
            a near wall, infinite where nothing bounds it:
            :func:`core.views.outline.free_ranges`); None skips :data:`FREE_FLOOR`.
    """

    profile: np.ndarray
    profile_fft: np.ndarray
    columns: np.ndarray
    rows: np.ndarray
    descriptors: np.ndarray
    bits: np.ndarray
    popcount: np.ndarray
    rho: np.ndarray
    points: np.ndarray
    detail_fft: np.ndarray | None = None
    _fields: dict = field(default_factory=dict, compare=False, repr=False)
    """What is built once on demand: the score fields and the Hamming operands."""
    wall_columns: ColumnFeatures | None = None
    free: np.ndarray | None = None

    def fields(self) -> tuple[np.ndarray, np.ndarray]:
        """(coarse, fine) (2 FIELD_HALF, 2 FIELD_HALF) float32 score fields of the floor
        outline, built once."""
        coarse, fine = self.padded_fields()
        return coarse[1:-1, 1:-1], fine[1:-1, 1:-1]

    def padded_fields(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`fields` inside a border of zeros one cell wide (what
        :func:`core.views.outline.gather` reads), built once."""
        if "f" not in self._fields:
            self._fields["f"] = score_fields(self.rho)
        return self._fields["f"]

    def hamming_left(self) -> np.ndarray:
        """(F, 259) float32 :func:`core.views.hamming.hamming_left` of the features, built
        once."""
        if "l" not in self._fields:
            self._fields["l"] = hamming_left(self.bits, self.popcount)
        return self._fields["l"]

    def hamming_right(self) -> np.ndarray:
        """(259, F) float32 ``[bits, popcount, 1, 1]`` transposed (see
        :meth:`hamming_left`); from :func:`extract_features` it holds ``bits`` and
        ``popcount`` themselves."""
        if "r" not in self._fields:
            self._fields["r"] = hamming_right(self.bits)
        return self._fields["r"]


@dataclass(frozen=True)
class PoseDiff:
    """The estimated pose difference between a stored view ``i`` and the current view ``k``.

    Attributes:
        rotation: theta_i - theta_k, radians, in [-pi, pi).
        direction: bearing of view i's position from the current pose in the current
            frame, radians; NaN when the poses coincide (``at_view``) or nothing matched.
        matches: cross-checked feature matches.
        inliers: RANSAC inliers (the reliability score).
        fraction: inliers over informative matches.
        parallax: median ``|u_k - r u_i|`` of the inliers (about distance over depth).
        at_view: the panoramas agree without parallax: the robot is at the view.
        feasible: the estimate is reliable (x_k lies in the view's area X_i).
        distance: distance to the view along ``direction`` (camera heights) that best
            lays the stored floor outline on the current one; NaN if unknown.
        geometry: fraction of the stored outline on the current one at that distance.
    """

    rotation: float
    direction: float
    matches: int
    inliers: int
    fraction: float
    parallax: float
    at_view: bool
    feasible: bool
    distance: float = float("nan")
    geometry: float = 0.0


def _profiles(panorama: np.ndarray) -> np.ndarray:
    img = panorama.astype(np.float32)
    prof = np.stack([img.mean(axis=0), img.std(axis=0)])
    prof -= prof.mean(axis=1, keepdims=True)
    prof /= np.linalg.norm(prof, axis=1, keepdims=True) + 1e-6
    return prof


def extract_features(panorama: np.ndarray) -> PanoramaFeatures:
    """Profiles and ORB features of a (120, 720) uint8 panorama (~3 ms)."""
    panorama = np.ascontiguousarray(panorama, dtype=np.uint8)
    prof = _profiles(panorama)
    fft = np.fft.rfft(prof, axis=1).astype(np.complex64)
    padded = np.ascontiguousarray(np.hstack([panorama[:, -PAD:], panorama, panorama[:, :PAD]]))
    keypoints, desc = _orb().detectAndCompute(padded, None)
    if desc is None or not keypoints:
        cols = rows = np.zeros(0)
        desc = np.zeros((0, 32), np.uint8)
    else:
        pts = cv2.KeyPoint_convert(keypoints).astype(np.float64)  # (F, 2) x, y
        cols = pts[:, 0] - PAD
        keep = (cols >= 0) & (cols < WIDTH)
        cols, rows, desc = cols[keep], pts[keep, 1] + 0.5 - HEIGHT / 2.0, desc[keep]
    right = hamming_right(np.unpackbits(desc, axis=1))
    bits, popcount = right[:-3].T, right[-3]
    free = free_ranges(panorama)
    rho = known_ranges(free)
    pts = outline_points(rho)
    return PanoramaFeatures(
        prof.astype(np.float32),
        fft,
        cols,
        rows,
        desc,
        bits,
        popcount,
        rho,
        pts,
        _detail_fft(panorama),
        {"r": right},
        column_features(panorama, rho),
        free,
    )


DETAIL_WINDOW = 61
"""Columns (about 30 degrees) of the moving average removed from the profile: lighting
varies slowly across the panorama and between runs, a place's edges do not."""


def _detail_fft(panorama: np.ndarray) -> np.ndarray:
    profile = panorama.mean(axis=0, dtype=np.float64)
    detail = profile - uniform_filter1d(profile, DETAIL_WINDOW, mode="wrap")
    detail /= np.sqrt((detail * detail).sum()) + 1e-9  # not np.linalg.norm: BLAS, by CPU
    return np.fft.rfft(detail)


def view_similarity(view: PanoramaFeatures, current: PanoramaFeatures) -> float:
    """Peak circular correlation of the two lighting-free profiles, in [-1, 1].

    The same place under another run's lighting scores about 0.87-0.99 on the built-in
    map; places 1 m apart score below 0.73 (99th percentile).
    """
    if view.detail_fft is None or current.detail_fft is None:
        return estimate_rotation(view, current)[1]
    corr = np.fft.irfft(np.conj(view.detail_fft) * current.detail_fft, n=WIDTH)
    return float(corr.max())


def estimate_rotation(view: PanoramaFeatures, current: PanoramaFeatures) -> tuple[float, float]:
    """Rotation ``theta_i - theta_k`` by circular correlation of the column profiles.

    Returns:
        (rotation in radians in [-pi, pi), peak correlation in [-1, 1]).
    """
    return _rotation_from_correlation(_profile_correlation(view, current) / view.profile.shape[0])


def _profile_correlation(view: PanoramaFeatures, current: PanoramaFeatures) -> np.ndarray:
    """(W,) circular cross-correlation of the column profiles (mean and std summed) at each
    shift of ``current`` against ``view``, in columns; one FFT product."""
    corr = np.fft.irfft(np.conj(view.profile_fft) * current.profile_fft, n=WIDTH, axis=1)
    return corr.sum(axis=0)


def _rotation_from_correlation(corr: np.ndarray) -> tuple[float, float]:
    """(rotation in radians in [-pi, pi), peak value) of a (W,) profile correlation, the
    peak refined to sub-column precision by a parabola."""
    m = int(np.argmax(corr))
    left, mid, right = corr[m - 1], corr[m], corr[(m + 1) % WIDTH]
    denom = left - 2.0 * mid + right
    frac = 0.5 * (left - right) / denom if denom < 0 else 0.0
    shift = m + float(min(max(frac, -0.5), 0.5))
    rotation = (shift * COLUMN_RAD + np.pi) % (2.0 * np.pi) - np.pi
    return float(rotation), float(mid)


def match_features(a: PanoramaFeatures, b: PanoramaFeatures) -> tuple[np.ndarray, np.ndarray]:
    """Cross-checked nearest-neighbour matches by Hamming distance.

    The same matches as OpenCV's ``BFMatcher(NORM_HAMMING, crossCheck=True)`` (ties go to
    the lowest index both ways), from one float32 matrix product of the Hamming operands
    (:meth:`PanoramaFeatures.hamming_left`) instead of two brute-force passes: about 0.5 ms
    on one core instead of 1 ms for 400 x 400 features. (On a machine whose cores are all
    busy, a multi-threaded BLAS makes the product much slower: run it on one thread.)

    Returns:
        (indices into ``a``, indices into ``b``), int64, equal lengths, ``a``'s ascending.
    """
    if len(a.descriptors) == 0 or len(b.descriptors) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    coded = scratch(len(a.descriptors), len(b.descriptors))
    np.matmul(a.hamming_left(), b.hamming_right(), out=coded)
    return mutual_nearest(coded)


def _peaks(values: np.ndarray, count: int, guard: int) -> list[int]:
    """Indices of the ``count`` highest circular local maxima, at least ``guard`` apart.

    Greedy, highest first (lowest index on ties): each pick is the best index at circular
    distance at least ``guard`` (>= 1) from all earlier picks.
    """
    n = len(values)
    cols = np.arange(n)
    left = values
    picked: list[int] = []
    while len(picked) < count:
        p = int(np.argmax(left))
        if picked and left[p] == -np.inf:
            break  # nothing at least ``guard`` from the picks
        picked.append(p)
        if len(picked) < count:
            gap = np.abs(cols - p)
            left = np.where(np.minimum(gap, n - gap) >= guard, left, -np.inf)
    return picked


def _median(x: np.ndarray) -> float:
    """``float(np.median(x))`` of a non-empty 1-D array without NaN, with less overhead."""
    n = len(x)
    h = n // 2
    if n % 2:
        return float(np.partition(x, h)[h])
    part = np.partition(x, (h - 1, h))
    return float((part[h - 1] + part[h]) / 2.0)


def _rotation_candidates(corr: np.ndarray, col_k: np.ndarray, col_i: np.ndarray) -> list[float]:
    """Rotation hypotheses (radians): the best peaks of the (W,) profile correlation
    (:func:`_profile_correlation`) and the modes of the matched features' column differences
    (far features move little but turn fully)."""
    cands = [p * COLUMN_RAD for p in _peaks(corr, 2, 20)]
    if len(col_k):
        bins = 180
        dcol = col_k - col_i
        diff = (dcol / WIDTH * bins) % bins
        hist = np.bincount(diff.astype(np.int64) % bins, minlength=bins).astype(np.float64)
        wrapped = np.concatenate([hist[-1:], hist, hist[:1]])
        hist = hist + 0.5 * (wrapped[:-2] + wrapped[2:])  # each bin plus half its neighbours
        for p in _peaks(hist, 2, 5):
            near = np.abs(((diff - p - 0.5) + bins / 2) % bins - bins / 2) < 1.5
            offs = (dcol[near] % WIDTH) if near.any() else np.array([p * 4.0])
            ref = p * WIDTH / bins
            delta = ((offs - ref + WIDTH / 2) % WIDTH) - WIDTH / 2
            cands.append((ref + _median(delta)) * COLUMN_RAD)
    return [float((c + np.pi) % (2.0 * np.pi) - np.pi) for c in cands]


@dataclass(frozen=True)
class _Bearings:
    """The usable matches of a pair, with what the RANSAC needs that does not depend on the
    rotation (n matches).

    Attributes:
        th_k: (n,) float64 bearings in the current panorama, radians.
        th_i: (n,) float64 bearings in the stored view before the rotation, radians.
        u_k: (n, 2) float64 unit vectors of ``th_k``.
        r: (n,) float64 row-offset ratios ``v_k / v_i``.
        r_ok: (n,) bool ratios in (0.25, 4).
    """

    th_k: np.ndarray
    th_i: np.ndarray
    u_k: np.ndarray
    r: np.ndarray
    r_ok: np.ndarray

    @classmethod
    def of(
        cls, col_k: np.ndarray, col_i: np.ndarray, v_k: np.ndarray, v_i: np.ndarray
    ) -> _Bearings:
        """From the matched columns and row offsets (pixels) in the current panorama (k)
        and the stored view (i)."""
        th_k = col_k * COLUMN_RAD
        r = v_k / v_i
        u_k = np.column_stack([np.cos(th_k), np.sin(th_k)])
        return cls(th_k, col_i * COLUMN_RAD, u_k, r, (r > 0.25) & (r < 4.0))

    def agreeing(self, rotation: float) -> np.ndarray:
        """(n,) bool: the matches whose bearings agree within 75 degrees once the stored
        view is turned by ``rotation`` (radians), with a plausible ratio."""
        dth = (self.th_i + rotation - self.th_k + np.pi) % (2.0 * np.pi) - np.pi
        return (np.abs(dth) < np.radians(75.0)) & self.r_ok


def _direction_given_rotation(
    rotation: float, bearings: _Bearings, ok: np.ndarray, min_inliers: int, min_fraction: float
) -> PoseDiff:
    """The 1-point RANSAC for the direction of translation with the rotation fixed, over the
    matches ``ok`` (:meth:`_Bearings.agreeing`)."""
    n_match = int(ok.sum())
    if n_match < 3:
        return PoseDiff(rotation, float("nan"), n_match, 0, 0.0, float("inf"), False, False)
    th_i = bearings.th_i[ok] + rotation
    r = bearings.r
    u_k = bearings.u_k[ok]
    u_i = np.column_stack([np.cos(th_i), np.sin(th_i)])
    vec = u_k - r[ok, None] * u_i  # t / rho_k per match
    size = np.sqrt((vec * vec).sum(axis=1))
    informative = size > MIN_PARALLAX
    n_inf = int(informative.sum())
    median = _median(size)
    if median < AT_VIEW_PARALLAX and n_match >= min_inliers:
        close = int((size < MIN_PARALLAX).sum())
        return PoseDiff(
            rotation,
            float("nan"),
            n_match,
            close,
            close / n_match,
            median,
            True,
            close / n_match >= min_fraction,
        )
    if n_inf < 3:
        return PoseDiff(rotation, float("nan"), n_match, 0, 0.0, median, False, False)
    vec_inf = vec[informative]
    hyp = vec_inf / size[informative, None]
    cos_tol = np.cos(np.radians(INLIER_DEG))
    # cosines as products and one sum each, not a matrix product: a BLAS kernel's FMA and
    # summation order differ by CPU, and cosines at the tolerance flipped
    hx, hy = hyp[:, 0], hyp[:, 1]
    agree = (hx[:, None] * hx[None] + hy[:, None] * hy[None]) > cos_tol
    inl = agree[int(np.argmax(np.count_nonzero(agree, axis=1)))]
    total = vec_inf[inl].sum(axis=0)
    unit = total / (float(np.hypot(total[0], total[1])) + 1e-12)
    inl = (hx * unit[0] + hy * unit[1]) > cos_tol  # one refinement
    if inl.any():
        total = vec_inf[inl].sum(axis=0)
    n_in = int(inl.sum())
    fraction = n_in / n_inf
    return PoseDiff(
        rotation=rotation,
        direction=stable.arctan2(total[1], total[0]),
        matches=n_match,
        inliers=n_in,
        fraction=float(fraction),
        parallax=_median(size[informative][inl]) if n_in else float("inf"),
        at_view=False,
        feasible=bool(n_in >= min_inliers and fraction >= min_fraction),
    )


def distance_along(
    view: PanoramaFeatures, current: PanoramaFeatures, rotation: float, direction: float
) -> tuple[float, float, float]:
    """Slide the stored view's floor outline (turned by ``rotation``) along ``direction``
    over the current one: the distance that fits best and how well it fits.

    Returns:
        (distance in camera heights, fraction of the stored outline points on the current
        outline, points inside the current free floor over those on it); (NaN, 0, inf)
        when either outline is empty.
    """
    if len(view.points) < 8 or len(current.points) < 8 or not np.isfinite(direction):
        return float("nan"), 0.0, float("inf")
    coarse, fine = current.padded_fields()
    return slide_outline(view.points, coarse, fine, rotation, direction)


AT_VIEW_SIMILARITY = 0.85
""":func:`view_similarity` above which a pair without parallax is at the view. The raw
column profiles are not used for this: another run's lighting alone takes them from 0.99
to 0.83 at the same pose (doorways worst), while 1 m away the lighting-free profiles
already fall below 0.73."""


def pose_difference(
    view: PanoramaFeatures,
    current: PanoramaFeatures,
    *,
    min_inliers: int = MIN_INLIERS,
    min_fraction: float = MIN_INLIER_FRACTION,
    column_check: bool = COLUMN_CHECK,
) -> PoseDiff:
    """D(z_i, z_k): rotation and direction of translation from the two panoramas' features.

    ORB matches do not depend on the rotation (the descriptors do not see a horizontal
    shift), so a few rotation hypotheses (:func:`_rotation_candidates`) are each tried with
    the 1-point RANSAC; the one with the most inliers wins.

    Args:
        view: features of the stored view ``z_i``.
        current: features of the current panorama ``z_k``.
        min_inliers, min_fraction: the feasibility test (see the module docstring).
        column_check: whether the column-profile check may make a pair feasible that the
            features reject (off: the features' estimate alone).

    Returns:
        The estimate with its reliability (see :class:`PoseDiff`); about 1 ms.
    """
    if len(view.descriptors) < 2 or len(current.descriptors) < 2:
        qi = ti = np.zeros(0, np.int64)
    else:
        qi, ti = match_features(current, view)
    return pose_from_matches(view, current, qi, ti, min_inliers, min_fraction, column_check)


def pose_from_matches(
    view: PanoramaFeatures,
    current: PanoramaFeatures,
    qi: np.ndarray,
    ti: np.ndarray,
    min_inliers: int = MIN_INLIERS,
    min_fraction: float = MIN_INLIER_FRACTION,
    column_check: bool = COLUMN_CHECK,
) -> PoseDiff:
    """:func:`pose_difference` given the matches ``(qi, ti)`` of :func:`match_features`
    (indices into ``current`` and ``view``; empty when either has fewer than 2 features,
    or to skip the features: then only the column check can make the pair feasible)."""
    corr = _profile_correlation(view, current)
    rotation, _peak = _rotation_from_correlation(corr / view.profile.shape[0])
    nothing = PoseDiff(rotation, float("nan"), 0, 0, 0.0, float("inf"), False, False)
    if len(qi) == 0:
        return _with_columns(view, current, nothing, None) if column_check else nothing
    col_k, col_i, v_k, v_i = _usable(view, current, qi, ti)
    bearings = _Bearings.of(col_k, col_i, v_k, v_i)
    best = nothing
    tried: list[float] = []
    for rot in _rotation_candidates(corr, col_k, col_i):
        if any(abs((rot - t + np.pi) % (2.0 * np.pi) - np.pi) < np.radians(1.0) for t in tried):
            continue
        tried.append(rot)
        agree = bearings.agreeing(rot)
        n_match = int(agree.sum())
        # A rotation's estimate has at most n_match inliers and is feasible only with
        # n_match >= min_inliers: skip those that cannot win the comparison below.
        if n_match <= best.inliers and (best.feasible or n_match < min_inliers):
            continue
        est = _direction_given_rotation(rot, bearings, agree, min_inliers, min_fraction)
        if (est.feasible, est.inliers) > (best.feasible, best.inliers):
            best = est
    best = _with_geometry(view, current, best)
    return _with_columns(view, current, best, bearings) if column_check else best


def match_bearings(
    view: PanoramaFeatures, current: PanoramaFeatures, qi: np.ndarray, ti: np.ndarray
) -> _Bearings | None:
    """The usable matches ``(qi, ti)`` (:func:`match_features`) as :func:`pose_from_matches`
    reads them, for :func:`with_column_estimate`; None without matches."""
    return _Bearings.of(*_usable(view, current, qi, ti)) if len(qi) else None


def _usable(
    view: PanoramaFeatures, current: PanoramaFeatures, qi: np.ndarray, ti: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(columns in current, columns in view, row offsets in current, in view) of the matches
    with both row offsets at least :data:`MIN_ROW_OFFSET_PX` on the same side of the
    horizon."""
    v_k, v_i = current.rows[qi], view.rows[ti]
    ok = (np.abs(v_k) >= MIN_ROW_OFFSET_PX) & (np.abs(v_i) >= MIN_ROW_OFFSET_PX)
    ok &= np.sign(v_k) == np.sign(v_i)
    return current.columns[qi][ok], view.columns[ti][ok], v_k[ok], v_i[ok]


def _with_columns(
    view: PanoramaFeatures, current: PanoramaFeatures, est: PoseDiff, bearings: _Bearings | None
) -> PoseDiff:
    """``est`` completed by the column-profile estimate (:mod:`core.views.columns`;
    :func:`with_column_estimate`): kept if it is feasible and the columns support it,
    otherwise the columns' where that one is feasible or agrees with the features. The
    check is skipped where its verdict could not change ``est``: a feasible one the current
    panorama's columns cannot judge."""
    if view.wall_columns is None or current.wall_columns is None:
        return est
    if est.feasible and not _columns_judge(current):
        return est
    col = column_pose_difference(view.wall_columns, current.wall_columns)
    return with_column_estimate(view, current, est, col, bearings)


def _agree_at_columns_rotation(col: ColumnEstimate, bearings: _Bearings | None) -> bool:
    """Whether, for a view the columns put nearer than :data:`CONSENSUS_NEAR`, the features'
    direction at the columns' rotation agrees with the columns (:func:`estimates_agree`)."""
    if bearings is None or float(np.hypot(*col.translation)) >= CONSENSUS_NEAR:
        return False
    agree = bearings.agreeing(col.rotation)
    at_col = _direction_given_rotation(
        col.rotation, bearings, agree, MIN_INLIERS, MIN_INLIER_FRACTION
    )
    return estimates_agree(at_col, col)


def _columns_judge(current: PanoramaFeatures) -> bool:
    """Whether the column check's lack of support counts against the features: the current
    panorama has :data:`MIN_JUDGING_COLUMNS` columns to vote with."""
    cols = current.wall_columns
    return cols is not None and len(cols.chosen) >= MIN_JUDGING_COLUMNS


def with_column_estimate(
    view: PanoramaFeatures,
    current: PanoramaFeatures,
    est: PoseDiff,
    col: ColumnEstimate | None,
    bearings: _Bearings | None = None,
) -> PoseDiff:
    """The features' estimate ``est`` completed by the column check's ``col`` (computed by
    the caller). A feasible ``est`` stays so only where ``col`` fits at least
    :data:`MIN_SUPPORTING_COLUMNS` geometric columns, or the current panorama has fewer than
    :data:`MIN_JUDGING_COLUMNS` columns to vote with (else it is infeasible: no ``col`` with
    fewer is feasible or agrees). Otherwise: ``est`` if ``col`` is neither feasible nor in
    agreement with it (:func:`estimates_agree`, with :data:`CONSENSUS`) nor, for a near
    view, with the features at its own rotation (``bearings``: :func:`match_bearings`; None
    skips that); otherwise ``col``'s
    rotation, direction and distance, with its agreeing columns as ``inliers`` and agreeing
    over geometric columns as ``fraction`` -- except where ``col`` puts the view at least
    :data:`FREE_FLOOR_MIN_DISTANCE` away and the free-floor test fails
    (:func:`free_floor_between`, with :data:`FREE_FLOOR`): then ``est``.
    :func:`pose_difference` is this with the column check computed for every pair whose
    verdict it can change."""
    if est.feasible:
        supported = col is not None and col.geometric >= MIN_SUPPORTING_COLUMNS
        return est if supported or not _columns_judge(current) else replace(est, feasible=False)
    if col is None:
        return est
    if not col.feasible and not (
        CONSENSUS and (estimates_agree(est, col) or _agree_at_columns_rotation(col, bearings))
    ):
        return est
    dist = float(np.hypot(*col.translation))
    at = bool(dist < AT_VIEW_DISTANCE and view_similarity(view, current) >= AT_VIEW_SIMILARITY)
    direction = stable.arctan2(col.translation[1], col.translation[0])
    if (
        FREE_FLOOR
        and dist >= FREE_FLOOR_MIN_DISTANCE
        and not free_floor_between(view, current, col.rotation, direction, dist)
    ):
        return est
    return replace(
        est,
        rotation=col.rotation,
        direction=float("nan") if at else direction,
        inliers=col.agreeing,
        fraction=col.agreeing / max(col.geometric, 1),
        at_view=at,
        feasible=True,
        distance=dist,
    )


def estimates_agree(est: PoseDiff, col: ColumnEstimate) -> bool:
    """Whether the features' best hypothesis ``est`` and the column check's ``col`` name the
    same pose difference: rotations within :data:`CONSENSUS_ROTATION_DEG`, directions within
    :data:`CONSENSUS_DIRECTION_DEG`, each with its least support
    (:data:`CONSENSUS_MIN_INLIERS` inliers, :data:`CONSENSUS_MIN_GEOMETRIC` geometric
    columns), the columns' walls not standing in free floor. False where the features give
    no direction."""
    if est.inliers < CONSENSUS_MIN_INLIERS or col.geometric < CONSENSUS_MIN_GEOMETRIC:
        return False
    if not col.consistent:  # the columns' own free-floor test (core.views.columns)
        return False
    if not np.isfinite(est.direction):
        return False
    col_direction = stable.arctan2(col.translation[1], col.translation[0])
    return bool(
        abs(wrap_angle(est.rotation - col.rotation)) < np.radians(CONSENSUS_ROTATION_DEG)
        and abs(wrap_angle(est.direction - col_direction)) < np.radians(CONSENSUS_DIRECTION_DEG)
    )


def free_floor_between(
    view: PanoramaFeatures,
    current: PanoramaFeatures,
    rotation: float,
    direction: float,
    distance: float,
) -> bool:
    """Whether each panorama sees the floor free towards the other pose for at least
    :data:`FREE_FLOOR_FRACTION` of ``distance``: the largest free range
    (:attr:`PanoramaFeatures.free`) within :data:`FREE_FLOOR_COLUMNS` columns of
    ``direction`` in the current panorama, and of the reverse bearing
    ``direction + pi - rotation`` in the stored view. A wall between the two poses stands
    nearer than that in one of them: the pair was an alias (two rooms or corridors alike)
    seen through the wall. True where either panorama has no free ranges.

    Args:
        view, current: the stored view's and the current panorama's features.
        rotation: theta_i - theta_k, radians.
        direction: bearing of the view's position in the current frame, radians.
        distance: estimated distance to the view, camera heights.
    """
    if view.free is None or current.free is None:
        return True
    need = FREE_FLOOR_FRACTION * distance
    return bool(
        _free_towards(current.free, direction) >= need
        and _free_towards(view.free, direction + np.pi - rotation) >= need
    )


def _free_towards(free: np.ndarray, bearing: float) -> float:
    """Largest of the (W,) free ranges ``free`` within :data:`FREE_FLOOR_COLUMNS` columns of
    ``bearing`` (radians, in the panorama's frame)."""
    j = int(np.rint(bearing / COLUMN_RAD))
    cols = np.arange(j - FREE_FLOOR_COLUMNS, j + FREE_FLOOR_COLUMNS + 1) % WIDTH
    return float(free[cols].max())


def _with_geometry(view: PanoramaFeatures, current: PanoramaFeatures, est: PoseDiff) -> PoseDiff:
    """Add the distance along the direction; the pair stays feasible only where the floor
    outlines agree there (:data:`MIN_GEOMETRY`, :data:`MAX_CONFLICT`)."""
    if not est.feasible:
        return est
    if est.at_view:
        # Little parallax: at the view -- or only far features matched (a corridor seen
        # along its axis; its floor outline matches itself shifted along it, so the outline
        # cannot tell). Only near-identical panoramas count as being at the view.
        if view_similarity(view, current) >= AT_VIEW_SIMILARITY:
            return replace(est, distance=0.0, geometry=1.0)
        return replace(est, feasible=False, at_view=False)
    dist, geo, conflict = distance_along(view, current, est.rotation, est.direction)
    ok = not GEOMETRY_GATE or (geo >= MIN_GEOMETRY and conflict <= MAX_CONFLICT)
    at = bool(
        ok and dist < AT_VIEW_DISTANCE and view_similarity(view, current) >= AT_VIEW_SIMILARITY
    )
    return replace(
        est,
        distance=dist,
        geometry=geo,
        feasible=bool(ok),
        at_view=at,
        direction=float("nan") if at else est.direction,
    )
