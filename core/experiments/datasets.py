"""Training and test sets collected from the simulator, for the two concept-learning experiments.

* :func:`collect_grids` -- local occupancy grids built by the sonar ring while the robot
  wanders (specular loss and sensor noise come from the simulator), each labelled with the
  oracle's feature per direction (:func:`core.perception.oracle_features` at the true pose).
* :func:`collect_camera` -- colour camera images in the Lab with the yellow trash can at one
  of its positions, each with a fresh random :class:`~core.sim.lighting.Lighting`, converted
  to the 400 thresholded inputs and labelled from the can's true bearing and distance.

Both draw everything from one ``numpy.random.default_rng(seed)``; different seeds give
different routes (different episodes, start poses and noise), so a training set and a test
set made from two seeds never share a grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import points_in_polygon
from core.learn.hsi import camera_to_input, trashcan_labels
from core.perception import OccupancyGrid, oracle_features
from core.sim.camera import render_camera, visible_can
from core.sim.env import PavlovSim, SimConfig
from core.sim.lighting import Lighting
from core.sim.wander import Wanderer
from core.world.model import Pose, World

GRIDS_PER_EPISODE: int = 10
"""Grids taken from one wander episode before the robot is moved to a fresh random start."""


@dataclass(frozen=True)
class GridDataset:
    """Occupancy grids and the oracle's features.

    Attributes:
        grids: (N, 32, 32) float32 log-odds, robot frame (see :mod:`core.perception.grid`).
        labels: (N, 4) int64 feature indices (:data:`core.labels.FEATURES`) per direction
            (:data:`core.labels.DIRECTIONS`), from the oracle at the true pose.
        poses: (N, 3) float64 true poses ``(x, y, theta)`` (metres, radians).
        episodes: (N,) int64 index of the wander episode each grid came from.
    """

    grids: np.ndarray
    labels: np.ndarray
    poses: np.ndarray
    episodes: np.ndarray

    def __len__(self) -> int:
        return int(self.grids.shape[0])


@dataclass(frozen=True)
class CameraDataset:
    """Camera images of the Lab and the trash-can labels.

    Attributes:
        images: (N, 100, 100, 3) uint8 RGB.
        inputs: (N, 400) float32 in {0, 1}, :func:`core.learn.hsi.camera_to_input`.
        labels: (N, 6) float32 in {0, 1}, order :data:`core.learn.networks.TRASHCAN_OUTPUTS`.
        poses: (N, 3) float64 camera poses ``(x, y, theta)``.
        can_positions: (N,) str, the named position of the can in each image.
    """

    images: np.ndarray
    inputs: np.ndarray
    labels: np.ndarray
    poses: np.ndarray
    can_positions: np.ndarray

    def __len__(self) -> int:
        return int(self.images.shape[0])


CORRIDOR_FRACTION: float = 0.75
"""Share of episodes that start in a corridor. Nodes are spread evenly over the floor, so
uniform starts would put most grids in the big rooms (almost all "opening"); the navigator
reads features mostly in corridors, where walls, openings and doors alternate."""


def corridor_nodes(world: World) -> np.ndarray:
    """(K,) int64 indices of the topological nodes that lie in a room of kind ``"corridor"``."""
    kinds = {room.name: room.kind for room in world.rooms}
    inside = [kinds.get(world.room_at(xy) or "") == "corridor" for xy in world.nodes.xy]
    return np.flatnonzero(inside).astype(np.int64)


def random_start(
    world: World,
    rng: np.random.Generator,
    corridor_fraction: float = CORRIDOR_FRACTION,
    corridor_pool: np.ndarray | None = None,
) -> np.ndarray:
    """A start pose at a random node with a random heading, (3,) float64.

    With probability ``corridor_fraction`` the node is drawn among the corridor nodes
    (``corridor_pool``, by default :func:`corridor_nodes`; skipped when the map has none),
    otherwise among all nodes.
    """
    pool = corridor_nodes(world) if corridor_pool is None else corridor_pool
    if not (pool.size and rng.random() < corridor_fraction):
        pool = np.arange(len(world.nodes))
    x, y = world.nodes.xy[pool[int(rng.integers(pool.size))]]
    return np.array([x, y, rng.uniform(-np.pi, np.pi)], dtype=np.float64)


def collect_grids(
    world: World,
    *,
    seed: int,
    n_grids: int,
    every: int = 10,
    warmup: int = 20,
    start: str | Pose | tuple[float, float, float] | None = None,
    grids_per_episode: int = GRIDS_PER_EPISODE,
    corridor_fraction: float = CORRIDOR_FRACTION,
) -> GridDataset:
    """Wander and record a grid every ``every`` steps.

    Each episode starts at ``start`` (first episode only) or at a random node with a random
    heading (see :func:`random_start`), drives ``warmup`` steps to fill the grid, then
    takes ``grids_per_episode`` grids ``every`` steps apart; episodes follow until
    ``n_grids`` grids are taken.

    Args:
        world: the map.
        seed: seeds the one generator behind starts, simulator seeds and the wanderer.
        n_grids: how many grids to take.
        every: steps between two grids of one episode.
        warmup: steps before the first grid of an episode.
        start: optional start of the first episode (a start name or a pose).
        grids_per_episode: grids per episode (variety of places versus cost of warm-up).
        corridor_fraction: see :func:`random_start`.

    Returns:
        A :class:`GridDataset` of ``n_grids`` grids.
    """
    rng = np.random.default_rng(seed)
    grids, labels, poses, episodes = [], [], [], []
    episode, pool = 0, corridor_nodes(world)
    while len(grids) < n_grids:
        first = (
            start
            if (episode == 0 and start is not None)
            else random_start(world, rng, corridor_fraction, pool)
        )
        sim = PavlovSim(world, SimConfig())
        obs, info = sim.reset(seed=int(rng.integers(2**31)), options={"start": first})
        wanderer = Wanderer(np.random.default_rng(int(rng.integers(2**31))))
        grid = OccupancyGrid(sim.config.sonar)
        grid.integrate(obs["sonar"])
        wanted = min(grids_per_episode, n_grids - len(grids))
        for step in range(1, warmup + every * (wanted - 1) + 1):
            obs, _, _, _, info = sim.step(wanderer.act(obs))
            grid.move(obs["odometry_delta"])
            grid.integrate(obs["sonar"])
            if step >= warmup and (step - warmup) % every == 0:
                grids.append(grid.logodds.copy())
                poses.append(info["true_pose"])
                episodes.append(episode)
        episode += 1
    pose_array = np.asarray(poses, dtype=np.float64)
    labels = [oracle_features(world, pose) for pose in pose_array]
    return GridDataset(
        grids=np.asarray(grids, dtype=np.float32),
        labels=np.asarray(labels, dtype=np.int64).reshape(-1, 4),
        poses=pose_array,
        episodes=np.asarray(episodes, dtype=np.int64),
    )


def collect_camera(
    world: World,
    *,
    seed: int,
    n_images: int,
    room: str = "Lab",
    aim_fraction: float = 0.5,
    aim_noise_deg: float = 25.0,
    aim_max_distance: float = 5.0,
    wall_margin: float = 0.5,
    can_margin: float = 0.6,
) -> CameraDataset:
    """Camera images from random poses in ``room``, about half of them showing the can.

    For every image the can is put at a random one of its named positions. With probability
    ``aim_fraction`` the camera stands at a uniform distance in ``[can_margin,
    aim_max_distance]`` from the can, in a uniform direction, and looks at it with uniform
    noise of +-``aim_noise_deg`` (so far, near and very-near views are all common); otherwise
    it stands anywhere in the room with a uniform heading. Positions closer than
    ``wall_margin`` to the room's bounding box edges are redrawn. Each image has its own
    :meth:`Lighting.sample` and pixel noise, so the yellow threshold must cope.

    Returns:
        A :class:`CameraDataset`; labels are :func:`trashcan_labels` of :func:`visible_can`
        (all false when the can is not visible, e.g. behind the Lab's inner wall).
    """
    can = world.trash_can()
    if can is None:
        raise ValueError(f"map {world.name!r} has no trash can")
    rng = np.random.default_rng(seed)
    polygon = np.asarray(world.room(room).polygon, dtype=np.float64)
    low, high = polygon.min(axis=0) + wall_margin, polygon.max(axis=0) - wall_margin
    names = sorted(can.positions)
    worlds = {name: world.with_trash_can_at(name) for name in names}
    images, inputs, labels, poses, positions = [], [], [], [], []
    while len(images) < n_images:
        name = names[int(rng.integers(len(names)))]
        can_xy = np.asarray(can.positions[name], dtype=np.float64)
        aim = rng.random() < aim_fraction
        if aim:
            distance = rng.uniform(can_margin, aim_max_distance)
            direction = rng.uniform(-np.pi, np.pi)
            xy = can_xy + distance * np.array([np.cos(direction), np.sin(direction)])
        else:
            xy = rng.uniform(low, high)
        inside = bool(np.all((xy >= low) & (xy <= high)))
        if not inside or not points_in_polygon(xy[None], polygon)[0]:
            continue
        if np.hypot(*(xy - can_xy)) < can_margin:
            continue
        if aim:
            to_can = can_xy - xy
            heading = np.arctan2(to_can[1], to_can[0])
            heading += np.radians(rng.uniform(-aim_noise_deg, aim_noise_deg))
        else:
            heading = rng.uniform(-np.pi, np.pi)
        pose = np.array([xy[0], xy[1], heading], dtype=np.float64)
        scene = worlds[name]
        image = render_camera(scene, pose, Lighting.sample(rng), rng=rng)
        seen = visible_can(scene, pose)
        label = trashcan_labels(*seen) if seen is not None else np.zeros(6, dtype=bool)
        images.append(image)
        inputs.append(camera_to_input(image))
        labels.append(label)
        poses.append(pose)
        positions.append(name)
    return CameraDataset(
        images=np.asarray(images, dtype=np.uint8),
        inputs=np.asarray(inputs, dtype=np.float32),
        labels=np.asarray(labels, dtype=np.float32),
        poses=np.asarray(poses, dtype=np.float64),
        can_positions=np.asarray(positions),
    )
