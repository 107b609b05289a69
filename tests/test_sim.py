"""The simulated robot: sonar specularity, IR, collisions, odometry drift, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from core.sim.env import PavlovSim, SimConfig
from core.sim.robot import OdometryConfig
from core.sim.sonar import SonarRing
from core.sim.wander import Wanderer
from core.world import load_world, world_from_dict


def single_wall_world(material: str):
    """One long wall along x = 3, and a far box so the file is a valid map."""
    return world_from_dict(
        {
            "name": f"wall-{material}",
            "walls": [
                {"id": "target", "a": [3, -20], "b": [3, 20], "material": material},
                {"id": "back", "a": [-30, -30], "b": [-30, 30], "material": "rough"},
            ],
            "rooms": [{"name": "open", "polygon": [[-29, -19], [2, -19], [2, 19], [-29, 19]]}],
            "starts": {"home": {"x": 0, "y": 0, "theta": 0}},
            "node_spacing": 5.0,
        }
    )


@pytest.mark.parametrize("material", ["smooth", "rough"])
def test_sonar_square_to_wall_reads_its_distance(material):
    ring = SonarRing(single_wall_world(material).segments)
    scan = ring.scan(np.array([0.0, 0.0, 0.0]), rng=None)
    # Sonar 0 faces the wall 3 m away; it sits on the rim 0.25 m ahead of the centre.
    assert scan.ranges[0] == pytest.approx(2.75, abs=1e-4)
    assert not scan.specular[0]


def test_sonar_oblique_to_smooth_wall_loses_the_echo_but_rough_answers():
    pose = np.array([0.0, 0.0, np.deg2rad(60.0)])  # sonar 0 meets the wall at 60 degrees
    smooth = SonarRing(single_wall_world("smooth").segments).scan(pose, rng=None)
    rough = SonarRing(single_wall_world("rough").segments).scan(pose, rng=None)
    max_range = SonarRing(single_wall_world("smooth").segments).config.max_range
    assert smooth.ranges[0] == pytest.approx(max_range)
    assert smooth.specular[0]
    # Rough: the cone's ray nearest the wall normal (47.5 deg off it) gives the first
    # echo, from the rim 3 - 0.25 cos(60 deg) metres from the wall.
    expected = (3.0 - 0.25 * np.cos(np.deg2rad(60.0))) / np.cos(np.deg2rad(47.5))
    assert rough.ranges[0] == pytest.approx(expected, abs=1e-3)
    assert not rough.specular[0]


def test_specular_bounce_reads_too_long():
    # A smooth wall hit obliquely mirrors the beam back onto a rough wall behind the robot.
    world = world_from_dict(
        {
            "name": "mirror",
            "walls": [
                {"id": "mirror", "a": [1.5, -20], "b": [1.5, 20], "material": "smooth"},
                {"id": "rough", "a": [-1, -20], "b": [-1, 20], "material": "rough"},
            ],
            "rooms": [{"name": "r", "polygon": [[-0.9, -19], [1.4, -19], [1.4, 19], [-0.9, 19]]}],
            "starts": {"home": {"x": 0, "y": 0, "theta": 0}},
            "node_spacing": 2.0,
        }
    )
    scan = SonarRing(world.segments).scan(np.array([0.0, 0.0, np.deg2rad(60.0)]), rng=None)
    assert scan.specular[0]
    assert scan.true_ranges[0] + 0.3 < scan.ranges[0] < 6.5


def test_ir_sees_near_walls_without_specular_loss():
    world = single_wall_world("smooth")
    sim = PavlovSim(world, SimConfig(noise=False))
    sim.reset(options={"start": (2.55, 0.0, np.deg2rad(60.0))})
    obs, *_ = sim.step((0.0, 0.0))
    assert obs["ir"][0] == pytest.approx(0.65, abs=1e-6)  # (3 - 2.55 - 0.125) / cos(60 deg)
    assert obs["sonar"][0] == pytest.approx(6.5)


def test_collision_fires_bumper_and_stops():
    sim = PavlovSim(single_wall_world("smooth"), SimConfig(noise=False))
    sim.reset(options={"start": (2.72, 0.0, 0.0)})
    obs, *_ = sim.step((0.5, 0.0))
    assert obs["bumpers"][0] and obs["bumpers"].sum() == 1
    assert sim.true_pose[0] == pytest.approx(2.72)
    assert obs["odometry_delta"][0] == 0.0


def test_odometry_drifts_away_from_the_true_pose():
    world = load_world()
    sim = PavlovSim(world, SimConfig())
    obs, _ = sim.reset(seed=3)
    wanderer = Wanderer(np.random.default_rng(3))
    for _ in range(600):
        obs, _, _, _, info = sim.step(wanderer.act(obs))
    error = np.linalg.norm(obs["odometry"][:2] - info["true_pose"][:2])
    assert error > 0.5  # metres after about a minute of driving

    perfect = PavlovSim(world, SimConfig(odometry=OdometryConfig.perfect()))
    obs, _ = perfect.reset(seed=3)
    wanderer = Wanderer(np.random.default_rng(3))
    for _ in range(600):
        obs, _, _, _, info = perfect.step(wanderer.act(obs))
    assert np.allclose(obs["odometry"], info["true_pose"], atol=1e-9)


def run_observations(seed: int, steps: int) -> list[dict[str, np.ndarray]]:
    sim = PavlovSim(load_world())
    obs, _ = sim.reset(seed=seed)
    wanderer = Wanderer(np.random.default_rng(seed))
    out = [obs]
    for _ in range(steps):
        obs, *_ = sim.step(wanderer.act(obs))
        out.append(obs)
    return out


def test_same_seed_same_actions_same_observations():
    first, second = run_observations(11, 500), run_observations(11, 500)
    for a, b in zip(first, second, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    other = run_observations(12, 50)
    assert any(
        not np.array_equal(a["sonar"], b["sonar"]) for a, b in zip(first, other, strict=False)
    )


def test_observation_shapes_and_bad_action():
    sim = PavlovSim(load_world(), SimConfig(cameras=True))
    obs, info = sim.reset(seed=0)
    assert obs["sonar"].shape == (16,) and obs["sonar"].dtype == np.float32
    assert obs["ir"].shape == (16,) and obs["bumpers"].shape == (8,)
    assert obs["camera"].shape == (100, 100, 3) and obs["camera"].dtype == np.uint8
    assert obs["panorama"].shape == (120, 720) and obs["panorama"].dtype == np.uint8
    assert info["true_pose"].shape == (3,)
    with pytest.raises(ValueError, match="finite"):
        sim.step((float("nan"), 0.0))
    with pytest.raises(KeyError, match="unknown start"):
        sim.reset(options={"start": "nowhere"})
