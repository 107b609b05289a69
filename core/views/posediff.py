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
   matches -- or when the panoramas are near-identical after rotation (the robot is at the
   view: the direction is then undefined, NaN).

A cheap rotation-invariant signature (the magnitudes of the first :data:`SIGNATURE_HARMONICS`
Fourier coefficients of the column profiles) ranks the stored views for a scan; only the
best few are verified with features (:func:`scan`).

Frames: ``direction`` is the bearing of the stored view's position seen from the current
pose, in the current robot frame (radians, CCW from the heading); ``rotation`` is the stored
view's heading minus the current heading (radians).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = [
    "INLIER_DEG",
    "MIN_INLIERS",
    "MIN_INLIER_FRACTION",
    "PanoramaFeatures",
    "PoseDiff",
    "StoredViewIndex",
    "extract_features",
    "match_features",
    "estimate_rotation",
    "pose_difference",
    "scan",
]

WIDTH, HEIGHT = 720, 120
FOCAL_PX = 0.5 * HEIGHT / np.tan(np.radians(60.0) / 2.0)
"""Vertical focal length of the panorama (60 degree vertical field of view), pixels."""
COLUMN_RAD = 2.0 * np.pi / WIDTH
SIGNATURE_HARMONICS = 24
PAD = 24
"""Columns copied from the other end before detecting features (the panorama wraps)."""

MIN_ROW_OFFSET_PX = 4.0
"""Features this close to the horizon carry no distance ratio and are skipped."""
MIN_PARALLAX = 0.06
"""A match is informative when ``|u_k - r u_i|`` (translation over distance) exceeds this."""
INLIER_DEG = 12.0
MIN_INLIERS = 20
MIN_INLIER_FRACTION = 0.3
AT_VIEW_PARALLAX = 0.03
"""Median ``|u_k - r u_i|`` below which the two poses are taken to coincide."""

_ORB = None


def _orb() -> cv2.ORB:
    global _ORB  # a stateless detector, created once; no random state
    if _ORB is None:
        _ORB = cv2.ORB_create(
            nfeatures=700,
            scaleFactor=1.25,
            nlevels=4,
            edgeThreshold=15,
            patchSize=15,
            fastThreshold=4,
        )
    return _ORB


