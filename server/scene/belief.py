"""The navigator's belief drawn over the map: one bar per (node, heading) state.

Scene nodes (world frame, +Z up, metres):

    /world/belief/bars         one batched node, S = 4 N boxes: the bar of state
                               ``node * 4 + heading`` stands ``BAR_OFFSET_M`` from its
                               node towards its heading; its height is proportional to
                               its probability (the most probable state is
                               ``MAX_BAR_M`` tall), never below ``MIN_BAR_M``
    /world/belief/most_likely  an arrow-like box on the most likely state, along its heading
    /world/belief/true_state   a sphere on the node the robot is really at (hidden truth)
    /world/belief/route        the planned route from the most likely node to the goal

The bars are redrawn only when ``state.extras["navigation"]["belief"]`` is a new array
(a new observation event); :class:`BeliefView` keeps no other state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import viser

from core.nav.map_model import true_state
from core.world.model import World
from server.live import LiveState
from server.navigation import NAVIGATION, world_model
from server.scene import frames
from server.scene.world import unit_box

BAR_OFFSET_M = 0.22
"""Metres from the node centre towards the bar's heading."""
BAR_WIDTH_M = 0.14
MAX_BAR_M = 1.5
"""Height of a bar whose state holds ``FULL_BAR_P`` or more of the belief, metres."""
FULL_BAR_P = 0.05
"""Probability drawn at full height: absolute, so a spread-out belief looks low and flat
(a uniform belief over 1,312 states is a field of slivers), a confident one tall."""
MIN_BAR_M = 0.01
"""Every state keeps a sliver, so the lattice of states stays visible."""
BAR_LOW = np.array([200, 210, 225], dtype=np.float64)
BAR_HIGH = np.array([41, 98, 155], dtype=np.float64)
MOST_LIKELY = (230, 126, 34)
TRUE_STATE = (39, 174, 96)
ROUTE = (230, 126, 34)
_HEADING_UNITS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


def bar_heights(belief: np.ndarray) -> np.ndarray:
    """``(S,)`` float32 metres: ``MAX_BAR_M * min(1, p / FULL_BAR_P)``, at least ``MIN_BAR_M``."""
    p = np.asarray(belief, dtype=np.float64)
    scaled = MAX_BAR_M * np.minimum(1.0, p / FULL_BAR_P)
    return np.maximum(scaled, MIN_BAR_M).astype(np.float32)


class BeliefView:
    """Draws the belief bars, the most likely and the true state, and the route."""

    def __init__(self, server: viser.ViserServer, world: World) -> None:
        self.world = world
        self.model = world_model(world)
        s_count = self.model.n_states
        heading = np.arange(s_count) % 4
        xy = np.repeat(self.model.nodes_xy, 4, axis=0) + BAR_OFFSET_M * _HEADING_UNITS[heading]
        self._xy = xy
        self._shown: Any = None  # the belief array last drawn
        scene = server.scene
        vertices, faces = unit_box()
        belief = np.full(s_count, 1.0 / s_count)
        self.bars = scene.add_batched_meshes_simple(
            "/world/belief/bars",
            vertices=vertices,
            faces=faces,
            batched_wxyzs=frames.yaw_wxyz_batch(heading * (np.pi / 2.0)),
            batched_positions=self._positions(bar_heights(belief)),
            batched_scales=self._scales(bar_heights(belief)),
            batched_colors=self._colours(belief),
            lod="off",
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=False,
        )
        self.most_likely = scene.add_box(
            "/world/belief/most_likely", color=MOST_LIKELY, dimensions=(0.6, 0.12, 0.06),
            position=(0.0, 0.0, 0.03), visible=False,
        )  # fmt: skip
        self.true_state = scene.add_icosphere(
            "/world/belief/true_state", radius=0.12, color=TRUE_STATE, position=(0.0, 0.0, 0.12)
        )
        self.route = scene.add_line_segments(
            "/world/belief/route", points=np.zeros((1, 2, 3), np.float32), colors=ROUTE,
            thickness=0.06, visible=False,
        )  # fmt: skip
        self.bars_visible = True

    def update(self, state: LiveState) -> None:
        """Follow one snapshot (call inside ``server.atomic()``)."""
        truth = true_state(self.model, state.true_pose)
        node = truth // 4
        self.true_state.position = (*self.model.nodes_xy[node].tolist(), 0.12)
        published = state.extras.get(NAVIGATION) or {}
        belief = published.get("belief")
        if belief is None or len(belief) != self.model.n_states or belief is self._shown:
            return
        self._shown = belief
        self.set_belief(np.asarray(belief), int(published.get("most_likely", np.argmax(belief))))
        self._set_route(list(published.get("route", [])))

    def set_belief(self, belief: np.ndarray, best: int | None = None) -> None:
        """Redraw the bars for ``belief: (S,)`` and mark state ``best`` (default argmax)."""
        heights = bar_heights(belief)
        self.bars.batched_positions = self._positions(heights)
        self.bars.batched_scales = self._scales(heights)
        self.bars.batched_colors = self._colours(belief)
        best = int(np.argmax(belief)) if best is None else best
        x, y = self.model.nodes_xy[best // 4]
        self.most_likely.position = (float(x), float(y), 0.03)
        self.most_likely.wxyz = frames.yaw_wxyz((best % 4) * np.pi / 2.0)
        self.most_likely.visible = True

    def _set_route(self, route: list[int]) -> None:
        if len(route) < 2:
            self.route.visible = False
            return
        xy = self.model.nodes_xy[route]
        points = np.zeros((len(route) - 1, 2, 3), dtype=np.float32)
        points[:, 0, :2], points[:, 1, :2] = xy[:-1], xy[1:]
        points[:, :, 2] = 0.04
        self.route.points = points
        self.route.visible = True

    def _positions(self, heights: np.ndarray) -> np.ndarray:
        return np.column_stack([self._xy, heights / 2.0]).astype(np.float32)

    def _scales(self, heights: np.ndarray) -> np.ndarray:
        n = len(heights)
        return np.column_stack([np.full(n, BAR_WIDTH_M), np.full(n, BAR_WIDTH_M), heights]).astype(
            np.float32
        )

    def _colours(self, belief: np.ndarray) -> np.ndarray:
        p = np.asarray(belief, dtype=np.float64)
        top = float(p.max()) if p.size and p.max() > 0 else 1.0
        t = np.sqrt(p / top)[:, None]
        return (BAR_LOW + t * (BAR_HIGH - BAR_LOW)).astype(np.uint8)
