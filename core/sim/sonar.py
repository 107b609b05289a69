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

from core.geometry import ray_segment_params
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


class _NearbySegments:
    """The segments that pass a range filter, in map order, as the casts use them.

    Attributes:
        count: W, how many.
        columns: (4, W, 1) start x, start y, edge ``b - a`` x, edge y (metres).
            Casts lay (ray, segment) pairs out as (W, R), segments down and rays
            across, so numpy's inner loops run along the many rays.
        normal: (W, 2) unit normals.
        echo_cos: (W,) least |cos incidence| that echoes: critical (smooth), -1 (rough).
    """

    def __init__(self, a: np.ndarray, b: np.ndarray, normal: np.ndarray, echo_cos: np.ndarray):
        self.count = len(a)
        edge = b - a
        self.columns = np.stack([a[:, 0], a[:, 1], edge[:, 0], edge[:, 1]])[:, :, None].copy()
        self.normal = np.ascontiguousarray(normal)
        self.echo_cos = echo_cos


class _SegmentFilter:
    """Bounding-box range filter, with the filtered arrays cached per outcome.

    A point keeps the segments whose bounding box comes within ``reach`` of it;
    the rest can't be hit. As the robot moves the outcome changes rarely, so the
    sliced arrays are cached by the raw (S, 4) test: a filter costs one small
    comparison and a dict look-up instead of a dozen fancy-indexing calls.
    """

    _MAX_CACHED = 4096  # test outcomes; a wander run on the built-in map meets a few hundred

    def __init__(self, segments: SegmentArrays, reach: float, echo_cos: np.ndarray) -> None:
        lo, hi = np.minimum(segments.a, segments.b), np.maximum(segments.a, segments.b)
        # keep <=> lo <= p + reach and hi >= p - reach, as one (S, 4) <= (4,) test.
        self._box = np.concatenate([lo, -hi], axis=1)
        self._reach = float(reach)
        self._segments = segments
        self._echo_cos = echo_cos
        self._cache: dict[bytes, _NearbySegments] = {}
        self._by_keep: dict[bytes, _NearbySegments] = {}  # outcomes that keep the same set share

    def __call__(self, x: float, y: float) -> _NearbySegments:
        r = self._reach
        inside = self._box <= np.array([x + r, y + r, -(x - r), -(y - r)])
        key = inside.tobytes()
        found = self._cache.get(key)
        if found is None:
            if len(self._cache) >= self._MAX_CACHED:
                self._cache.clear()
                self._by_keep.clear()
            keep = inside.all(axis=1)
            found = self._by_keep.get(keep.tobytes())
            if found is None:
                seg = self._segments
                found = _NearbySegments(
                    seg.a[keep], seg.b[keep], seg.normal[keep], self._echo_cos[keep]
                )
                self._by_keep[keep.tobytes()] = found
            self._cache[key] = found
        return found


