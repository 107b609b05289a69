"""Trash-can preprocessing: camera image -> 400 binary "yellow" inputs, and the 6 labels.

Section 4.2 of the paper: the 100 x 100 colour image is converted from RGB to HSI (hue is
more invariant to lighting than RGB), thresholded on the trash can's yellow, and one pixel in
five is kept along each axis, giving 20 x 20 = 400 inputs. We subsample *first* and convert
only the 400 kept pixels: the same result, about ten times less work.

HSI follows Gonzalez & Woods (Digital Image Processing), with R, G, B scaled to [0, 1]::

    I = (R + G + B) / 3
    S = 1 - 3 min(R, G, B) / (R + G + B)            (0 for black)
    theta = arccos( ((R-G) + (R-B)) / 2 / sqrt((R-G)^2 + (R-B)(G-B)) )   in degrees
    H = theta if B <= G else 360 - theta            (0 for greys, where it is undefined)
"""

from __future__ import annotations

import math

import numpy as np

from core.learn.networks import TRASHCAN_OUTPUTS

CAMERA_SHAPE: tuple[int, int, int] = (100, 100, 3)
"""Colour camera image: (rows, cols, RGB) uint8."""

SUBSAMPLE_STEP: int = 5
"""Keep one pixel in five along each axis."""

SUBSAMPLE_OFFSET: int = 2
"""First kept row/column: the centre of each 5 x 5 block (pixels 2, 7, ..., 97)."""

YELLOW_HUE_DEG: tuple[float, float] = (40.0, 70.0)
"""Hue range counted as yellow, degrees (pure yellow is 60). Tune against rendered images."""

YELLOW_MIN_SATURATION: float = 0.35
"""Minimum saturation of yellow: rejects washed-out, near-grey pixels."""

YELLOW_MIN_INTENSITY: float = 0.15
"""Minimum intensity of yellow, in [0, 1]: rejects dark pixels whose hue is noise."""

# Trash-can label thresholds (bearing: radians CCW from the camera axis, + = left).
LEFT_MIN_BEARING_DEG: float = 10.0
"""``left`` when the can's bearing is above +10 degrees."""
RIGHT_MAX_BEARING_DEG: float = -10.0
"""``right`` when the bearing is below -10 degrees."""
FRONT_MAX_ABS_BEARING_DEG: float = 15.0
"""``front`` when |bearing| <= 15 degrees: overlaps left/right between 10 and 15 degrees, so
two direction labels may be on at once, as in the paper's Figure 12."""
FAR_MIN_DISTANCE_M: float = 2.5
"""``far`` when the can is more than 2.5 m away."""
NEAR_MIN_DISTANCE_M: float = 1.2
"""``near`` when 1.2 m < distance <= :data:`NEAR_MAX_DISTANCE_M`."""
NEAR_MAX_DISTANCE_M: float = 2.5
"""Upper bound of ``near``; raise it above :data:`FAR_MIN_DISTANCE_M` for an overlap margin."""
VERY_NEAR_MAX_DISTANCE_M: float = 1.2
"""``very_near`` when the can is at most 1.2 m away."""


def rgb_to_hsi(rgb: np.ndarray) -> np.ndarray:
    """Convert RGB to HSI (Gonzalez & Woods).

    Args:
        rgb: (..., 3) uint8 in [0, 255] or float in [0, 1].

    Returns:
        (..., 3) float32: hue in degrees [0, 360), saturation in [0, 1], intensity in [0, 1].
    """
    rgb = np.asarray(rgb)
    scale = np.float32(1.0 / 255.0) if rgb.dtype == np.uint8 else np.float32(1.0)
    rgbf = rgb.astype(np.float32) * scale
    r, g, b = rgbf[..., 0], rgbf[..., 1], rgbf[..., 2]
    total = r + g + b
    intensity = total / np.float32(3.0)
    minimum = np.minimum(np.minimum(r, g), b)
    with np.errstate(divide="ignore", invalid="ignore"):
        saturation = np.where(total > 0, 1.0 - 3.0 * minimum / total, 0.0)
        numerator = 0.5 * ((r - g) + (r - b))
        denominator = np.sqrt((r - g) ** 2 + (r - b) * (g - b))
        cos_theta = np.clip(numerator / denominator, -1.0, 1.0)
    theta = np.degrees(np.arccos(np.where(denominator > 0, cos_theta, 1.0)))
    hue = np.where(b > g, 360.0 - theta, theta)
    hue = np.where(hue >= 360.0, 0.0, hue)
    return np.stack([hue, saturation, intensity], axis=-1).astype(np.float32)


