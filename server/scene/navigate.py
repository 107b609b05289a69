"""The Navigate and Recycle folders of the teacher's panel, and clicks on the map.

Navigate: pick a room or landmark and Go, Stop, Kidnap (teleport the robot to a
random node without telling its odometry or belief), and, while "Click a node to go"
is ticked, a click on the floor near a node goes there (the click's ray meets the
floor plane z = 0; the nearest node within 0.75 m). The belief's entropy and the run's
status are shown under the buttons.

Recycle: pick the trash can's position A-D and Start hunt; the folder says "found"
when the robot announces the can. The can's cylinder follows the live world.

Every callback only queues a command (:meth:`LiveSession.submit`) that calls
:mod:`server.navigation` on the simulation thread.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
import viser
from torch import nn

from server import navigation
from server.live import LiveSession, LiveState
from server.navigation import NAVIGATION, RECYCLE
from server.scene.belief import BeliefView
from server.scene.world import node_name

GetDetector = Callable[[], "nn.Module | None"]
CLICK_MAX_M = 0.75
"""A click farther than this from every node is ignored."""
NOT_OURS = "Teaching drives the robot: **Stop** it in the Teach folder."
"""What the Navigate folder says when its Stop finds another module's controller driving."""


def floor_point(
    origin: tuple[float, float, float], direction: tuple[float, float, float]
) -> np.ndarray | None:
    """Where a ray meets the floor z = 0 (metres), or None if it never does."""
    o, d = np.asarray(origin, dtype=np.float64), np.asarray(direction, dtype=np.float64)
    if abs(d[2]) < 1e-9:
        return None
    t = -o[2] / d[2]
    return None if t < 0 else (o + t * d)[:2]


def goal_names(live: LiveSession) -> dict[str, int]:
    """Dropdown label -> node: rooms with an entrance node first, then numbered landmarks."""
    landmarks = live.world.nodes.landmarks
    rooms = [r.name for r in live.world.rooms if r.name in landmarks]
    others = [name for name in landmarks if name not in rooms]
    return {**{f"Room {r}": landmarks[r] for r in rooms},
            **{f"Node {n}": landmarks[n] for n in others}}  # fmt: skip


class NavigatePanel:
    """The Navigate folder (handles public, so tests can press them)."""

    def __init__(
        self, server: viser.ViserServer, live: LiveSession, get_detector: GetDetector | None
    ) -> None:
        self._live = live
        self._get_detector = get_detector
        self.goals = goal_names(live)
        gui = server.gui
        with gui.add_folder("Navigate"):
            self.goal = gui.add_dropdown(
                "Go to", tuple(self.goals), initial_value=next(iter(self.goals))
            )
            self.go = gui.add_button("Go", icon=viser.Icon.ROUTE, hint="Navigate on the belief")
            self.stop = gui.add_button("Stop", icon=viser.Icon.HAND_STOP, color="red")
            self.kidnap = gui.add_button(
                "Kidnap", icon=viser.Icon.GHOST, hint="Teleport the robot; the belief must recover"
            )
            self.click_to_go = gui.add_checkbox(
                "Click a node to go", True, hint="Click the floor near a node"
            )
            self.status = gui.add_markdown(_navigation_text({}))
        self.go.on_click(lambda _: self.go_to(self.goals[self.goal.value]))
        self.stop.on_click(lambda _: self.stop_run())
        self.kidnap.on_click(lambda _: self._live.submit(navigation.kidnap))
        server.scene.on_click()(self._on_scene_click)
        self._text = ""

    def go_to(self, node: int) -> None:
        """Queue a navigation to ``node`` (with the live detector, if one is promoted)."""
        # The adapter hands in its own guarded reader, which logs and returns None on error.
        detector = self._get_detector() if self._get_detector is not None else None
        self._live.submit(lambda s: navigation.start_navigation(s, node, detector=detector))

    def stop_run(self) -> None:
        """Queue a stop; if another controller (teaching) drives, say where its Stop is."""

        def done(future: Future) -> None:
            if future.exception() is None and future.result() is False:
                self.status.content = NOT_OURS
                self._text = NOT_OURS

        self._live.submit(navigation.stop).add_done_callback(done)

    def click(
        self, origin: tuple[float, float, float], direction: tuple[float, float, float]
    ) -> int | None:
        """Go to the node a scene click points at; that node, or None if none is near."""
        if not self.click_to_go.value:
            return None
        xy = floor_point(origin, direction)
        if xy is None:
            return None
        node = navigation.node_at(self._live.world, xy, CLICK_MAX_M)
        if node is not None:
            self.go_to(node)
        return node

    def sync(self, state: LiveState) -> None:
        text = _navigation_text(state.extras.get(NAVIGATION) or {})
        if text != self._text:
            self._text = self.status.content = text

    def _on_scene_click(self, event: Any) -> None:
        self.click(event.ray_origin, event.ray_direction)


