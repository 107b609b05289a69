"""Pose difference on rendered panoramas with known poses."""

from __future__ import annotations

from dataclasses import astuple

import numpy as np
import pytest

from core.sim.camera import render_panorama
from core.sim.lighting import Lighting
from core.views.cache import MemoryPoseDiffCache
from core.views.posediff import estimate_rotation, extract_features, pose_difference
from core.views.scan import StoredViewIndex, scan
from core.world import load_world


@pytest.fixture(scope="module")
def world():
    return load_world()


def _feat(world, pose):
    return extract_features(render_panorama(world, pose, Lighting.neutral()))


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize("k", [1, 2, 3, 7, 180, 400])
def test_pure_rotation_is_exact(world, k):
    base = (10.0, 9.0, 0.3)
    turned = (10.0, 9.0, 0.3 + k * 2 * np.pi / 720)
    rot, _ = estimate_rotation(_feat(world, turned), _feat(world, base))
    assert abs(_wrap(rot - k * 2 * np.pi / 720)) < 1e-6
    d = pose_difference(_feat(world, turned), _feat(world, base))
    assert abs(_wrap(d.rotation - k * 2 * np.pi / 720)) < 1e-6
    assert d.at_view and d.feasible


def test_direction_error_nearby_poses(world):
    rng = np.random.default_rng(3)
    errors, feasible = [], 0
    for _ in range(24):
        x, y = rng.uniform(7, 15), rng.uniform(7, 13)  # room A
        step = rng.uniform(0.8, 2.0)
        ang = rng.uniform(-np.pi, np.pi)
        cur = (x, y, rng.uniform(-np.pi, np.pi))
        view = (x + step * np.cos(ang), y + step * np.sin(ang), rng.uniform(-np.pi, np.pi))
        d = pose_difference(_feat(world, view), _feat(world, cur))
        if d.feasible:
            feasible += 1
            errors.append(abs(_wrap(d.direction - (ang - cur[2]))))
    assert feasible >= 8
    errors = np.degrees(errors)
    assert np.median(errors) < 10.0
    assert np.mean(errors > 45.0) <= 0.15  # false feasibility among nearby pairs


def test_scan_and_cache_roundtrip(world, tmp_path):
    feats = [_feat(world, (x, 4.0, 0.0)) for x in (6.0, 12.0, 20.0, 28.0)]
    idx = StoredViewIndex.build(feats, np.random.default_rng(0))
    found = scan(_feat(world, (12.0, 4.0, 1.0)), idx, top_k=2)
    assert 1 in found
    cache = MemoryPoseDiffCache()
    cache.put(0, 1, found[1])
    cache.save(tmp_path / "c.npz")
    again = MemoryPoseDiffCache.load(tmp_path / "c.npz").get(0, 1)
    assert again is not None and again.feasible == found[1].feasible
    assert np.isclose(again.rotation, found[1].rotation)


def test_column_ranges_match_ray_cast(world):
    from core.geometry import cast_rays
    from core.views.posediff import COLUMN_RAD, column_ranges

    pose = (10.0, 9.0, 0.3)
    rho = column_ranges(render_panorama(world, pose, Lighting.neutral()))
    ang = pose[2] + np.arange(720) * COLUMN_RAD
    dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    truth = cast_rays(np.array(pose[:2]), dirs, world.segments.a, world.segments.b, 60.0)
    ok = np.isfinite(rho)
    assert ok.mean() > 0.9
    rel = np.abs(rho[ok] / truth.distance[ok] - 1.0)
    assert np.median(rel) < 0.03 and np.percentile(rel, 90) < 0.06


def test_column_ranges_rarely_take_a_far_wall_for_floor(world):
    """Over renders at every 5th topological node, few known ranges are off by more than
    10% (voting each row's floor grey over all columns put false edges on far walls: 3.5%
    of the ranges on the capture grid, against 1.75% now)."""
    from core.geometry import cast_rays
    from core.views.posediff import COLUMN_RAD, column_ranges

    rng = np.random.default_rng(3)
    bad, known = 0, 0
    for xy in np.asarray(world.nodes.xy)[::5]:
        pose = (xy[0], xy[1], rng.uniform(-np.pi, np.pi))
        rho = column_ranges(render_panorama(world, pose, Lighting.neutral()))
        ang = pose[2] + np.arange(720) * COLUMN_RAD
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        truth = cast_rays(np.array(pose[:2]), dirs, world.segments.a, world.segments.b, 60.0)
        ok = np.isfinite(rho)
        bad += int((np.abs(np.log(rho[ok] / truth.distance[ok])) > 0.1).sum())
        known += int(ok.sum())
    assert known > 400 * len(np.asarray(world.nodes.xy)[::5])
    assert bad / known < 0.025


