"""Pose difference on rendered panoramas with known poses."""

from __future__ import annotations

import numpy as np
import pytest

from core.sim.camera import render_panorama
from core.sim.lighting import Lighting
from core.views.cache import MemoryPoseDiffCache
from core.views.posediff import (
    StoredViewIndex,
    estimate_rotation,
    extract_features,
    pose_difference,
    scan,
)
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
    idx = StoredViewIndex.build(feats)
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
