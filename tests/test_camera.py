"""The column ray-casting cameras: shapes, the trash can, occlusion, panorama geometry, lighting."""

from __future__ import annotations

import colorsys
import dataclasses
import json

import numpy as np
import pytest

from core.sim.camera import (
    CAN_RGB,
    DOOR_RGB,
    LUMA,
    POSTER_PALETTE,
    WALL_PALETTE,
    Lighting,
    render_camera,
    render_panorama,
    visible_can,
)
from core.world import load_world, world_from_dict


def _room_world(partition: bool = False, can_xy: tuple[float, float] = (8.0, 3.0)):
    """A 10 x 6 m room, optionally split by a wall at x = 5 from y = 1 to 5."""
    walls = [
        {"id": "s", "a": [0, 0], "b": [10, 0], "texture": 1},
        {"id": "e", "a": [10, 0], "b": [10, 6], "texture": 2},
        {"id": "n", "a": [10, 6], "b": [0, 6], "texture": 3},
        {"id": "w", "a": [0, 6], "b": [0, 0], "texture": 4},
    ]
    if partition:
        walls.append({"id": "p", "a": [5, 1], "b": [5, 5], "texture": 5})
    doc = {
        "name": "box",
        "walls": walls,
        "rooms": [{"name": "box", "polygon": [[0, 0], [10, 0], [10, 6], [0, 6]]}],
        "trash_cans": [
            {
                "id": "can",
                "colour": "yellow",
                "radius": 0.2,
                "height": 0.7,
                "positions": {"here": list(can_xy)},
            },
        ],
        "starts": {"west": {"x": 2.0, "y": 3.0, "theta": 0.0}},
    }
    return world_from_dict(doc)