def test_free_ranges_are_zero_at_near_walls_and_unbounded_past_the_far_ones(world):
    """The free floor per column (what estimator 11's free-floor test reads): 0 where the
    wall stands nearer than the image's bottom row shows (the floor edge below the image),
    infinite past :data:`~core.views.outline.RHO_MAX`, and the known ranges elsewhere."""
    from core.geometry import cast_rays
    from core.views.outline import RHO_MAX, column_ranges, free_ranges, known_ranges
    from core.views.panorama import COLUMN_RAD, FOCAL_PX, HEIGHT

    nearest = FOCAL_PX / (HEIGHT // 2)  # camera heights: the bottom row's range
    for pose in [(5.4, 10.0, 0.0), (4.0, 4.0, 0.5)]:  # beside room A's west wall; a corner
        pano = render_panorama(world, pose, Lighting.neutral())
        free = free_ranges(pano)
        ang = pose[2] + np.arange(720) * COLUMN_RAD
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        truth = cast_rays(np.array(pose[:2]), dirs, world.segments.a, world.segments.b, 60.0)
        near = truth.distance < 0.95 * nearest
        assert near.sum() > 250 and np.all(free[near] == 0.0)
        np.testing.assert_array_equal(known_ranges(free), column_ranges(pano))
    far = truth.distance > 1.1 * RHO_MAX  # along the south corridor from its west end
    assert far.sum() > 10 and np.all(np.isinf(free[far]))


def test_distance_estimate_nearby(world):
    rng = np.random.default_rng(11)
    errs = []
    for _ in range(12):
        x, y = rng.uniform(8, 14), rng.uniform(7, 12)  # room A
        step, ang = rng.uniform(1.0, 2.5), rng.uniform(-np.pi, np.pi)
        cur = (x, y, rng.uniform(-np.pi, np.pi))
        view = (x + step * np.cos(ang), y + step * np.sin(ang), rng.uniform(-np.pi, np.pi))
        d = pose_difference(_feat(world, view), _feat(world, cur))
        if d.feasible and not d.at_view:
            errs.append(abs(d.distance - step))
    assert len(errs) >= 5
    assert np.median(errs) < 0.3  # camera heights (1 m)


def _rendered_features(world, count, seed):
    """Features of ``count`` panoramas at random topological nodes with random headings."""
    rng = np.random.default_rng(seed)
    xy = np.asarray(world.nodes.xy)
    picks = rng.integers(len(xy), size=count)
    return [_feat(world, (*xy[i], rng.uniform(-np.pi, np.pi))) for i in picks]


def test_match_features_equals_opencv_cross_check(world):
    import cv2

    from core.views.hamming import MAX_HAMMING
    from core.views.posediff import match_features

    feats = _rendered_features(world, 8, seed=5)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    for a, b in zip(feats[:-1], feats[1:], strict=True):
        found = bf.match(a.descriptors, b.descriptors)
        ref = sorted((m.queryIdx, m.trainIdx) for m in found if m.distance <= MAX_HAMMING)
        qa, tb = match_features(a, b)
        assert list(zip(qa.tolist(), tb.tolist(), strict=True)) == ref
        assert len(ref) > 20


def _same_estimate(a, b) -> bool:
    """Field-by-field equality of two PoseDiff, NaN equal to NaN."""
    return all(
        x == y or (isinstance(x, float) and np.isnan(x) and np.isnan(y))
        for x, y in zip(astuple(a), astuple(b), strict=True)
    )


def test_scan_equals_pose_difference_on_its_candidates(world):
    """The early exit in scan changes nothing: the same feasible views and estimates as
    pose_difference on the top_k candidates, and as checking every view with top_k = all."""
    views = _rendered_features(world, 40, seed=7)
    index = StoredViewIndex.build(views, np.random.default_rng(0))
    rng = np.random.default_rng(8)
    xy = np.asarray(world.nodes.xy)
    found_any = 0
    for i in rng.integers(len(xy), size=4):
        pose = (xy[i][0] + rng.uniform(-0.3, 0.3), xy[i][1] + rng.uniform(-0.3, 0.3), 1.0)
        current = _feat(world, pose)
        every = {k: pose_difference(v, current) for k, v in enumerate(views)}
        full = scan(current, index, top_k=len(views))
        assert set(full) == {k for k, d in every.items() if d.feasible}
        assert all(_same_estimate(full[k], every[k]) for k in full)
        order = index.ranking(current)[:8]
        top = scan(current, index, top_k=8)
        assert set(top) == {int(k) for k in order if every[int(k)].feasible}
        assert all(_same_estimate(top[k], every[k]) for k in top)
        found_any += len(top)
    assert found_any > 0


def test_score_fields_equal_the_whole_grid_reference(world):
    """The outline's closeness evaluated on its bounding box and the free-floor test as an
    erosion give the same fields as the plain computation over the whole grid."""
    import cv2

    from core.views import outline as ol
    from core.views import panorama as pn

    def reference(rho):
        n = 2 * ol.FIELD_HALF
        ok = np.isfinite(rho)
        occ = np.full((n, n), 255, np.uint8)
        px = np.rint(rho[ok] * pn.COLUMN_COS[ok] / ol.CELL + ol.FIELD_HALF).astype(np.int64)
        py = np.rint(rho[ok] * pn.COLUMN_SIN[ok] / ol.CELL + ol.FIELD_HALF).astype(np.int64)
        inside = (px >= 0) & (px < n) & (py >= 0) & (py < n)
        occ[py[inside], px[inside]] = 0
        dist = cv2.distanceTransform(occ, cv2.DIST_L2, 3) * ol.CELL
        r_free = np.where(ok, rho, 0.0)
        poly = np.column_stack([r_free * pn.COLUMN_COS, r_free * pn.COLUMN_SIN]) / ol.CELL
        poly += ol.FIELD_HALF
        free = np.zeros((n, n), np.uint8)
        cv2.fillPoly(free, [np.rint(poly).astype(np.int32)], 255)
        depth = cv2.distanceTransform(free, cv2.DIST_L2, 3) * ol.CELL
        conflict = (depth > ol.FREE_MARGIN).astype(np.float32) * ol.CONFLICT_WEIGHT
        coarse = np.clip(1.0 - dist / ol.COARSE_TOL, 0.0, None) - conflict
        fine = np.clip(1.0 - (dist / ol.FINE_TOL) ** 2, 0.0, None) - conflict
        return coarse, fine

    for f in _rendered_features(world, 6, seed=9):
        for got, want in zip(f.fields(), reference(f.rho), strict=True):
            assert got.dtype == want.dtype == np.float32
            assert np.ascontiguousarray(got).tobytes() == want.tobytes()
        padded = f.padded_fields()[0]
        assert padded.shape == (2 * ol.FIELD_HALF + 2,) * 2
        assert not padded[0].any() and not padded[-1].any()
        assert not padded[:, 0].any() and not padded[:, -1].any()


def test_peaks_and_median_helpers_match_their_plain_forms():
    from core.views.posediff import _median, _peaks

    def peaks_reference(values, count, guard):
        picked = []
        n = len(values)
        for idx in np.argsort(-values, kind="stable"):
            if all(min(abs(int(idx) - p), n - abs(int(idx) - p)) >= guard for p in picked):
                picked.append(int(idx))
                if len(picked) == count:
                    break
        return picked

    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(5, 60))
        values = rng.integers(0, 6, n).astype(np.float64)  # many ties
        count, guard = int(rng.integers(1, 4)), int(rng.integers(1, 8))
        assert _peaks(values, count, guard) == peaks_reference(values, count, guard)
        x = rng.normal(size=int(rng.integers(1, 40)))
        assert _median(x) == float(np.median(x))


