"""SceneAdapter: the one place the app talks to viser.

It owns the :class:`viser.ViserServer` (on loopback only), draws the static map
once, builds the teacher's GUI, and keeps the moving nodes in step with the live
session. The session calls a listener on its simulation thread after every step;
that listener only stores the newest state and wakes a small updater thread,
which pushes at most ``max_fps`` frames a second, each one inside
``server.atomic()`` so a browser never draws half a frame. Steps in between are
coalesced (only the latest state is drawn).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping

import viser

from server.live import LiveSession, LiveState
from server.scene.gui import GetCounts, SaveGrid, TeacherPanel
from server.scene.robot import RobotView
from server.scene.world import add_world

log = logging.getLogger(__name__)


class SceneAdapter:
    """The teacher's 3D scene and control panel for one :class:`LiveSession`.

    Args:
        live: the session to show and to send commands to.
        host, port: where viser listens (loopback by default; ``port=0`` picks a free one).
        save_grid: ``save_grid(state, labels, labeller) -> id`` stores a labelled grid.
        get_counts: optional, the labelled-grid counts by direction and feature
            (see :data:`server.scene.gui.GetCounts`); without it the panel counts the
            saves of this session.
        max_fps: the most frames a second pushed to the browsers.
    """

    def __init__(
        self,
        live: LiveSession,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        save_grid: SaveGrid | None = None,
        get_counts: GetCounts | None = None,
        max_fps: float = 10.0,
    ) -> None:
        self.live = live
        self.host = host
        self._requested_port = port
        self._save_grid = save_grid
        self._get_counts = get_counts
        self._min_interval = 1.0 / max_fps
        self.server: viser.ViserServer | None = None
        self.robot: RobotView | None = None
        self.gui: TeacherPanel | None = None
        self.world_nodes: dict[str, object] = {}
        self._latest: LiveState | None = None
        self._latest_lock = threading.Lock()
        self._render_lock = threading.Lock()  # one frame at a time, whoever draws it
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._listening = False

    # ------------------------------------------------------------------ lifecycle

    @property
    def port(self) -> int | None:
        """The port viser actually listens on (None before :meth:`start`)."""
        return None if self.server is None else self.server.get_port()

    def start(self) -> None:
        """Start viser, draw the scene and the GUI, and follow the session."""
        if self.server is not None:
            return
        server = viser.ViserServer(
            host=self.host, port=self._requested_port, label="Pavlov", verbose=False
        )
        self.server = server
        server.scene.set_up_direction("+z")
        server.gui.configure_theme(
            control_width="medium",
            show_logo=False,
            show_share_button=False,
            brand_color=(41, 98, 155),
        )
        # Dock the control panel beside the canvas so that it never covers the map.
        server.gui.main_panel.dock_right()
        server.gui.main_panel.set_width(320)
        self._place_camera(server)
        self.world_nodes = add_world(server, self.live.world)
        self.robot = RobotView(
            server, self.live.sim.config.sonar, self.live.sim.config.robot.radius
        )
        self.gui = TeacherPanel(server, self.live, self._save_grid, self._get_counts)
        self.render(self.live.snapshot())
        self._stopping.clear()
        self._thread = threading.Thread(target=self._run, name="pavlov-scene", daemon=True)
        self._thread.start()
        if not self._listening:  # LiveSession has no remove_listener: register once
            self.live.add_listener(self._on_state)
            self._listening = True

    def stop(self) -> None:
        """Stop the updater and viser (within a second or two)."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None

    # ------------------------------------------------------------------ drawing

    def render(self, state: LiveState) -> None:
        """Draw ``state`` now as one atomic frame (the updater thread calls this)."""
        server, robot, gui = self.server, self.robot, self.gui
        if server is None or robot is None or gui is None:
            return
        with self._render_lock, server.atomic():
            robot.update(state)
            gui.sync(state)

    def set_prediction(
        self, labels: Mapping[str, str] | None, confidences: Mapping[str, float] | None = None
    ) -> None:
        """Show the feature detector's output per direction beside the oracle's.

        Args:
            labels: direction -> feature (None hides the prediction).
            confidences: direction -> probability in [0, 1] of that feature.
        """
        if self.server is not None and self.robot is not None:
            with self._render_lock, self.server.atomic():
                self.robot.set_prediction(labels, confidences)

    def _place_camera(self, server: viser.ViserServer) -> None:
        xmin, ymin, xmax, ymax = self.live.world.bounds
        cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
        span = max(xmax - xmin, ymax - ymin)
        # Look down at the map from the south, steeply, so the whole floor fits.
        server.initial_camera.look_at = (cx, cy - 0.03 * span, 0.0)
        server.initial_camera.position = (cx, cy - 0.42 * span, 0.8 * span)
        server.initial_camera.up = (0.0, 0.0, 1.0)

    # ------------------------------------------------------------------ following

    def _on_state(self, state: LiveState) -> None:
        """Listener on the simulation thread: keep the newest state, wake the updater."""
        with self._latest_lock:
            self._latest = state
        self._wake.set()

    def _run(self) -> None:
        last_frame = 0.0
        while not self._stopping.is_set():
            self._wake.wait(timeout=1.0)
            if self._stopping.is_set():
                return
            # Coalesce: wait out the rest of the frame interval, then draw the newest.
            delay = last_frame + self._min_interval - time.perf_counter()
            if delay > 0 and self._stopping.wait(delay):
                return
            self._wake.clear()
            with self._latest_lock:
                state, self._latest = self._latest, None
            if state is None:
                continue
            last_frame = time.perf_counter()
            try:
                self.render(state)
            except Exception:  # a drawing bug must not end the scene
                log.exception("scene update failed")