def _yellow(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: R and G both well above B, and bright enough."""
    rgb = image.astype(np.int32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r > 2 * b + 40) & (g > 2 * b + 40)


@pytest.fixture(scope="module")
def office():
    return load_world()


def test_shapes_and_dtypes(office):
    pose = office.starts["home"].as_array()
    camera = render_camera(office, pose, Lighting.neutral())
    panorama = render_panorama(office, office.starts["home"], Lighting.neutral())
    assert camera.shape == (100, 100, 3) and camera.dtype == np.uint8
    assert panorama.shape == (120, 720) and panorama.dtype == np.uint8
    small = render_camera(office, pose, Lighting.neutral(), width=64, height=48, fov_deg=90)
    assert small.shape == (48, 64, 3)
    odd = render_panorama(office, pose, Lighting.neutral(), width=360, height=61)
    assert odd.shape == (61, 360)
    # Floor, walls and ceiling all show: the image is not one flat colour.
    assert camera.std() > 10


def test_noise_only_with_rng_and_reproducible(office):
    pose = office.starts["lab"].as_array()
    clean = render_camera(office, pose, Lighting.neutral())
    assert np.array_equal(clean, render_camera(office, pose, Lighting.neutral()))
    noisy = render_camera(office, pose, Lighting.neutral(), rng=np.random.default_rng(5))
    again = render_camera(office, pose, Lighting.neutral(), rng=np.random.default_rng(5))
    assert np.array_equal(noisy, again)
    difference = noisy.astype(np.int16) - clean
    assert 0 < np.abs(difference).max() <= 6
    assert abs(difference.mean()) < 0.5


def test_can_straight_ahead_is_yellow_in_centre_columns_and_gone_when_turned_away():
    world = _room_world()
    ahead = render_camera(world, (5.0, 3.0, 0.0), Lighting.neutral())
    yellow = _yellow(ahead)
    assert yellow[:, 45:55].sum() > 30
    columns = np.flatnonzero(yellow.any(axis=0))
    assert abs(columns.mean() - 49.5) < 2  # centred on the optical axis
    rows = np.flatnonzero(yellow.any(axis=1))
    assert rows.min() > 50  # the 0.7 m can stands below the 1 m camera's horizon
    centre = ahead[rows.mean().astype(int), 50].astype(float)
    assert np.allclose(centre, CAN_RGB, atol=40)
    away = render_camera(world, (5.0, 3.0, np.pi), Lighting.neutral())
    assert not _yellow(away).any()


def test_can_on_the_left_appears_in_the_left_columns():
    world = _room_world(can_xy=(5.0, 4.5))
    image = render_camera(world, (5.0, 3.0, 1.2), Lighting.neutral())  # can 0.37 rad left
    columns = np.flatnonzero(_yellow(image).any(axis=0))
    assert columns.size and columns.max() < 50


def test_visible_can_bearing_distance_fov_and_occlusion():
    open_room = _room_world()
    seen = visible_can(open_room, (2.0, 3.0, 0.0))
    assert seen is not None
    bearing, distance = seen
    assert bearing == pytest.approx(0.0, abs=1e-12) and distance == pytest.approx(6.0)
    bearing, _ = visible_can(open_room, (2.0, 2.0, 0.0))
    assert bearing == pytest.approx(np.arctan2(1.0, 6.0))  # + = left
    assert visible_can(open_room, (2.0, 3.0, np.pi / 2)) is None  # outside the 60 deg FOV
    assert visible_can(open_room, (2.0, 3.0, 0.0), max_range=5.0) is None
    assert visible_can(open_room, (2.0, 3.0, 0.6), fov_deg=150.0) is not None

    walled = _room_world(partition=True)
    assert visible_can(walled, (2.0, 3.0, 0.0)) is None
    assert not _yellow(render_camera(walled, (2.0, 3.0, 0.0), Lighting.neutral())).any()
    assert visible_can(walled, (6.0, 3.0, 0.0)) is not None  # same side as the can


def test_visible_can_in_the_office(office):
    # Position D hides behind the lab partition from the lab start.
    lab = office.starts["lab"]
    assert visible_can(office, lab) is not None  # position A, straight ahead
    assert visible_can(office.with_trash_can_at("D"), lab) is None


@pytest.mark.parametrize("k", [1, 2, 3, -1, 4])
def test_turning_by_quarter_turns_rolls_the_panorama_exactly(office, k):
    x, y = 22.3, 11.1
    base = render_panorama(office, (x, y, 0.3), Lighting.neutral())
    turned = render_panorama(office, (x, y, 0.3 + k * np.pi / 2), Lighting.neutral())
    assert np.array_equal(turned, np.roll(base, -k * 180, axis=1))


def test_panorama_columns_run_counter_clockwise():
    world = _room_world(can_xy=(5.0, 5.0))
    empty = dataclasses.replace(world, trash_cans=())
    pose = (5.0, 3.0, 0.0)  # the can is 2 m to the left
    with_can = render_panorama(world, pose, Lighting.neutral())
    changed = np.flatnonzero((with_can != render_panorama(empty, pose, Lighting.neutral())).any(0))
    assert changed.size and abs(changed.mean() - 180) < 2


def test_panorama_heading_column_matches_camera_centre(office):
    # Same focal length (120 rows, 60 deg) so the rows line up one to one.
    for name in ("home", "lab"):
        pose = office.starts[name]
        camera = render_camera(office, pose, Lighting.neutral(), width=120, height=120)
        camera_grey = (camera[:, 59:61].astype(float) @ LUMA).mean(axis=1)
        panorama = render_panorama(office, pose, Lighting.neutral()).astype(float)
        assert np.median(np.abs(camera_grey - panorama[:, 0])) <= 2.0
        # A quarter turn later the camera looks where the panorama's column 180 does.
        turned = render_camera(
            office,
            (pose.x, pose.y, pose.theta + np.pi / 2),
            Lighting.neutral(),
            width=120,
            height=120,
        )
        turned_grey = (turned[:, 59:61].astype(float) @ LUMA).mean(axis=1)
        assert np.median(np.abs(turned_grey - panorama[:, 180])) <= 2.0


def test_lighting_changes_brightness_but_the_can_stays_yellow():
    world = _room_world()
    pose = (5.0, 3.0, 0.0)
    means = []
    for seed in range(12):
        lighting = Lighting.sample(np.random.default_rng(seed))
        image = render_camera(world, pose, lighting, rng=np.random.default_rng(seed))
        means.append(image.mean())
        yellow = _yellow(image)
        assert yellow[:, 45:55].sum() > 30, seed
        can = image[yellow].astype(float)
        assert np.all(can[:, 0] > 2 * can[:, 2]) and np.all(can[:, 1] > 2 * can[:, 2])
        assert yellow[:, :40].sum() == 0 and yellow[:, 60:].sum() == 0  # nothing else yellow
    assert max(means) - min(means) > 20


def test_lighting_sample_is_reproducible_and_varies_by_place():
    first = Lighting.sample(np.random.default_rng(3))
    assert first == Lighting.sample(np.random.default_rng(3))
    assert first != Lighting.sample(np.random.default_rng(4))
    places = np.stack(np.meshgrid(np.linspace(0, 30, 16), np.linspace(0, 20, 11)), -1)
    field = first.brightness(places)
    assert field.shape == (11, 16)
    assert field.max() - field.min() > 0.05
    assert np.all(field > 0.3) and np.all(field < 1.7)
    neutral = Lighting.neutral()
    assert np.all(neutral.brightness(places) == 1.0)
    assert np.array_equal(neutral.channel_gains(), np.ones(3))


def test_only_the_can_is_strongly_yellow_in_the_palette():
    for rgb in np.concatenate([WALL_PALETTE, POSTER_PALETTE, DOOR_RGB[None]]):
        hue, saturation, _ = colorsys.rgb_to_hsv(*(rgb / 255.0))
        assert saturation < 0.25 or not 35 <= hue * 360 <= 75, rgb
    hue, saturation, _ = colorsys.rgb_to_hsv(*(CAN_RGB / 255.0))
    assert 40 <= hue * 360 <= 70 and saturation > 0.7


def _brown(pixels: np.ndarray) -> np.ndarray:
    rgb = pixels.reshape(-1, 3).astype(int)
    return (rgb[:, 0] > rgb[:, 1] + 20) & (rgb[:, 1] > rgb[:, 2])


def test_closed_door_is_brown_and_open_door_shows_the_room_beyond(office):
    # Looking east at the closed west door of room A from the west corridor.
    image = render_camera(office, (4.0, 10.0, 0.0), Lighting.neutral())
    assert _brown(image[40:60, 45:55]).all()
    # Looking north at the open south door of A from 1 m: the room beyond shows...
    pose = (11.0, 4.0, np.pi / 2)
    through = render_camera(office, pose, Lighting.neutral())
    assert not _brown(through[40:60, 45:55]).any()
    # ...and the same door closed is a brown leaf.
    doc = json.loads(office.source_json)
    for door in doc["doors"]:
        if door["id"] == "door_a_south":
            door["open"] = False
    closed = render_camera(world_from_dict(doc), pose, Lighting.neutral())
    assert _brown(closed[40:60, 45:55]).all()
