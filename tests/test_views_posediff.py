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
