"""The vocabulary shared by perception, learning and navigation.

Order matters: arrays indexed by feature or direction use these orders everywhere
(the confusion matrix of issue #4 and Table 1 of the paper use FEATURES' order).
"""

from __future__ import annotations

FEATURES: tuple[str, ...] = ("wall", "opening", "door", "undefined")
"""Abstract features a virtual sensor can report, in index order 0..3."""

DIRECTIONS: tuple[str, ...] = ("front", "left", "back", "right")
"""Nominal directions relative to the robot's heading, in index order 0..3.

Direction ``k`` points at heading offset ``k * pi/2`` (counter-clockwise), so
front = 0, left = +pi/2, back = pi, right = -pi/2.
"""

FEATURE_INDEX: dict[str, int] = {name: i for i, name in enumerate(FEATURES)}
DIRECTION_INDEX: dict[str, int] = {name: i for i, name in enumerate(DIRECTIONS)}