def _infeasible_features(rotation: float, direction: float, inliers: int):
    from core.views.posediff import PoseDiff

    return PoseDiff(rotation, direction, 40, inliers, 0.2, 0.3, False, False)


def _column_guess(rotation: float, direction: float, geometric: int, agreeing: int = 20):
    from core.views.columns import ColumnEstimate

    t = 3.0 * np.array([np.cos(direction), np.sin(direction)])
    return ColumnEstimate(rotation, t, geometric, agreeing)


def test_agreeing_features_and_columns_make_a_pair_feasible(monkeypatch):
    from core.views import posediff as pd

    view = cur = pd.extract_features(np.full((120, 720), 128, np.uint8))
    est = _infeasible_features(0.10, 1.00, inliers=10)
    col = _column_guess(0.12, 1.05, geometric=80)
    assert not col.feasible  # neither test alone accepts the pair
    got = pd.with_column_estimate(view, cur, est, col)
    assert got.feasible and not got.at_view
    assert got.rotation == pytest.approx(0.12) and got.direction == pytest.approx(1.05)
    assert got.distance == pytest.approx(3.0) and got.inliers == 20
    # they must agree, each with its least support
    for other_est, other_col in (
        (_infeasible_features(0.12 + np.radians(7), 1.00, 10), col),  # rotations 7 deg apart
        (_infeasible_features(0.10, 1.05 + np.radians(21), 10), col),  # directions 21 apart
        (_infeasible_features(0.10, 1.00, 5), col),  # 5 inliers
        (est, _column_guess(0.12, 1.05, geometric=59)),  # 59 geometric columns
        (_infeasible_features(0.10, float("nan"), 10), col),  # no direction
    ):
        assert not pd.estimates_agree(other_est, other_col)
        assert not pd.with_column_estimate(view, cur, other_est, other_col).feasible
    # rotations wrap: -179 and +179 degrees agree
    assert pd.estimates_agree(
        _infeasible_features(np.radians(-179), 1.0, 10), _column_guess(np.radians(179), 1.0, 80)
    )
    monkeypatch.setattr(pd, "CONSENSUS", False)
    assert not pd.with_column_estimate(view, cur, est, col).feasible


