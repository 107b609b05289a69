"""Trash-can preprocessing: the HSI formula, the yellow mask, subsampling, the labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.learn.hsi import (
    FAR_MIN_DISTANCE_M,
    VERY_NEAR_MAX_DISTANCE_M,
    camera_to_input,
    rgb_to_hsi,
    trashcan_labels,
    yellow_mask,
)
from core.learn.networks import TRASHCAN_OUTPUTS


@pytest.mark.parametrize(
    ("rgb", "hue", "saturation", "intensity"),
    [
        ((255, 0, 0), 0.0, 1.0, 1 / 3),  # red
        ((255, 255, 0), 60.0, 1.0, 2 / 3),  # yellow
        ((0, 255, 0), 120.0, 1.0, 1 / 3),  # green
        ((0, 0, 255), 240.0, 1.0, 1 / 3),  # blue
        ((255, 0, 255), 300.0, 1.0, 2 / 3),  # magenta: B > G, so 360 - theta
        ((128, 128, 128), 0.0, 0.0, 128 / 255),  # grey: no saturation, hue undefined -> 0
        ((0, 0, 0), 0.0, 0.0, 0.0),  # black
    ],
)
def test_hsi_of_known_colours(
    rgb: tuple[int, int, int], hue: float, saturation: float, intensity: float
) -> None:
    h, s, i = rgb_to_hsi(np.array(rgb, dtype=np.uint8))
    assert h == pytest.approx(hue, abs=1e-3)
    assert s == pytest.approx(saturation, abs=1e-6)
    assert i == pytest.approx(intensity, abs=1e-6)


def test_hsi_accepts_float_rgb_and_keeps_shape() -> None:
    rgb = np.random.default_rng(0).random((4, 5, 3))
    hsi = rgb_to_hsi(rgb)
    assert hsi.shape == (4, 5, 3) and hsi.dtype == np.float32
    assert (hsi[..., 0] >= 0).all() and (hsi[..., 0] < 360).all()


def test_yellow_mask_accepts_yellows_only() -> None:
    colours = np.array(
        [[230, 200, 20], [255, 255, 0], [200, 200, 190], [30, 25, 0], [255, 0, 0], [0, 0, 255]],
        dtype=np.uint8,
    )
    assert yellow_mask(rgb_to_hsi(colours)).tolist() == [True, True, False, False, False, False]


def test_yellow_mask_hue_range_may_wrap_through_zero() -> None:
    hsi = rgb_to_hsi(np.array([[255, 0, 0], [255, 0, 30], [0, 255, 0]], dtype=np.uint8))
    assert yellow_mask(hsi, hue_range_deg=(340.0, 20.0)).tolist() == [True, True, False]


def test_camera_to_input_is_400_binary_float32() -> None:
    rgb = np.random.default_rng(1).integers(0, 256, size=(100, 100, 3), dtype=np.uint8)
    pixels = camera_to_input(rgb)
    assert pixels.shape == (400,) and pixels.dtype == np.float32
    assert set(np.unique(pixels)) <= {0.0, 1.0}


def test_camera_to_input_keeps_one_pixel_in_five() -> None:
    rgb = np.zeros((100, 100, 3), dtype=np.uint8)
    rgb[7, 12] = (255, 220, 0)  # a kept pixel: row block 1, column block 2
    rgb[8, 13] = (255, 220, 0)  # not kept
    pixels = camera_to_input(rgb).reshape(20, 20)
    assert np.argwhere(pixels).tolist() == [[1, 2]]


def test_fast_path_agrees_with_hsi_thresholding() -> None:
    rng = np.random.default_rng(2)
    for _ in range(10):
        rgb = rng.integers(0, 256, size=(100, 100, 3), dtype=np.uint8)
        # bias towards yellows so both outcomes are common
        rgb[..., 2] //= 4
        expected = yellow_mask(rgb_to_hsi(rgb[2::5, 2::5])).reshape(-1)
        np.testing.assert_array_equal(camera_to_input(rgb), expected.astype(np.float32))


def test_camera_to_input_with_wrapping_hue_uses_hsi() -> None:
    rgb = np.zeros((100, 100, 3), dtype=np.uint8)
    rgb[..., 0] = 255
    assert camera_to_input(rgb, hue_range_deg=(350.0, 10.0)).sum() == 400
    assert camera_to_input(rgb).sum() == 0


def labels_on(bearing_deg: float | None, distance_m: float | None) -> set[str]:
    bearing = None if bearing_deg is None else math.radians(bearing_deg)
    labels = trashcan_labels(bearing, distance_m)
    assert labels.shape == (6,) and labels.dtype == bool
    return {name for name, on in zip(TRASHCAN_OUTPUTS, labels, strict=True) if on}


def test_trashcan_direction_thresholds_overlap_at_the_edges() -> None:
    assert labels_on(0.0, 2.0) == {"front", "near"}
    assert labels_on(12.0, 2.0) == {"left", "front", "near"}
    assert labels_on(-12.0, 2.0) == {"right", "front", "near"}
    assert labels_on(20.0, 2.0) == {"left", "near"}
    assert labels_on(-20.0, 2.0) == {"right", "near"}
    assert labels_on(10.0, 2.0) == {"front", "near"}  # left needs strictly more than 10
    assert labels_on(15.0, 2.0) == {"left", "front", "near"}  # front includes 15


def test_trashcan_distance_thresholds() -> None:
    assert labels_on(0.0, 4.0) == {"front", "far"}
    assert labels_on(0.0, FAR_MIN_DISTANCE_M) == {"front", "near"}
    assert labels_on(0.0, 1.5) == {"front", "near"}
    assert labels_on(0.0, VERY_NEAR_MAX_DISTANCE_M) == {"front", "very_near"}
    assert labels_on(0.0, 0.5) == {"front", "very_near"}


def test_trashcan_not_visible_means_all_false() -> None:
    assert labels_on(None, None) == set()
    assert labels_on(30.0, None) == {"left"}
