"""A reactive wander behaviour with obstacle avoidance, from sonar, IR and bumpers.

It drives forward, bends away from near readings, turns on the spot when the way
ahead is blocked, and backs off after a bump. Specular sonar misses make walls
look far; the IR ring and the bumpers catch what the sonar misses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Wanderer:
    """Chooses ``(v m/s, omega rad/s)`` from one observation at a time."""

    rng: np.random.Generator
    cruise_speed: float = 0.45
    turn_rate: float = 1.0
    clearance: float = 0.9  # metres ahead below which it turns on the spot
    _backing: int = 0
    _spin: float = 0.0
    _bias: float = 0.0

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One command from the latest observation (see :mod:`core.sim.env`)."""
        sonar = np.minimum(obs["sonar"], 6.5).astype(np.float64)
        ir = obs["ir"].astype(np.float64)
        # IR sees what specular sonar misses, at short range.
        near = np.where(ir < 0.79, np.minimum(sonar, ir), sonar)
        if obs["bumpers"].any():
            self._backing = 6
            self._spin = self.turn_rate * self.rng.choice([-1.0, 1.0])
        if self._backing > 0:
            self._backing -= 1
            return np.array([-0.15, self._spin])
        # Python floats for the few scalars: min is exact in any order, and each side's
        # mean keeps numpy's own summation (np.add.reduce, then / 4, as .mean() does).
        n = near.tolist()
        front = min(n[15], n[0], n[1])
        if front < self.clearance:
            left = np.add.reduce(near[1:5]) / 4
            right = np.add.reduce(near[12:16]) / 4
            direction = 1.0 if left >= right else -1.0
            return np.array([0.0, direction * self.turn_rate])
        # Wander: a slowly varying random bias plus repulsion from the nearer side.
        self._bias = 0.9 * self._bias + 0.1 * self.rng.normal(0.0, 0.6)
        side_near = min(n[2], n[3]) - min(n[13], n[14])
        omega = self._bias + 0.6 * np.tanh(side_near)
        omega = min(max(omega, -self.turn_rate), self.turn_rate)
        speed = self.cruise_speed * min(1.0, (front - self.clearance * 0.5) / 1.5)
        return np.array([max(speed, 0.1), omega])