def test_consensus_links_the_corridor_to_door_a(world, monkeypatch):
    """From the corridor pose beside door A (12, 4) to the doorway view (11, 5), 1.4 m away:
    the features and the columns each reject most headings; their agreement accepts some,
    and every accepted estimate points within 20 degrees of the doorway."""
    from core.views import posediff as pd

    rng = np.random.default_rng(1)
    pairs = []
    for _ in range(8):
        tv, tc = rng.uniform(-np.pi, np.pi, 2)
        view, cur = _feat(world, (11.0, 5.0, tv)), _feat(world, (12.0, 4.0, tc))
        pairs.append((view, cur, np.arctan2(1.0, -1.0) - tc))
    with_consensus = [pd.pose_difference(v, c) for v, c, _ in pairs]
    monkeypatch.setattr(pd, "CONSENSUS", False)
    without = [pd.pose_difference(v, c) for v, c, _ in pairs]
    n_with = sum(d.feasible for d in with_consensus)
    assert n_with >= 3 and n_with > sum(d.feasible for d in without)
    for d, (_, _, truth) in zip(with_consensus, pairs, strict=True):
        if d.feasible:
            assert np.degrees(abs(_wrap(d.direction - truth))) < 20.0


def test_near_pairs_also_agree_at_the_columns_rotation(world, monkeypatch):
    """From the three corridor poses in front of door A to the doorway view, over drawn
    headings: trying the features at the columns' rotation for near views links more pairs
    than the features' own rotation alone, and no link points more than 45 degrees off (the
    experiments' test of a false direction)."""
    from core.views import posediff as pd

    rng = np.random.default_rng(11)
    pairs = []
    for side in ((10.0, 4.0), (11.0, 4.0), (12.0, 4.0)):
        for _ in range(6):
            tv, tc = rng.uniform(-np.pi, np.pi, 2)
            view, cur = _feat(world, (11.0, 5.0, tv)), _feat(world, (*side, tc))
            pairs.append((view, cur, np.arctan2(5.0 - side[1], 11.0 - side[0]) - tc))
    near = [pd.pose_difference(v, c) for v, c, _ in pairs]
    monkeypatch.setattr(pd, "CONSENSUS_NEAR", 0.0)
    own_rotation_only = [pd.pose_difference(v, c) for v, c, _ in pairs]
    assert sum(d.feasible for d in near) > sum(d.feasible for d in own_rotation_only)
    for d, (_, _, truth) in zip(near, pairs, strict=True):
        if d.feasible:
            assert np.degrees(abs(_wrap(d.direction - truth))) < 45.0