@dataclass(frozen=True)
class PanoramaFeatures:
    """What the pose difference needs from one panorama, computed once.

    Attributes:
        profile: (2, W) float32 zero-mean unit-norm column profiles (mean, std).
        profile_fft: (2, W // 2 + 1) complex64 their real FFTs.
        signature: (2 * SIGNATURE_HARMONICS,) float32 rotation-invariant unit vector.
        columns: (F,) float64 feature columns (0..W, sub-pixel).
        rows: (F,) float64 feature row offsets below the horizon, pixels.
        descriptors: (F, 32) uint8 ORB descriptors.
        bits: (F, 256) float32 the descriptors' bits (Hamming distances by one matmul).
        popcount: (F,) float32 set bits per descriptor.
    """

    profile: np.ndarray
    profile_fft: np.ndarray
    signature: np.ndarray
    columns: np.ndarray
    rows: np.ndarray
    descriptors: np.ndarray
    bits: np.ndarray
    popcount: np.ndarray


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
    """

    rotation: float
    direction: float
    matches: int
    inliers: int
    fraction: float
    parallax: float
    at_view: bool
    feasible: bool


def _profiles(panorama: np.ndarray) -> np.ndarray:
    img = panorama.astype(np.float32)
    prof = np.stack([img.mean(axis=0), img.std(axis=0)])
    prof -= prof.mean(axis=1, keepdims=True)
    prof /= np.linalg.norm(prof, axis=1, keepdims=True) + 1e-6
    return prof


def extract_features(panorama: np.ndarray) -> PanoramaFeatures:
    """Profiles, signature and ORB features of a (120, 720) uint8 panorama (~3 ms)."""
    panorama = np.ascontiguousarray(panorama, dtype=np.uint8)
    prof = _profiles(panorama)
    fft = np.fft.rfft(prof, axis=1).astype(np.complex64)
    mag = np.abs(fft[:, 1 : SIGNATURE_HARMONICS + 1]).ravel().astype(np.float32)
    mag /= np.linalg.norm(mag) + 1e-9
    padded = np.ascontiguousarray(np.hstack([panorama[:, -PAD:], panorama, panorama[:, :PAD]]))
    keypoints, desc = _orb().detectAndCompute(padded, None)
    if desc is None or not keypoints:
        cols = rows = np.zeros(0)
        desc = np.zeros((0, 32), np.uint8)
    else:
        pts = np.array([kp.pt for kp in keypoints], dtype=np.float64)
        cols = pts[:, 0] - PAD
        keep = (cols >= 0) & (cols < WIDTH)
        cols, rows, desc = cols[keep], pts[keep, 1] + 0.5 - HEIGHT / 2.0, desc[keep]
    bits = np.unpackbits(desc, axis=1).astype(np.float32)
    return PanoramaFeatures(
        prof.astype(np.float32), fft, mag, cols, rows, desc, bits, bits.sum(axis=1)
    )


def estimate_rotation(view: PanoramaFeatures, current: PanoramaFeatures) -> tuple[float, float]:
    """Rotation ``theta_i - theta_k`` by circular correlation of the column profiles.

    Returns:
        (rotation in radians in [-pi, pi), peak correlation in [-1, 1]).
    """
    corr = np.fft.irfft(np.conj(view.profile_fft) * current.profile_fft, n=WIDTH, axis=1)
    corr = corr.sum(axis=0) / view.profile.shape[0]
    m = int(np.argmax(corr))
    left, mid, right = corr[m - 1], corr[m], corr[(m + 1) % WIDTH]
    denom = left - 2.0 * mid + right
    frac = 0.5 * (left - right) / denom if denom < 0 else 0.0
    shift = m + float(np.clip(frac, -0.5, 0.5))
    rotation = (shift * COLUMN_RAD + np.pi) % (2.0 * np.pi) - np.pi
    return float(rotation), float(mid)


MAX_HAMMING = 64
"""Matches with more differing descriptor bits than this (of 256) are dropped."""


def match_features(a: PanoramaFeatures, b: PanoramaFeatures) -> tuple[np.ndarray, np.ndarray]:
    """Cross-checked nearest-neighbour matches by Hamming distance (one float32 matmul).

    Returns:
        (indices into ``a``, indices into ``b``), int64, equal lengths.
    """
    dist = a.popcount[:, None] + b.popcount[None, :] - 2.0 * (a.bits @ b.bits.T)
    ab = np.argmin(dist, axis=1)
    ba = np.argmin(dist, axis=0)
    ia = np.arange(len(ab))
    keep = (ba[ab] == ia) & (dist[ia, ab] <= MAX_HAMMING)
    return ia[keep], ab[keep]


def _peaks(values: np.ndarray, count: int, guard: int) -> list[int]:
    """Indices of the ``count`` highest circular local maxima, at least ``guard`` apart."""
    order = np.argsort(-values, kind="stable")
    picked: list[int] = []
    n = len(values)
    for idx in order:
        if all(min(abs(int(idx) - p), n - abs(int(idx) - p)) >= guard for p in picked):
            picked.append(int(idx))
            if len(picked) == count:
                break
    return picked


def _rotation_candidates(
    view: PanoramaFeatures, current: PanoramaFeatures, col_k: np.ndarray, col_i: np.ndarray
) -> list[float]:
    """Rotation hypotheses (radians): the profile correlation's best peaks and the modes of
    the matched features' column differences (far features move little but turn fully)."""
    corr = np.fft.irfft(np.conj(view.profile_fft) * current.profile_fft, n=WIDTH, axis=1)
    corr = corr.sum(axis=0)
    cands = [p * COLUMN_RAD for p in _peaks(corr, 2, 20)]
    if len(col_k):
        bins = 180
        diff = ((col_k - col_i) / WIDTH * bins) % bins
        hist = np.bincount(diff.astype(np.int64) % bins, minlength=bins).astype(np.float64)
        hist = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
        for p in _peaks(hist, 2, 5):
            near = np.abs(((diff - p - 0.5) + bins / 2) % bins - bins / 2) < 1.5
            offs = ((col_k - col_i)[near] % WIDTH) if near.any() else np.array([p * 4.0])
            ref = p * WIDTH / bins
            delta = ((offs - ref + WIDTH / 2) % WIDTH) - WIDTH / 2
            cands.append((ref + float(np.median(delta))) * COLUMN_RAD)
    return [float((c + np.pi) % (2.0 * np.pi) - np.pi) for c in cands]


