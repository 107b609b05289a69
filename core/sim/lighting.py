"""Scene lighting for the cameras: a per-run gain and colour cast, and a per-place field.

The brightness that reaches the camera from a surface point ``p = (x, y)`` (metres) is::

    brightness(p) = gain * (1 + amplitude * (sin(k1 . p + phi1) + sin(k2 . p + phi2)) / 2)

and every colour channel is further multiplied by ``cast[c]`` (mean 1). The two plane
waves have wavelengths of 5-12 m, so the light changes smoothly along a corridor, the way
it does between ceiling lamps, and differently on every run. Colour thresholds downstream
(the trash can's yellow) must cope with a brightness anywhere in about 0.5-1.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GAIN_RANGE: tuple[float, float] = (0.6, 1.3)
"""Per-run global brightness gain, drawn uniformly."""

CAST_MAX: float = 0.06
"""Largest per-channel colour cast, as a fraction (R, G, B each in 1 +- 0.06 before
renormalising to mean 1): a modest warm or cool tint."""

PLACE_AMPLITUDE_RANGE: tuple[float, float] = (0.08, 0.2)
"""Depth of the per-place brightness modulation, drawn uniformly."""

WAVELENGTH_RANGE_M: tuple[float, float] = (5.0, 12.0)
"""Wavelengths of the two plane waves of the per-place field, metres."""


@dataclass(frozen=True)
class Lighting:
    """Global gain, colour cast and a smooth per-place brightness field (see module doc).

    Attributes:
        gain: global brightness multiplier (1 = neutral).
        cast: (R, G, B) channel multipliers, mean 1.
        amplitude: depth of the per-place modulation, 0 for uniform light.
        wave_vectors: two (kx, ky) wave vectors, radians per metre.
        phases: the two waves' phases, radians.
    """

    gain: float = 1.0
    cast: tuple[float, float, float] = (1.0, 1.0, 1.0)
    amplitude: float = 0.0
    wave_vectors: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    phases: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def neutral(cls) -> Lighting:
        """Uniform white light of gain 1: renders the scene's own colours."""
        return cls()

    @classmethod
    def sample(cls, rng: np.random.Generator) -> Lighting:
        """Draw one run's lighting from ``rng`` (the run's only generator)."""
        gain = float(rng.uniform(*GAIN_RANGE))
        cast = 1.0 + rng.uniform(-CAST_MAX, CAST_MAX, size=3)
        cast = cast / cast.mean()
        amplitude = float(rng.uniform(*PLACE_AMPLITUDE_RANGE))
        wavelengths = rng.uniform(*WAVELENGTH_RANGE_M, size=2)
        directions = rng.uniform(0.0, 2.0 * np.pi, size=2)
        k = 2.0 * np.pi / wavelengths
        wave_vectors = tuple(
            (float(k[i] * np.cos(directions[i])), float(k[i] * np.sin(directions[i])))
            for i in range(2)
        )
        phases = rng.uniform(0.0, 2.0 * np.pi, size=2)
        return cls(
            gain=gain,
            cast=(float(cast[0]), float(cast[1]), float(cast[2])),
            amplitude=amplitude,
            wave_vectors=wave_vectors,  # type: ignore[arg-type]
            phases=(float(phases[0]), float(phases[1])),
        )

    def brightness(self, xy: np.ndarray) -> np.ndarray:
        """Brightness at points, gain included and colour cast excluded.

        Args:
            xy: (..., 2) world points, metres.

        Returns:
            (...) float64 brightness multipliers.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if self.amplitude == 0.0:
            return np.full(xy.shape[:-1], self.gain)
        k = np.asarray(self.wave_vectors, dtype=np.float64)  # (2, 2)
        # products and a sum, not a matrix product (whose BLAS kernel differs by CPU)
        phase = xy[..., :1] * k[:, 0] + xy[..., 1:] * k[:, 1]  # (..., 2) = xy @ k.T
        waves = np.sin(phase + np.asarray(self.phases))  # (..., 2)
        return self.gain * (1.0 + self.amplitude * 0.5 * (waves[..., 0] + waves[..., 1]))

    def channel_gains(self) -> np.ndarray:
        """(3,) float64 colour-cast multipliers for R, G, B."""
        return np.asarray(self.cast, dtype=np.float64)