def yellow_mask(
    hsi: np.ndarray,
    hue_range_deg: tuple[float, float] = YELLOW_HUE_DEG,
    min_saturation: float = YELLOW_MIN_SATURATION,
    min_intensity: float = YELLOW_MIN_INTENSITY,
) -> np.ndarray:
    """Threshold an HSI image on the trash can's yellow.

    Args:
        hsi: (..., 3) float from :func:`rgb_to_hsi` (hue degrees, saturation, intensity).
        hue_range_deg: inclusive (low, high) hue in degrees; ``low > high`` wraps through 0.
        min_saturation: pixels must be strictly more saturated than this.
        min_intensity: pixels must be strictly brighter than this.

    Returns:
        (...) bool, True where the pixel is yellow.
    """
    hue, saturation, intensity = hsi[..., 0], hsi[..., 1], hsi[..., 2]
    low, high = hue_range_deg
    inside = (hue >= low) & (hue <= high)
    hue_ok = inside if low <= high else (hue >= low) | (hue <= high)
    return hue_ok & (saturation > min_saturation) & (intensity > min_intensity)


def camera_to_input(
    rgb: np.ndarray,
    hue_range_deg: tuple[float, float] = YELLOW_HUE_DEG,
    min_saturation: float = YELLOW_MIN_SATURATION,
    min_intensity: float = YELLOW_MIN_INTENSITY,
) -> np.ndarray:
    """Camera image -> the trash-can net's input.

    Args:
        rgb: (100, 100, 3) uint8 RGB camera image.
        hue_range_deg, min_saturation, min_intensity: see :func:`yellow_mask`.

    Returns:
        (400,) float32 in {0, 1}: the 20 x 20 subsampled yellow mask, row-major (row 0 is the
        image's top row).
    """
    kept = rgb[SUBSAMPLE_OFFSET::SUBSAMPLE_STEP, SUBSAMPLE_OFFSET::SUBSAMPLE_STEP]
    low, high = hue_range_deg
    if rgb.dtype == np.uint8 and 0.0 < low <= high < 180.0 and min_intensity >= 0.0:
        mask = _yellow_mask_rgb(kept, hue_range_deg, min_saturation, min_intensity)
    else:
        mask = yellow_mask(rgb_to_hsi(kept), hue_range_deg, min_saturation, min_intensity)
    return mask.reshape(-1).astype(np.float32)


def _yellow_mask_rgb(
    rgb: np.ndarray,
    hue_range_deg: tuple[float, float],
    min_saturation: float,
    min_intensity: float,
) -> np.ndarray:
    """:func:`yellow_mask` of :func:`rgb_to_hsi`, computed without divisions or arccos.

    Valid for uint8 input, ``0 < low <= high < 180`` and ``min_intensity >= 0``; then each
    threshold on H, S, I is an equivalent inequality on R, G, B (arccos is decreasing, so
    ``low <= theta <= high`` iff ``cos(high) * den <= num <= cos(low) * den``; hue below 180
    needs ``B <= G``). Equal to the HSI path up to float rounding at the exact thresholds.
    """
    rgbf = rgb.astype(np.float32)
    r, g, b = rgbf[..., 0], rgbf[..., 1], rgbf[..., 2]
    total = r + g + b
    r_g, r_b = r - g, r - b
    numerator = 0.5 * (r_g + r_b)
    denominator = np.sqrt(r_g * r_g + r_b * (g - b))
    cos_low = np.float32(math.cos(math.radians(hue_range_deg[0])))
    cos_high = np.float32(math.cos(math.radians(hue_range_deg[1])))
    mask = b <= g
    mask &= total > np.float32(3.0 * 255.0 * min_intensity)
    mask &= 3.0 * np.minimum(np.minimum(r, g), b) < np.float32(1.0 - min_saturation) * total
    mask &= numerator >= cos_high * denominator
    mask &= numerator <= cos_low * denominator
    return mask


def trashcan_labels(bearing_rad: float | None, distance_m: float | None) -> np.ndarray:
    """Ground-truth labels for one camera image.

    Args:
        bearing_rad: the can's bearing from the camera axis, radians, + = left (CCW);
            None when the can is not visible.
        distance_m: distance from the camera to the can, metres; None when not visible.

    Returns:
        (6,) bool in :data:`core.learn.networks.TRASHCAN_OUTPUTS` order (left, front, right,
        far, near, very_near). Several may be on at once at the threshold overlaps; all
        false when the can is not visible. A None bearing (distance) turns off the
        direction (distance) labels only.
    """
    labels = dict.fromkeys(TRASHCAN_OUTPUTS, False)
    if bearing_rad is not None:
        bearing_deg = float(np.degrees(bearing_rad))
        labels["left"] = bearing_deg > LEFT_MIN_BEARING_DEG
        labels["right"] = bearing_deg < RIGHT_MAX_BEARING_DEG
        labels["front"] = abs(bearing_deg) <= FRONT_MAX_ABS_BEARING_DEG
    if distance_m is not None:
        labels["far"] = distance_m > FAR_MIN_DISTANCE_M
        labels["near"] = NEAR_MIN_DISTANCE_M < distance_m <= NEAR_MAX_DISTANCE_M
        labels["very_near"] = distance_m <= VERY_NEAR_MAX_DISTANCE_M
    return np.array([labels[name] for name in TRASHCAN_OUTPUTS], dtype=bool)
