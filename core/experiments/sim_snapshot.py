"""``pavlov sim``: drive a wander route and draw what the robot sensed, in one picture.

The picture (``snapshot.png``) shows the map with the true and the odometric path,
the sonar cones of the last scan with specular misses marked, the local
occupancy grid with its four quadrants and the oracle's feature for each, the
colour camera image and the panorama. It is the first thing a new user sees.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle, Wedge  # noqa: E402

from core.labels import DIRECTIONS, FEATURES  # noqa: E402
from core.perception import OccupancyGrid, oracle_features  # noqa: E402
from core.perception.grid import HALF_EXTENT  # noqa: E402
from core.sim.env import PavlovSim, SimConfig  # noqa: E402
from core.sim.sonar import SonarScan  # noqa: E402
from core.sim.wander import Wanderer  # noqa: E402
from core.world.model import KIND_DOOR, World  # noqa: E402


@dataclass(frozen=True)
class SimRun:
    """A recorded wander run.

    Attributes:
        true_path, odometric_path: (K+1, 3) poses x, y (m), theta (rad).
        scan: the last sonar scan; grid: (32, 32) log-odds at the end.
        camera: (100, 100, 3) uint8; panorama: (120, 720) uint8.
        bumps: how many steps a bumper fired.
    """

    true_path: np.ndarray
    odometric_path: np.ndarray
    scan: SonarScan
    grid: np.ndarray
    camera: np.ndarray
    panorama: np.ndarray
    bumps: int


def wander(world: World, *, seed: int, steps: int, start: str | None = None) -> SimRun:
    """Drive the wander behaviour for ``steps`` steps from a named start."""
    sim = PavlovSim(world, SimConfig())
    options = {"start": start} if start else None
    obs, info = sim.reset(seed=seed, options=options)
    wanderer = Wanderer(np.random.default_rng([seed, 1]))
    grid = OccupancyGrid(sim.config.sonar)
    grid.integrate(obs["sonar"])
    true_path, odo_path, bumps = [info["true_pose"]], [obs["odometry"]], 0
    for _ in range(steps):
        obs, _, _, _, info = sim.step(wanderer.act(obs))
        grid.move(obs["odometry_delta"])
        grid.integrate(obs["sonar"])
        true_path.append(info["true_pose"])
        odo_path.append(obs["odometry"])
        bumps += int(obs["bumpers"].any())
    assert sim.last_scan is not None
    return SimRun(
        true_path=np.array(true_path),
        odometric_path=np.array(odo_path),
        scan=sim.last_scan,
        grid=grid.logodds.copy(),
        camera=sim.render_camera(),
        panorama=sim.render_panorama(),
        bumps=bumps,
    )


def run_sim(world: World, *, seed: int, steps: int, out_dir: str | Path) -> Path:
    """Run :func:`wander` and write ``out_dir/snapshot.png`` and ``out_dir/run.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run = wander(world, seed=seed, steps=steps)
    path = out / "snapshot.png"
    draw_snapshot(world, run).savefig(path, dpi=110)
    plt.close("all")
    drift = float(np.linalg.norm(run.true_path[-1, :2] - run.odometric_path[-1, :2]))
    summary = {
        "map": world.name,
        "seed": seed,
        "steps": steps,
        "final_true_pose": run.true_path[-1].tolist(),
        "final_odometric_pose": run.odometric_path[-1].tolist(),
        "odometry_error_m": drift,
        "bumps": run.bumps,
        "specular_sonars_last_scan": int(run.scan.specular.sum()),
        "oracle_last": [FEATURES[i] for i in oracle_features(world, run.true_path[-1])],
    }
    (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
    return path


def draw_snapshot(world: World, run: SimRun) -> plt.Figure:
    """The snapshot figure: map and paths, grid with quadrants, camera, panorama."""
    fig = plt.figure(figsize=(15, 9.5), constrained_layout=True)
    grid_spec = fig.add_gridspec(3, 3, height_ratios=[1, 1, 0.55], width_ratios=[1.9, 1, 1])
    ax_map = fig.add_subplot(grid_spec[0:2, 0])
    ax_grid = fig.add_subplot(grid_spec[0, 1])
    ax_zoom = fig.add_subplot(grid_spec[0, 2])
    ax_camera = fig.add_subplot(grid_spec[1, 1])
    ax_quads = fig.add_subplot(grid_spec[1, 2])
    ax_pano = fig.add_subplot(grid_spec[2, :])
    _draw_map(ax_map, world, run)
    pose = run.true_path[-1]
    _draw_sonar(ax_zoom, world, pose, run.scan)
    _draw_grid(ax_grid, run.grid, oracle_features(world, pose))
    ax_camera.imshow(run.camera)
    ax_camera.set_title("colour camera (100x100, 60 deg)", fontsize=9)
    ax_camera.axis("off")
    _draw_quadrants(ax_quads, run.grid)
    ax_pano.imshow(run.panorama, cmap="gray", vmin=0, vmax=255, aspect="auto")
    ax_pano.set_title(
        "panorama (120x720 grey, 360 deg; column 0 = heading, then counter-clockwise)"
    )
    ax_pano.set_xticks([0, 180, 360, 540, 719], ["front", "left", "back", "right", "front"])
    ax_pano.set_yticks([])
    drift = np.linalg.norm(run.true_path[-1, :2] - run.odometric_path[-1, :2])
    fig.suptitle(
        f"Pavlov sim - map '{world.name}', {len(run.true_path) - 1} steps, "
        f"odometry error {drift:.2f} m, {run.bumps} bumps",
        fontsize=13,
    )
    return fig


def _draw_walls(ax: plt.Axes, world: World) -> None:
    seg = world.segments
    for a, b, smooth, kind in zip(seg.a, seg.b, seg.smooth, seg.kind, strict=True):
        if kind == KIND_DOOR:
            style = {"color": "#8b5a2b", "lw": 3.0}
        else:
            style = {"color": "#333333" if smooth else "#b0582b", "lw": 2.0 if smooth else 2.6}
        ax.plot([a[0], b[0]], [a[1], b[1]], solid_capstyle="butt", **style)
    for door in world.doors:
        if door.open:
            ax.plot(*door.center, marker="s", ms=4, color="#8b5a2b", alpha=0.6)


def _draw_map(ax: plt.Axes, world: World, run: SimRun) -> None:
    for room in world.rooms:
        colour = "#f3f0e6" if room.kind == "room" else "#eef3f7"
        ax.add_patch(Polygon(np.asarray(room.polygon), closed=True, fc=colour, ec="none"))
        if room.kind == "room":
            cx, cy = np.asarray(room.polygon).mean(axis=0)
            ax.text(cx, cy, room.name, ha="center", va="center", fontsize=14, color="#777")
    _draw_walls(ax, world)
    ax.scatter(world.nodes.xy[:, 0], world.nodes.xy[:, 1], s=2, c="#9ab", zorder=1)
    for name, index in world.nodes.landmarks.items():
        if name.isdigit():
            x, y = world.nodes.xy[index]
            ax.annotate(name, (x, y), xytext=(3, 3), textcoords="offset points", fontsize=8)
    for can in world.trash_cans:
        for name, xy in can.positions.items():
            ax.text(xy[0] + 0.3, xy[1] + 0.3, name, fontsize=7, color="#a80")
        ax.add_patch(Circle(can.xy, can.radius, fc="#e8c800", ec="#806e00", zorder=4))
    ax.plot(run.true_path[:, 0], run.true_path[:, 1], color="#1f77b4", lw=1.4, label="true path")
    ax.plot(
        run.odometric_path[:, 0],
        run.odometric_path[:, 1],
        color="#d62728",
        lw=1.1,
        ls="--",
        label="odometric path",
    )
    x, y, theta = run.true_path[-1]
    ax.add_patch(Circle((x, y), 0.25, fc="#1f77b4", ec="k", zorder=5))
    ax.arrow(x, y, 0.5 * np.cos(theta), 0.5 * np.sin(theta), width=0.05, color="k", zorder=6)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_title("map: smooth walls dark, rough walls brown; nodes as dots")
    ax.set_xlabel("x (m, east)")
    ax.set_ylabel("y (m, north)")


def _draw_sonar(ax: plt.Axes, world: World, pose: np.ndarray, scan: SonarScan) -> None:
    """Sonar cones of the last scan around the robot; red where specular reflection struck."""
    _draw_walls(ax, world)
    x, y, theta = pose
    half_cone = 12.5
    for k, (reading, specular) in enumerate(zip(scan.ranges, scan.specular, strict=True)):
        axis = np.rad2deg(theta + k * 2 * np.pi / 16)
        lost = reading >= 6.49
        colour = "#d62728" if specular else ("#bbbbbb" if lost else "#2ca02c")
        radius = min(float(reading), 6.5)
        ax.add_patch(
            Wedge(
                (x, y),
                radius,
                axis - half_cone,
                axis + half_cone,
                fc=colour,
                alpha=0.25 if lost else 0.4,
                ec=colour,
                lw=0.6,
            )
        )
    ax.add_patch(Circle((x, y), 0.25, fc="#1f77b4", ec="k", zorder=5))
    ax.set_xlim(x - 4, x + 4)
    ax.set_ylim(y - 4, y + 4)
    ax.set_aspect("equal")
    ax.set_title("last sonar scan\ngreen echo, red specular, grey no echo", fontsize=9)


def _draw_grid(ax: plt.Axes, logodds: np.ndarray, oracle: np.ndarray) -> None:
    """The grid in the robot frame (robot faces up), quadrants outlined, oracle labels."""
    probability = 1.0 / (1.0 + np.exp(-logodds))
    extent = (HALF_EXTENT, -HALF_EXTENT, -HALF_EXTENT, HALF_EXTENT)  # left is +y
    ax.imshow(probability, cmap="gray_r", vmin=0, vmax=1, extent=extent)
    colours = ("#1f77b4", "#2ca02c", "#d62728", "#9467bd")
    # Half-grid rectangles (x0, y0, width, height) in display coordinates: the x axis
    # is the robot's y, running from +3.2 (left) to -3.2 (right).
    inset = 0.06  # so that overlapping outlines stay visible side by side
    rects = [
        (3.2 - inset, inset, -6.4 + 2 * inset, 3.2 - 2 * inset),
        (3.2 - 2 * inset, -3.2 + 2 * inset, -3.2 + 2 * inset, 6.4 - 4 * inset),
        (3.2 - 3 * inset, -3.2 + 3 * inset, -6.4 + 6 * inset, 3.2 - 4 * inset),
        (-4 * inset, -3.2 + 4 * inset, -3.2 + 4 * inset, 6.4 - 8 * inset),
    ]
    for (x0, y0, w, h), colour in zip(rects, colours, strict=True):
        ax.add_patch(Rectangle((x0, y0), w, h, fill=False, ec=colour, lw=1.5, ls="--"))
    ax.plot(0, 0, marker="^", ms=9, color="#1f77b4")
    positions = {"front": (0, 2.9), "left": (2.0, 0), "back": (0, -2.9), "right": (-2.0, 0)}
    for k, direction in enumerate(DIRECTIONS):
        px, py = positions[direction]
        ax.text(
            px,
            py,
            f"{direction}: {FEATURES[oracle[k]]}",
            ha="center",
            va="center",
            fontsize=8,
            color=colours[k],
            bbox={"fc": "white", "alpha": 0.8, "lw": 0},
        )
    ax.set_title(
        "local grid 32x32, 0.2 m cells (robot faces up)\n"
        "quadrants outlined, oracle feature per direction",
        fontsize=9,
    )
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_quadrants(ax: plt.Axes, logodds: np.ndarray) -> None:
    from core.perception import quadrants

    quads = quadrants(logodds)  # (4, 16, 32), each facing up
    tiles = np.zeros((16 * 2 + 1, 32 * 2 + 1), dtype=np.float32)
    for k in range(4):
        r, c = divmod(k, 2)
        tiles[r * 17 : r * 17 + 16, c * 33 : c * 33 + 32] = 1.0 / (1.0 + np.exp(-quads[k]))
    tiles[16, :] = 1.0
    tiles[:, 32] = 1.0
    ax.imshow(tiles, cmap="gray_r", vmin=0, vmax=1)
    for k, direction in enumerate(DIRECTIONS):
        r, c = divmod(k, 2)
        ax.text(c * 33 + 16, r * 17 + 1.5, direction, ha="center", fontsize=8, color="#c00")
    ax.set_title(
        "the four half-grids a detector reads\n(512 cells each, rotated to face up)", fontsize=9
    )
    ax.axis("off")
