"""Driving towards a target bearing, and round the wall or door frame that stops the robot.

The teaching controller (:mod:`server.teach_controller`) knows only the direction of its
target view, from the panoramas. It turns towards that bearing and drives; the straight
line to a view inside a room often clips the door frame, and the robot then pressed into the
jamb, backed off a centimetre, scanned, chose the same view and pressed again: a trace
on the built-in map stood 80 decisions at the Lab's west door. :class:`Homing` adds what a
robot can do from its bumpers alone: after a bump it backs off (if the bump was ahead, never
into a wall behind it) and slides along the obstacle, on the side of the tangent nearer the
target, for :attr:`HomingConfig.slide_steps` steps, and keeps that side while the bumps
follow one another, so it follows a wall or a frame round to the opening. It reads the
odometric heading, the bumpers and the target's bearing, nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import wrap_angle

__all__ = ["BACKOFF_SPEED", "SLIDE_TILT_RAD", "Homing", "HomingConfig", "contact_bearing"]

SLIDE_TILT_RAD = np.pi / 12
"""A slide along an obstacle leans this far away from it, so that the robot comes off it."""
BACKOFF_SPEED = -0.1
"""Speed of the step back after a bump, m/s."""


@dataclass(frozen=True)
class HomingConfig:
    """How the robot drives towards its target (the live app's defaults)."""

    speed: float = 0.3  # forward speed, m/s
    turn_gain: float = 2.0  # turn rate per radian of heading error, 1/s
    max_turn: float = 1.0  # rad/s
    aligned_rad: float = 0.35  # move forward only when facing the goal this well
    slide_steps: int = 15  # steps along an obstacle after a bump (0: none, only back off)
    slide_memory_steps: int = 60  # a bump within this many steps of the last slides the same way


def contact_bearing(bumpers: np.ndarray) -> float:
    """The bearing of a bump in the robot's frame, radians counter-clockwise from ahead.

    Args:
        bumpers: (n,) bool, at least one pressed; sector k is centred at ``k 2 pi / n``
            (:mod:`core.sim.robot`).

    Returns:
        The circular mean of the pressed sectors' centres.
    """
    pressed = np.flatnonzero(np.asarray(bumpers, dtype=bool))
    angles = pressed * (2.0 * np.pi / len(bumpers))
    return float(np.arctan2(np.sin(angles).sum(), np.cos(angles).sum()))


class Homing:
    """Velocity commands towards a goal heading, sliding along what the robot bumps into.

    One instance per run of the controller; :meth:`act` once per simulation step.
    """

    def __init__(self, config: HomingConfig | None = None) -> None:
        self.config = config or HomingConfig()
        self.slide_goal = 0.0  # odometric heading along the obstacle last bumped, rad
        self.slide_left = 0  # steps left sliding along it
        self.side = 0  # +1: slides at the contact's bearing + 90 degrees, -1: at - 90; 0: none yet
        self._since_bump = 0

    @property
    def sliding(self) -> bool:
        """Whether the robot is sliding along an obstacle now."""
        return self.slide_left > 0

    def act(self, heading: float, goal: float, bumpers: np.ndarray) -> tuple[float, float]:
        """``(v m/s, omega rad/s)`` for one step.

        Args:
            heading: the odometric heading now, rad.
            goal: the odometric heading of the target, rad.
            bumpers: (n,) bool, the bumpers now.
        """
        cfg = self.config
        self._since_bump += 1
        if np.any(bumpers):
            contact = self._bumped(heading, goal, bumpers)
            if np.cos(contact) > 0.0:  # hit ahead: back off first
                return (BACKOFF_SPEED, 0.0)
            # hit behind or beside: backing would press on; slide from this step on
        if self.slide_left > 0:
            self.slide_left -= 1
            goal = self.slide_goal
        error = float(wrap_angle(goal - heading))
        omega = float(np.clip(cfg.turn_gain * error, -cfg.max_turn, cfg.max_turn))
        v = cfg.speed if abs(error) < cfg.aligned_rad else 0.0
        return (v, omega)

    def _bumped(self, heading: float, goal: float, bumpers: np.ndarray) -> float:
        """Head along the obstacle: the contact's tangent on the side nearer the goal (kept
        from the last bump when it was recent), turned :data:`SLIDE_TILT_RAD` off it.
        Returns the contact's bearing (robot frame, rad)."""
        cfg = self.config
        contact = contact_bearing(bumpers)
        if self.side == 0 or self._since_bump > cfg.slide_memory_steps:
            to_goal = float(wrap_angle(goal - heading))
            left = abs(float(wrap_angle(contact + np.pi / 2 - to_goal)))
            right = abs(float(wrap_angle(contact - np.pi / 2 - to_goal)))
            self.side = 1 if left <= right else -1
        self.slide_goal = heading + contact + self.side * (np.pi / 2 + SLIDE_TILT_RAD)
        self.slide_left = cfg.slide_steps
        self._since_bump = 0
        return contact
