"""The recycling controller finds the trash can."""

from __future__ import annotations

from core.nav.recycle import run_recycle
from core.world import load_world


def test_recycle_reaches_can_at_a():
    world = load_world().with_trash_can_at("A")
    result = run_recycle(world, seed=0, max_steps=1500)
    assert result.success
    assert result.final_distance_m <= 1.25
    assert result.path_length_m > 1.0
