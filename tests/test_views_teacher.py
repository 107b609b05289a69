"""The emulated teacher on hand-made moves (built-in office map)."""

from __future__ import annotations

from core.views.teacher import EmulatedTeacher
from core.world import load_world


def test_teacher_signals():
    world = load_world()
    t = EmulatedTeacher(world, "B")  # door at (12, 17), north corridor below it
    assert t.signal((12.0, 16.0), (12.0, 18.0)) == 3.0  # into the destination
    assert t.signal((13.0, 16.0), (12.0, 16.0)) == 0.0  # corridor, towards the door
    assert t.signal((12.0, 16.0), (13.0, 16.0)) == -1.0  # corridor, away from the door
    assert t.signal((8.0, 8.0), (9.0, 9.0)) == -1.0  # in room A (wrong), not farther
    assert t.signal((9.0, 9.0), (8.0, 8.0)) == -2.0  # wrong room and away from the door
