"""The 16-sonar ring and the IR ring of a Nomad 200, with specular reflection.

Each sonar is a beam cone sampled by a few rays. A ray that meets a rough surface
echoes at any angle. A ray that meets a smooth surface more obliquely than the
critical angle reflects away like light from a mirror: it is traced one bounce
further, and it comes back (reading too long, the multipath distance) only if
the second surface would echo; otherwise the echo is lost and the sonar reads
its maximum range. The reading of a sonar is the nearest echo of its rays, plus
range noise, with random dropouts. This is what makes the paper's walls vanish
from the occupancy grids (its Figure 9).

Robot frame: x forward, y left; sonar k points at angle ``k * 2*pi/16``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.geometry import cast_rays
from core.world.model import SegmentArrays


@dataclass(frozen=True)
class SonarConfig:
    """Geometry and noise of the sonar ring (metres, radians)."""

    count: int = 16
    mount_radius: float = 0.25  # on the rim of the robot
    cone_deg: float = 25.0  # full beam width
    rays_per_cone: int = 5
    min_range: float = 0.15
    max_range: float = 6.5
    critical_angle_deg: float = 35.0  # smooth surfaces echo only below this incidence
    noise_sd: float = 0.02  # metres, plus noise_sd_per_m * range
    noise_sd_per_m: float = 0.01
    dropout: float = 0.02  # probability a reading is lost anyway

    @property
    def angles(self) -> np.ndarray:
        """(count,) sonar bearings in the robot frame, radians."""
        return np.arange(self.count) * (2.0 * np.pi / self.count)

    @property
    def ray_offsets(self) -> np.ndarray:
        """(rays_per_cone,) ray bearings relative to the sonar axis, radians."""
        half = np.deg2rad(self.cone_deg) / 2.0
        if self.rays_per_cone == 1:
            return np.zeros(1)
        return np.linspace(-half, half, self.rays_per_cone)


@dataclass(frozen=True)
class IRConfig:
    """The IR ring: short range, no specular loss."""

    count: int = 16
    max_range: float = 0.8
    noise_sd: float = 0.01


@dataclass(frozen=True)
class SonarScan:
    """One scan of the ring.

    Attributes:
        ranges: (16,) float32 metres, the readings; ``max_range`` means no echo.
        true_ranges: (16,) float32 metres, nearest surface in each cone (ground truth).
        specular: (16,) bool, True where the reading was lost or lengthened by
            specular reflection although a surface was in range.
    """

    ranges: np.ndarray
    true_ranges: np.ndarray
    specular: np.ndarray


@dataclass
class SonarRing:
    """Simulates scans of the sonar ring against a map's segments."""

    segments: SegmentArrays
    config: SonarConfig = field(default_factory=SonarConfig)

    def __post_init__(self) -> None:
        cfg = self.config
        sensor_angle = np.repeat(cfg.angles, cfg.rays_per_cone)  # (count * rays,)
        ray_angle = sensor_angle + np.tile(cfg.ray_offsets, cfg.count)
        # Robot-frame ray origins on the rim and unit directions, rotated per scan.
        self._mount = cfg.mount_radius * np.stack([np.cos(sensor_angle), np.sin(sensor_angle)], 1)
        self._unit = np.stack([np.cos(ray_angle), np.sin(ray_angle)], axis=1)
        self._cos_critical = np.cos(np.deg2rad(cfg.critical_angle_deg))
        seg = self.segments
        self._lo = np.minimum(seg.a, seg.b)  # (S, 2) bounding boxes for the range filter
        self._hi = np.maximum(seg.a, seg.b)

    def scan(self, pose: np.ndarray, rng: np.random.Generator | None) -> SonarScan:
        """Read all sonars from a true pose ``(x, y, theta)``; ``rng=None`` gives no noise."""
        cfg = self.config
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rotation_t = np.array([[c, s], [-s, c]])  # row vectors times R^T
        origins = self._mount @ rotation_t + pose[:2]
        directions = self._unit @ rotation_t
        seg_a, seg_b, smooth, normal = self._nearby_segments(pose)
        hits = cast_rays(origins, directions, seg_a, seg_b, cfg.max_range)
        hit = hits.segment >= 0
        seg = np.where(hit, hits.segment, 0)
        cos_incidence = np.abs(np.einsum("rk,rk->r", directions, normal[seg]))
        echoes = hit & (~smooth[seg] | (cos_incidence >= self._cos_critical))
        echo_range = np.where(echoes, hits.distance, np.inf)
        mirrored = hit & ~echoes
        if mirrored.any():
            echo_range[mirrored] = self._bounce(
                origins[mirrored],
                directions[mirrored],
                hits.distance[mirrored],
                normal[seg[mirrored]],
                seg_a,
                seg_b,
                smooth,
                normal,
            )
        shape = (cfg.count, cfg.rays_per_cone)
        reading = echo_range.reshape(shape).min(axis=1)
        true_range = hits.distance.reshape(shape).min(axis=1)
        specular = (true_range < cfg.max_range) & (reading > true_range + 0.3)
        if rng is not None:
            sd = cfg.noise_sd + cfg.noise_sd_per_m * np.minimum(reading, cfg.max_range)
            reading = reading + rng.standard_normal(cfg.count) * sd
            reading[rng.random(cfg.count) < cfg.dropout] = np.inf
        return SonarScan(
            ranges=np.clip(reading, cfg.min_range, cfg.max_range).astype(np.float32),
            true_ranges=np.minimum(true_range, cfg.max_range).astype(np.float32),
            specular=specular,
        )

    def _nearby_segments(self, pose: np.ndarray):
        """Segments whose bounding box comes within the maximum range: the rest can't echo."""
        reach = self.config.max_range + self.config.mount_radius
        keep = np.all((self._lo <= pose[:2] + reach) & (self._hi >= pose[:2] - reach), axis=1)
        seg = self.segments
        return seg.a[keep], seg.b[keep], seg.smooth[keep], seg.normal[keep]

    def _bounce(self, origins, directions, first, first_normal, seg_a, seg_b, smooth, normal):
        """Trace mirrored rays one bounce: a multipath echo (too long) or a lost one (inf)."""
        hit_points = origins + directions * first[:, None]
        dot = np.einsum("rk,rk->r", directions, first_normal)
        reflected = directions - 2.0 * dot[:, None] * first_normal
        second = cast_rays(
            hit_points + reflected * 1e-6, reflected, seg_a, seg_b, self.config.max_range
        )
        ok = second.segment >= 0
        seg = np.where(ok, second.segment, 0)
        cos_incidence = np.abs(np.einsum("rk,rk->r", reflected, normal[seg]))
        echoes = ok & (~smooth[seg] | (cos_incidence >= self._cos_critical))
        return np.where(echoes, first + second.distance, np.inf)