class RecyclePanel:
    """The Recycle folder; moves the drawn can when the live world's can moves."""

    def __init__(
        self, server: viser.ViserServer, live: LiveSession, world_nodes: dict[str, object]
    ) -> None:
        self._live = live
        can = live.world.trash_can()
        self._can_handle = None
        if can is not None:
            self._can_handle = world_nodes.get(f"/world/trash_cans/{node_name(can.id)}")
        positions = tuple(sorted(can.positions)) if can is not None else ("-",)
        gui = server.gui
        with gui.add_folder("Recycle"):
            self.position = gui.add_dropdown(
                "Can at", positions, initial_value=can.position if can is not None else "-"
            )
            self.start = gui.add_button("Start hunt", icon=viser.Icon.RECYCLE, disabled=can is None)
            self.status = gui.add_markdown(_recycle_text({}))
        position = self.position
        self.start.on_click(
            lambda _: self._live.submit(lambda s: navigation.start_recycle(s, position.value))
        )
        self._text = ""
        self._can_xy: tuple[float, float] | None = None

    def sync(self, state: LiveState) -> None:
        text = _recycle_text(state.extras.get(RECYCLE) or {})
        if text != self._text:
            self._text = self.status.content = text
        can = self._live.world.trash_can()
        if can is not None and self._can_handle is not None and can.xy != self._can_xy:
            self._can_xy = can.xy
            self._can_handle.position = (*can.xy, can.height / 2)  # type: ignore[attr-defined]


class NavigationPanels:
    """The belief view plus both folders; :meth:`sync` follows one snapshot."""

    def __init__(
        self,
        server: viser.ViserServer,
        live: LiveSession,
        world_nodes: dict[str, object],
        get_detector: GetDetector | None = None,
    ) -> None:
        self.belief = BeliefView(server, live.world)
        self.navigate = NavigatePanel(server, live, get_detector)
        self.recycle = RecyclePanel(server, live, world_nodes)

    def sync(self, state: LiveState) -> None:
        """Draw ``state``'s belief and status (inside the adapter's ``server.atomic()``)."""
        self.belief.update(state)
        self.navigate.sync(state)
        self.recycle.sync(state)


def _navigation_text(published: dict[str, Any]) -> str:
    belief = published.get("belief")
    if belief is None:
        return "**Belief:** uniform (no navigation yet)"
    best = int(published.get("most_likely", 0))
    heading = ("E", "N", "W", "S")[best % 4]
    lines = [
        f"**Status:** {published.get('status', '?')} → node {published.get('goal')}",
        f"**Entropy:** {float(published.get('entropy', 0.0)):.2f} bits",
        f"**Most likely:** node {best // 4} facing {heading} (p = {float(belief[best]):.2f})",
        f"**Events:** {int(published.get('events', 0))}"
        + (f", kidnaps: {published['kidnaps']}" if published.get("kidnaps") else ""),
    ]
    return "  \n".join(lines)


def _recycle_text(published: dict[str, Any]) -> str:
    if not published:
        return "*No hunt yet.*"
    status = published.get("status", "?")
    if status == "found":
        steps = published.get("steps")
        return f"**Found** the can at {published.get('position')} after {steps} steps"
    distance = published.get("distance_m")
    far = "" if distance is None else f", {float(distance):.1f} m away"
    behaviour = published.get("behaviour") or "-"
    return f"**{status.capitalize()}** (can at {published.get('position')}{far}; {behaviour})"