def test_corridor_aliases_need_the_columns_support(world):
    """The north and south corridors are alike in shape, and their features match each other
    across the 12 m between them; their walls' column profiles do not. Since estimator 9, a
    pair the features find feasible stays so only where the column check fits some geometric
    column, wherever the current panorama has columns enough to judge by. That rejects these
    aliases and keeps the same poses' right views."""
    from core.views.capture import capture_grid
    from core.views.columns import column_pose_difference
    from core.views.posediff import (
        MIN_JUDGING_COLUMNS,
        MIN_SUPPORTING_COLUMNS,
        match_features,
        pose_from_matches,
    )

    cap = capture_grid(world, np.random.default_rng([0, 0]))  # the teaching experiment's
    xy = np.round(cap.poses[:, :2]).astype(int)
    at = {tuple(p): i for i, p in enumerate(xy.tolist())}
    feats: dict[int, object] = {}

    def features(p: tuple[int, int]):
        i = at[p]
        if i not in feats:
            feats[i] = extract_features(cap.panoramas[i])
        return feats[i]

    # (current pose, stored view's pose): south corridor seeing a north corridor view
    aliases = [((14, 4), (9, 16)), ((11, 4), (13, 16)), ((14, 4), (8, 16)), ((22, 4), (15, 16))]
    for cur, view in aliases:
        v, c = features(view), features(cur)
        qi, ti = match_features(c, v)
        alone = pose_from_matches(v, c, qi, ti, column_check=False)
        assert alone.feasible, (cur, view)  # the features alias the two corridors
        col = column_pose_difference(v.wall_columns, c.wall_columns)
        assert col is None or col.geometric < MIN_SUPPORTING_COLUMNS, (cur, view)
        # judged where the current panorama has columns enough to vote with; (22, 4) has 5
        judged = len(c.wall_columns.chosen) >= MIN_JUDGING_COLUMNS
        assert judged == (cur != (22, 4)), (cur, view)
        assert pose_difference(v, c).feasible == (not judged), (cur, view)
    # right views a metre or two along the same corridor stay feasible
    for cur, view in [((14, 4), (12, 4)), ((11, 4), (12, 4)), ((22, 4), (20, 4))]:
        d = pose_difference(features(view), features(cur))
        assert d.feasible and not d.at_view, (cur, view)


def test_free_floor_test_rejects_the_column_routes_aliases_through_walls(world, monkeypatch):
    """Estimator 11: a far pair that the column check or the consensus makes feasible stays so
    only where each panorama sees free floor towards the other pose. These three pairs of the
    teaching experiment's capture poses lie behind walls (room A to the south corridor, B to A,
    the Lab to B) and were feasible by the columns; the test removes them, and with the true
    geometry it says the same, while it passes pairs in line of sight as far apart."""
    from core.views import posediff as pd
    from core.views.capture import capture_grid

    cap = capture_grid(world, np.random.default_rng([0, 0]))  # the teaching experiment's
    xy = np.round(cap.poses[:, :2]).astype(int)
    at = {tuple(p): i for i, p in enumerate(xy.tolist())}

    def truth(cur: tuple[int, int], view: tuple[int, int]) -> tuple[float, float, float]:
        """(rotation, direction, distance) from the hidden poses; distances in camera
        heights, which are metres here (the camera is 1 m above the floor)."""
        (xk, yk, hk), (xi, yi, hi) = cap.poses[at[cur]], cap.poses[at[view]]
        return _wrap(hi - hk), _wrap(np.arctan2(yi - yk, xi - xk) - hk), np.hypot(xi - xk, yi - yk)

    for cur, view in [((13, 8), (7, 4)), ((14, 22), (9, 14)), ((20, 10), (9, 19))]:
        v, c = extract_features(cap.panoramas[at[view]]), extract_features(cap.panoramas[at[cur]])
        monkeypatch.setattr(pd, "FREE_FLOOR", False)
        before = pd.pose_difference(v, c)
        assert before.feasible and before.distance >= pd.FREE_FLOOR_MIN_DISTANCE, (cur, view)
        monkeypatch.setattr(pd, "FREE_FLOOR", True)
        assert not pd.pose_difference(v, c).feasible, (cur, view)
        assert not pd.free_floor_between(v, c, *truth(cur, view)), (cur, view)
    for cur, view in [((6, 4), (14, 4)), ((18, 6), (18, 13)), ((8, 10), (14, 12))]:
        v, c = extract_features(cap.panoramas[at[view]]), extract_features(cap.panoramas[at[cur]])
        assert pd.free_floor_between(v, c, *truth(cur, view)), (cur, view)
