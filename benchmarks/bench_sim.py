"""Speed of the simulator's sensing on the built-in map, one core.

Prints median microseconds per call for a sonar scan (16 sonars, default rays per
cone), a grid update (carry the grid by odometry + integrate one scan), a sensor
step (drive + odometry + sonar + IR + grid, no cameras), the colour camera and
the panorama. Poses come from a wander run so the figures reflect real views.

    python benchmarks/bench_sim.py [--json] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from timing import median_us  # noqa: E402

from core.perception import OccupancyGrid  # noqa: E402
from core.sim.camera import render_camera, render_panorama  # noqa: E402
from core.sim.env import PavlovSim, SimConfig  # noqa: E402
from core.sim.wander import Wanderer  # noqa: E402
from core.world import load_world  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    world = load_world()
    sim = PavlovSim(world, SimConfig())
    obs, _ = sim.reset(seed=0)
    wanderer = Wanderer(np.random.default_rng(0))
    poses, scans, deltas = [], [], []
    for _ in range(400):
        obs, _, _, _, info = sim.step(wanderer.act(obs))
        poses.append(info["true_pose"])
        scans.append(obs["sonar"])
        deltas.append(obs["odometry_delta"])
    rng = np.random.default_rng(1)
    grid = OccupancyGrid(sim.config.sonar)

    def grid_update(i: int) -> None:
        grid.move(deltas[i])
        grid.integrate(scans[i])

    def sensor_step(_: int) -> None:
        step_obs, *_ = sim.step(wanderer.act(sim_obs[0]))
        sim_obs[0] = step_obs
        grid.move(step_obs["odometry_delta"])
        grid.integrate(step_obs["sonar"])

    sim_obs = [obs]
    indices = list(range(len(poses)))
    few = indices[::8]
    figures = {
        "sonar_scan_us": median_us(lambda i: sim.sonar.scan(poses[i], rng), indices, args.repeats),
        "grid_update_us": median_us(grid_update, indices, args.repeats),
        "sensor_step_us": median_us(sensor_step, indices, args.repeats),
        "camera_us": median_us(
            lambda i: render_camera(world, poses[i], sim.lighting), few, args.repeats
        ),
        "panorama_us": median_us(
            lambda i: render_panorama(world, poses[i], sim.lighting), few, args.repeats
        ),
    }
    figures = {k: round(v, 1) for k, v in figures.items()}
    if args.json:
        print(json.dumps(figures))
        return
    aims = {
        "sonar_scan_us": 100,
        "grid_update_us": 40,
        "sensor_step_us": 200,
        "camera_us": 2000,
        "panorama_us": 5000,
    }
    print(f"{'figure':<16}{'median':>10}{'aim':>10}")
    for key, value in figures.items():
        print(f"{key:<16}{value:>10.1f}{aims[key]:>10}")


if __name__ == "__main__":
    main()
