"""Driving towards a bearing and sliding round what the robot bumps into (core.views.homing)."""

from __future__ import annotations

import numpy as np
import pytest

from core.sim.env import PavlovSim
from core.views.homing import (
    BACKOFF_SPEED,
    SLIDE_TILT_RAD,
    Homing,
    HomingConfig,
    contact_bearing,
)
from core.world import load_world


def _bump(*sectors: int) -> np.ndarray:
    pressed = np.zeros(8, dtype=bool)
    pressed[list(sectors)] = True
    return pressed


NONE = np.zeros(8, dtype=bool)


def test_the_contact_bearing_is_the_mean_of_the_pressed_sectors() -> None:
    assert contact_bearing(_bump(0)) == pytest.approx(0.0)
    assert contact_bearing(_bump(2)) == pytest.approx(np.pi / 2)
    assert contact_bearing(_bump(0, 1)) == pytest.approx(np.pi / 8)
    assert contact_bearing(_bump(7, 0)) == pytest.approx(-np.pi / 8)  # across the wrap
    assert contact_bearing(_bump(6)) == pytest.approx(-np.pi / 2)


def test_without_a_bump_it_turns_towards_the_goal_and_drives_once_facing_it() -> None:
    homing = Homing()
    v, omega = homing.act(0.0, 1.0, NONE)  # the goal 1 rad to the left
    assert v == 0.0 and omega == pytest.approx(1.0)  # turning on the spot, at most 1 rad/s
    v, omega = homing.act(0.0, 0.1, NONE)
    assert v == pytest.approx(0.3) and omega == pytest.approx(0.2)


def test_after_a_bump_it_backs_off_then_slides_along_the_obstacle_on_the_goals_side() -> None:
    config = HomingConfig(slide_steps=5)
    homing = Homing(config)
    heading, goal = 0.3, 0.3 + np.pi / 4  # the goal ahead-left, the wall on the left
    assert homing.act(heading, goal, _bump(2)) == (BACKOFF_SPEED, 0.0)
    # the tangent nearer the goal is straight ahead; leaning off the wall: to the right
    assert homing.side == -1
    assert homing.slide_goal == pytest.approx(heading - SLIDE_TILT_RAD)
    for _ in range(5):
        assert homing.sliding
        v, omega = homing.act(heading, goal, NONE)
        assert omega == pytest.approx(-config.turn_gain * SLIDE_TILT_RAD)  # the slide's way
        assert v == pytest.approx(config.speed)
    assert not homing.sliding
    v, omega = homing.act(heading, goal, NONE)  # back to the goal
    assert omega == pytest.approx(config.max_turn) and v == 0.0


def test_a_bump_behind_is_not_backed_into_the_robot_slides_off_at_once() -> None:
    """Backing off from a wall behind the robot pressed it on for good (a trace stood 2,056
    of 3,000 steps in contact inside room A): it turns along the wall instead."""
    config = HomingConfig(slide_steps=5)
    homing = Homing(config)
    v, omega = homing.act(0.0, 0.2, _bump(4))  # the wall behind, the goal nearly ahead
    assert v >= 0.0 and homing.sliding
    # the tangent nearer the goal (ahead-left), leaning off the wall: 75 degrees left
    assert homing.side == -1
    assert homing.slide_goal == pytest.approx(np.pi - np.pi / 2 - SLIDE_TILT_RAD)
    assert omega == pytest.approx(config.max_turn)
    v, omega = homing.act(0.0, 0.2, _bump(3))  # behind-left: still no backing
    assert v >= 0.0


def test_a_bump_soon_after_keeps_the_side_and_a_late_one_chooses_again() -> None:
    homing = Homing(HomingConfig(slide_steps=2, slide_memory_steps=10))
    homing.act(0.0, 0.5, _bump(0))  # wall ahead, goal to the left: slide left
    assert homing.side == 1
    for _ in range(3):
        homing.act(0.0, 0.5, NONE)
    homing.act(0.0, -0.5, _bump(0))  # the goal now to the right, but the bump is recent
    assert homing.side == 1
    for _ in range(12):
        homing.act(0.0, -0.5, NONE)
    homing.act(0.0, -0.5, _bump(0))  # long after: the side nearer the goal again
    assert homing.side == -1


def _drive_to_the_lab_door(config: HomingConfig, steps: int) -> np.ndarray:
    """The robot pressed against the Lab's west wall, 0.9 m north of its door, homing on the
    doorway with a perfect bearing every step: its true positions, (steps, 2)."""
    world = load_world()
    sim = PavlovSim(world)
    sim.reset(seed=0, options={"start": (19.26, 10.94, -1.84)})
    door = np.array([19.0, 10.0])
    homing = Homing(config)
    obs, _, _, _, _ = sim.step((0.0, 0.0))
    path = []
    for _ in range(steps):
        to_door = door - sim.true_pose[:2]
        bearing = float(np.arctan2(to_door[1], to_door[0]))
        goal = float(obs["odometry"][2]) + bearing - float(sim.true_pose[2])
        obs, _, _, _, _ = sim.step(homing.act(float(obs["odometry"][2]), goal, obs["bumpers"]))
        path.append(sim.true_pose[:2].copy())
    return np.array(path)


def test_sliding_takes_the_robot_round_the_door_frame_that_stopped_it() -> None:
    """A trace of the live app stood 80 decisions at this spot: the straight line to the
    doorway clips the wall, and backing off one step only brought it back to the wall."""
    door = np.array([19.0, 10.0])
    stuck = _drive_to_the_lab_door(HomingConfig(slide_steps=0), 300)
    assert np.linalg.norm(stuck - door, axis=1).min() > 0.5
    slid = _drive_to_the_lab_door(HomingConfig(), 300)
    assert np.linalg.norm(slid - door, axis=1).min() < 0.15