def _nearest_hits(
    near: _NearbySegments,
    origins: np.ndarray,
    directions: np.ndarray,
    max_range: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of each ray among ``near``, as :func:`core.geometry.cast_rays` finds it.

    Args:
        origins, directions: (R, 2) metres and unit vectors.
        max_range: metres, a scalar or (R,) per ray.

    Returns:
        distance: (R,) metres, ``inf`` for no hit.
        segment: (R,) index into ``near``; 0 where nothing is hit (mask with distance).
    """
    n_rays = len(origins)
    if near.count == 0:
        return np.full(n_rays, np.inf), np.zeros(n_rays, np.intp)
    ax, ay, ex, ey = near.columns
    t = ray_segment_params(
        ax - origins[:, 0],
        ay - origins[:, 1],
        directions[:, 0],
        directions[:, 1],
        ex,
        ey,
        max_range,
    )[0]  # (W, R)
    # argmin takes the first of equal minima, as cast_rays does; with no hit it is 0.
    # min gives the same distances as t[segment, columns], for less.
    return t.min(axis=0), t.argmin(axis=0)


@dataclass
class SonarRing:
    """Simulates scans of the sonar ring against a map's segments.

    A scan is one cast of all ``count * rays_per_cone`` rays against the segments
    within range, a specular test per ray, and one more cast for the rays that a
    smooth surface mirrored away. It is written for few numpy calls: on arrays
    this small their fixed cost, not the arithmetic, is what takes the time.
    """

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
        # A hit echoes when |cos incidence| >= echo_cos of its segment; the cosine is
        # never negative, so -1 makes rough surfaces echo at any angle.
        echo_cos = np.where(self.segments.smooth, self._cos_critical, -1.0)
        self._reach = cfg.max_range + cfg.mount_radius
        self._nearby = _SegmentFilter(self.segments, self._reach, echo_cos)
        self._second_range: dict[tuple[float, int], np.ndarray] = {}

    def scan(self, pose: np.ndarray, rng: np.random.Generator | None) -> SonarScan:
        """Read all sonars from a true pose ``(x, y, theta)``; ``rng=None`` gives no noise."""
        return self._sense(pose, rng, None)[0]

    def scan_with_ir(
        self, pose: np.ndarray, rng: np.random.Generator | None, ir: IRRing
    ) -> tuple[SonarScan, np.ndarray]:
        """``(self.scan(pose, rng), ir.read(pose, rng))``, the same numbers and draws, faster.

        The IR rays ride along in the sonar's bounce cast (the IR's segments in
        range are among the sonar's), which saves one cast per step.
        """
        if ir.segments is not self.segments or ir.reach > self._reach:
            scan = self.scan(pose, rng)
            return scan, ir.read(pose, rng)
        return self._sense(pose, rng, ir)

    def _sense(
        self, pose: np.ndarray, rng: np.random.Generator | None, ir: IRRing | None
    ) -> tuple[SonarScan, np.ndarray | None]:
        cfg = self.config
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rotation_t = np.array([[c, s], [-s, c]])  # row vectors times R^T
        origins = self._mount @ rotation_t + pose[:2]  # (N, 2), N = count * rays
        directions = self._unit @ rotation_t  # (N, 2)
        near = self._nearby(pose[0], pose[1])
        distance, seg = _nearest_hits(near, origins, directions, cfg.max_range)
        hit = distance < np.inf
        normal = near.normal[seg]
        dot = np.einsum("rk,rk->r", directions, normal)  # cos of the incidence angle, signed
        echoes = hit & (np.abs(dot) >= near.echo_cos[seg])
        echo_range = np.where(echoes, distance, np.inf)
        mirrored = np.flatnonzero(hit ^ echoes)  # hit, but not echoed
        ir_distance = None
        if mirrored.size or ir is not None:
            # Mirrored rays go on one bounce from the mirror; the IR rays join this cast.
            first, first_normal = distance[mirrored], normal[mirrored]
            mirror_dir = directions[mirrored]
            hit_points = origins[mirrored] + mirror_dir * first[:, None]
            reflected = mirror_dir - 2.0 * dot[mirrored, None] * first_normal
            start = hit_points + reflected * 1e-6  # off the mirror, so it can't hit it again
            max_range: float | np.ndarray = cfg.max_range
            if ir is not None:
                ir_origins, ir_dirs = ir.rays(rotation_t, pose)
                start = np.concatenate([start, ir_origins])
                reflected = np.concatenate([reflected, ir_dirs])
                max_range = self._second_ranges(ir)[-len(start) :]
            second, seg2 = _nearest_hits(near, start, reflected, max_range)
            m = mirrored.size
            if m:
                seg2 = seg2[:m]
                cos2 = np.abs(np.einsum("rk,rk->r", reflected[:m], near.normal[seg2]))
                # A bounce that hits nothing has second = inf: inf whatever the test says.
                echo_range[mirrored] = np.where(
                    cos2 >= near.echo_cos[seg2], first + second[:m], np.inf
                )
            if ir is not None:
                ir_distance = second[m:]
        shape = (cfg.count, cfg.rays_per_cone)
        reading = echo_range.reshape(shape).min(axis=1)
        true_range = distance.reshape(shape).min(axis=1)
        specular = (true_range < cfg.max_range) & (reading > true_range + 0.3)
        if rng is not None:
            sd = cfg.noise_sd + cfg.noise_sd_per_m * np.minimum(reading, cfg.max_range)
            reading = reading + rng.standard_normal(cfg.count) * sd
            reading[rng.random(cfg.count) < cfg.dropout] = np.inf
        # minimum(maximum(...)) is np.clip without its wrapper's overhead (no NaNs here).
        ranges = np.minimum(np.maximum(reading, cfg.min_range), cfg.max_range)
        scan = SonarScan(
            ranges=ranges.astype(np.float32),
            true_ranges=np.minimum(true_range, cfg.max_range).astype(np.float32),
            specular=specular,
        )
        ir_reading = ir.finish(ir_distance, rng) if ir is not None else None
        return scan, ir_reading

    def _second_ranges(self, ir: IRRing) -> np.ndarray:
        """Per-ray maximum range of the second cast, read from the end: bounces, then IR."""
        key = (ir.config.max_range, ir.config.count)
        ranges = self._second_range.get(key)
        if ranges is None:
            n = len(self._unit)
            ranges = np.concatenate(
                [np.full(n, self.config.max_range), np.full(ir.config.count, ir.config.max_range)]
            )
            self._second_range[key] = ranges
        return ranges

    def _nearby_segments(self, pose: np.ndarray):
        """Segments whose bounding box comes within the maximum range: the rest can't echo.

        Returns ``(a, b, smooth, normal)`` (the arrays the scan's filter caches).
        """
        seg = self.segments
        lo, hi = np.minimum(seg.a, seg.b), np.maximum(seg.a, seg.b)
        keep = np.all((lo <= pose[:2] + self._reach) & (hi >= pose[:2] - self._reach), axis=1)
        return seg.a[keep], seg.b[keep], seg.smooth[keep], seg.normal[keep]


@dataclass
class IRRing:
    """Short-range IR proximity sensors at the sonar bearings."""

    segments: SegmentArrays
    config: IRConfig = field(default_factory=IRConfig)
    mount_radius: float = 0.25

    def __post_init__(self) -> None:
        angle = np.arange(self.config.count) * (2.0 * np.pi / self.config.count)
        self._unit = np.stack([np.cos(angle), np.sin(angle)], axis=1)
        self.reach = self.config.max_range + self.mount_radius
        self._nearby = _SegmentFilter(self.segments, self.reach, np.zeros(len(self.segments.a)))

    def read(self, pose: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """(16,) float32 metres; ``max_range`` where nothing is close."""
        c, s = np.cos(pose[2]), np.sin(pose[2])
        origins, unit = self.rays(np.array([[c, s], [-s, c]]), pose)
        near = self._nearby(pose[0], pose[1])
        return self.finish(_nearest_hits(near, origins, unit, self.config.max_range)[0], rng)

    def rays(self, rotation_t: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(count, 2) ray origins on the rim (metres) and unit directions, world frame."""
        unit = self._unit @ rotation_t
        return pose[:2] + self.mount_radius * unit, unit

    def finish(self, distance: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Readings from the (count,) distances to the nearest surface: noise, then limits."""
        cfg = self.config
        if rng is not None:
            distance = distance + rng.normal(0.0, cfg.noise_sd, cfg.count)
        return np.minimum(np.maximum(distance, 0.0), cfg.max_range).astype(np.float32)