@dataclass
class IRRing:
    """Short-range IR proximity sensors at the sonar bearings."""

    segments: SegmentArrays
    config: IRConfig = field(default_factory=IRConfig)
    mount_radius: float = 0.25

    def __post_init__(self) -> None:
        angle = np.arange(self.config.count) * (2.0 * np.pi / self.config.count)
        self._unit = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        self._lo = np.minimum(self.segments.a, self.segments.b)
        self._hi = np.maximum(self.segments.a, self.segments.b)

    def read(self, pose: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """(16,) float32 metres; ``max_range`` where nothing is close."""
        cfg = self.config
        c, s = np.cos(pose[2]), np.sin(pose[2])
        unit = self._unit @ np.array([[c, s], [-s, c]])
        origins = pose[:2] + self.mount_radius * unit
        reach = cfg.max_range + self.mount_radius
        near = np.all((self._lo <= pose[:2] + reach) & (self._hi >= pose[:2] - reach), axis=1)
        hits = cast_rays(origins, unit, self.segments.a[near], self.segments.b[near], cfg.max_range)
        reading = hits.distance
        if rng is not None:
            reading = reading + rng.normal(0.0, cfg.noise_sd, cfg.count)
        return np.clip(reading, 0.0, cfg.max_range).astype(np.float32)