def _direction_given_rotation(
    rotation: float,
    col_k: np.ndarray,
    col_i: np.ndarray,
    v_k: np.ndarray,
    v_i: np.ndarray,
    min_inliers: int,
    min_fraction: float,
) -> PoseDiff:
    """The 1-point RANSAC for the direction of translation with the rotation fixed."""
    th_k = col_k * COLUMN_RAD
    th_i = col_i * COLUMN_RAD + rotation
    dth = (th_i - th_k + np.pi) % (2.0 * np.pi) - np.pi
    ok = np.abs(dth) < np.radians(75.0)
    r = v_k / v_i
    ok &= (r > 0.25) & (r < 4.0)
    n_match = int(ok.sum())
    if n_match < 3:
        return PoseDiff(rotation, float("nan"), n_match, 0, 0.0, float("inf"), False, False)
    u_k = np.column_stack([np.cos(th_k[ok]), np.sin(th_k[ok])])
    u_i = np.column_stack([np.cos(th_i[ok]), np.sin(th_i[ok])])
    vec = u_k - r[ok, None] * u_i  # t / rho_k per match
    size = np.linalg.norm(vec, axis=1)
    informative = size > MIN_PARALLAX
    n_inf = int(informative.sum())
    median = float(np.median(size))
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
    agree = (hyp @ hyp.T) > cos_tol
    inl = agree[int(np.argmax(agree.sum(axis=1)))]
    total = vec_inf[inl].sum(axis=0)
    inl = (hyp @ (total / (np.linalg.norm(total) + 1e-12))) > cos_tol  # one refinement
    if inl.any():
        total = vec_inf[inl].sum(axis=0)
    n_in = int(inl.sum())
    fraction = n_in / n_inf
    return PoseDiff(
        rotation=rotation,
        direction=float(np.arctan2(total[1], total[0])),
        matches=n_match,
        inliers=n_in,
        fraction=float(fraction),
        parallax=float(np.median(size[informative][inl])) if n_in else float("inf"),
        at_view=False,
        feasible=bool(n_in >= min_inliers and fraction >= min_fraction),
    )


def pose_difference(
    view: PanoramaFeatures,
    current: PanoramaFeatures,
    *,
    min_inliers: int = MIN_INLIERS,
    min_fraction: float = MIN_INLIER_FRACTION,
) -> PoseDiff:
    """D(z_i, z_k): rotation and direction of translation from the two panoramas' features.

    ORB matches do not depend on the rotation (the descriptors do not see a horizontal
    shift), so a few rotation hypotheses (:func:`_rotation_candidates`) are each tried with
    the 1-point RANSAC; the one with the most inliers wins.

    Args:
        view: features of the stored view ``z_i``.
        current: features of the current panorama ``z_k``.
        min_inliers, min_fraction: the feasibility test (see the module docstring).

    Returns:
        The estimate with its reliability (see :class:`PoseDiff`); well under 1 ms.
    """
    rotation, _peak = estimate_rotation(view, current)
    nothing = PoseDiff(rotation, float("nan"), 0, 0, 0.0, float("inf"), False, False)
    if len(view.descriptors) < 2 or len(current.descriptors) < 2:
        return nothing
    qi, ti = match_features(current, view)
    if len(qi) == 0:
        return nothing
    v_k, v_i = current.rows[qi], view.rows[ti]
    ok = (np.abs(v_k) >= MIN_ROW_OFFSET_PX) & (np.abs(v_i) >= MIN_ROW_OFFSET_PX)
    ok &= np.sign(v_k) == np.sign(v_i)
    col_k, col_i = current.columns[qi][ok], view.columns[ti][ok]
    v_k, v_i = v_k[ok], v_i[ok]
    best = nothing
    tried: list[float] = []
    for rot in _rotation_candidates(view, current, col_k, col_i):
        if any(abs((rot - t + np.pi) % (2.0 * np.pi) - np.pi) < np.radians(1.0) for t in tried):
            continue
        tried.append(rot)
        est = _direction_given_rotation(rot, col_k, col_i, v_k, v_i, min_inliers, min_fraction)
        if (est.feasible, est.inliers) > (best.feasible, best.inliers):
            best = est
    return best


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
    """The feasible stored views for the current panorama (paper's equation (2)).

    The views are ranked by signature distance (one (V, S) matrix-vector product) and only
    the ``top_k`` nearest are verified with :func:`pose_difference`.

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
    for i in cand:
        d = pose_difference(index.features[int(i)], current)
        if d.feasible:
            out[int(i)] = d
    return out
