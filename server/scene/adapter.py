"""SceneAdapter: the one place the app talks to viser.

It owns the :class:`viser.ViserServer` (on loopback only), draws the static map
once, builds the teacher's GUI, and keeps the moving nodes in step with the live
session. The session calls a listener on its simulation thread after every step;
that listener only stores the newest state and wakes a small updater thread,
which pushes at most ``max_fps`` frames a second, each one inside
``server.atomic()`` so a browser never draws half a frame. Steps in between are
coalesced (only the latest state is drawn).

With a live feature detector (``get_detector``) the same thread runs it on the drawn
grid at most ``PREDICTION_HZ`` times a second (once per simulator step at most) and
shows its prediction beside the oracle's; about once a second it also polls the
training job the Training folder follows (``job_status``) and the current model.
viser's callbacks only queue commands for the session, read snapshots, or call the
app's collaborators (``save_grid``, ``start_job``, ``promote``).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import viser
from torch import nn

from core.labels import DIRECTIONS, FEATURES
from core.learn.predict import predict_features
from server.live import LiveSession, LiveState
from server.scene.gui import GetCounts, Prediction, SaveGrid, TeacherPanel
from server.scene.navigate import NavigationPanels
from server.scene.robot import RobotView
from server.scene.teach import Teaching, TeachPanel
from server.scene.training import JobStatus, Promote, StartJob, TrainingPanel
from server.scene.world import add_world
from server.settings import MAX_SCENE_FPS, valid_scene_fps

log = logging.getLogger(__name__)

PREDICTION_HZ = 4.0
"""The most times a second the live detector runs on the drawn grid."""
POLL_INTERVAL_S = 1.0
"""Seconds between polls of the followed training job and of the current model."""


class SceneAdapter:
    """The teacher's 3D scene and control panel for one :class:`LiveSession`.

    Args:
        live: the session to show and to send commands to.
        host, port: where viser listens (loopback by default; ``port=0`` picks a free one).
        save_grid: ``save_grid(state, labels, labeller) -> id`` stores a labelled grid.
        get_counts: optional, the labelled-grid counts by direction and feature
            (see :data:`server.scene.gui.GetCounts`); without it the panel counts the
            saves of this session.
        max_fps: the most frames a second pushed to the browsers, in
            (0, :data:`~server.settings.MAX_SCENE_FPS`] (``pavlov serve --scene-fps``).
        get_detector: optional, returns the live (promoted) feature detector or None.
            While it returns a model, its prediction per direction is drawn beside the
            oracle's on the grid (the updater owns :meth:`set_prediction` then), and
            Capture pre-fills the Label folder's dropdowns with it.
        get_detector_id: optional, the live detector's model id (shown in the panel).
        start_job: optional, ``start_job(kind, {"epochs": n, "optimizer": name}) -> id``
            queues a training job (the Training folder's Start button). ``ValueError``
            and ``LookupError`` are shown to the teacher.
        job_status: optional, ``job_status(id) -> {"status", "epochs", "error",
            "model_id"}``, polled about once a second while the job is unfinished.
        promote: optional, ``promote(model_id)`` makes a finished job's model live
            (the Promote button).
        teaching: optional, the teaching service (:class:`server.scene.teach.Teaching`):
            the Teach folder and the stored views with their values per task.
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
        get_detector: Callable[[], nn.Module | None] | None = None,
        start_job: StartJob | None = None,
        job_status: JobStatus | None = None,
        promote: Promote | None = None,
        get_detector_id: Callable[[], int | None] | None = None,
        teaching: Teaching | None = None,
    ) -> None:
        self.live = live
        self._get_detector = get_detector
        self._get_detector_id = get_detector_id
        self._teaching = teaching  # the Teach folder's service (server.teaching)
        self.teach: TeachPanel | None = None
        self._teach_done = threading.Event()  # the Teach panel is built, or failed to be
        self.teach_waiting: Any = None  # the Teach folder's note while the views are prepared
        self._start_job = start_job
        self._job_status = job_status
        self._promote = promote
        self.training: TrainingPanel | None = None
        self.navigation: NavigationPanels | None = None  # belief, Navigate, Recycle
        self._shown: LiveState | None = None  # the state last drawn
        self._predict_lock = threading.Lock()  # one forward pass at a time
        self._prediction_key: tuple[Any, ...] | None = None
        self._last_prediction = -math.inf
        self.host = host
        self._requested_port = port
        self._save_grid = save_grid
        self._get_counts = get_counts
        if not valid_scene_fps(max_fps):
            raise ValueError(f"max_fps must be in (0, {MAX_SCENE_FPS:g}], got {max_fps}")
        self._min_interval = 1.0 / max_fps
        self.server: viser.ViserServer | None = None
        self.robot: RobotView | None = None
        self.gui: TeacherPanel | None = None
        self.world_nodes: dict[str, object] = {}
        self._latest: LiveState | None = None
        self._latest_lock = threading.Lock()
        # One frame at a time, whoever draws it (re-entrant: the updater takes the
        # newest snapshot and draws it under one hold).
        self._render_lock = threading.RLock()
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._listening = False

    # ------------------------------------------------------------------ lifecycle

    @property
    def max_fps(self) -> float:
        """The most frames a second pushed to the browsers."""
        return 1.0 / self._min_interval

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
        self.gui = TeacherPanel(
            server,
            self.live,
            self._save_grid,
            self._get_counts,
            predict=self.predict if self._get_detector is not None else None,
        )
        if any(
            f is not None
            for f in (
                self._start_job,
                self._job_status,
                self._promote,
                self._get_detector,
                self._get_detector_id,
            )
        ):
            self.training = TrainingPanel(
                server,
                start_job=self._start_job,
                job_status=self._job_status,
                promote=self._promote,
                get_detector=self._get_detector,
                get_detector_id=self._get_detector_id,
            )
        self.navigation = NavigationPanels(server, self.live, self.world_nodes, self._detector)
        if self._teaching is not None:  # built beside the scene: see _start_teach
            self._teach_done.clear()
            folder = None
            if not self._teaching.views_ready():
                folder = server.gui.add_folder("Teach")
                with folder:
                    self.teach_waiting = server.gui.add_markdown(
                        "Preparing the view database: a new database captures the map and "
                        "lays out its stored views first (about 10 s, once)."
                    )
            threading.Thread(
                target=self._start_teach, args=(server, folder), name="pavlov-teach-panel",
                daemon=True,
            ).start()  # fmt: skip
        self._prediction_key = None
        self.render(self.live.snapshot())
        self.update_prediction(force=True)
        self._stopping.clear()
        self._thread = threading.Thread(target=self._run, name="pavlov-scene", daemon=True)
        self._thread.start()
        if not self._listening:  # LiveSession has no remove_listener: register once
            self.live.add_listener(self._on_state)
            self._listening = True

    def _start_teach(self, server: viser.ViserServer, folder: Any) -> None:
        """Build the Teach panel once the view database is ready, on its own thread.

        A new database lays out its stored views first (about 10 s on the built-in map,
        once per database: :func:`server.teaching.load_or_build_views`); meanwhile the rest
        of the scene and the API run, and the Teach ``folder`` that :meth:`start` made says
        what is being prepared (None when the views were ready). It is removed once the
        panel is built.
        """
        teaching = self._teaching
        try:
            teaching.views()
            if not self._stopping.is_set():
                with self._render_lock:  # not in the middle of a frame
                    self.teach = TeachPanel(server, teaching)
        except Exception:  # the rest of the scene works without it
            log.exception("the Teach panel failed to start")
            if self.teach_waiting is not None:
                self.teach_waiting.content = "The Teach panel failed to start: see the log."
                folder = None  # keep saying so
        finally:
            if folder is not None:
                folder.remove()
                self.teach_waiting = None
            self._teach_done.set()

    def wait_teach(self, timeout_s: float = 300.0) -> TeachPanel:
        """The Teach panel, once built (see :meth:`_start_teach`).

        Raises:
            RuntimeError: there is no teaching service, or the panel failed to start.
            TimeoutError: it was not built within ``timeout_s`` seconds.
        """
        if self._teaching is None:
            raise RuntimeError("this scene has no teaching service")
        if not self._teach_done.wait(timeout_s):
            raise TimeoutError(f"the Teach panel was not built within {timeout_s:g} s")
        if self.teach is None:
            raise RuntimeError("the Teach panel failed to start (see the log)")
        return self.teach

    def __enter__(self) -> SceneAdapter:
        """``with SceneAdapter(...) as scene:`` starts it and stops it on the way out."""
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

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
            if self.teach is not None:
                self.teach.sync(state)
            if self.navigation is not None:
                self.navigation.sync(state)
        self._shown = state

    def set_prediction(
        self, labels: Mapping[str, str] | None, confidences: Mapping[str, float] | None = None
    ) -> None:
        """Show the feature detector's output per direction beside the oracle's.

        Args:
            labels: direction -> feature (None hides the prediction).
            confidences: direction -> probability in [0, 1] of that feature.

        With ``get_detector`` given, the updater thread calls this itself.
        """
        if self.server is not None and self.robot is not None:
            with self._render_lock, self.server.atomic():
                self.robot.set_prediction(labels, confidences)

    # ------------------------------------------------------------------ the detector

    def predict(self, state: LiveState) -> Prediction | None:
        """The live detector's features for ``state``'s grid (None: no detector is live)."""
        model = self._detector()
        if model is None:
            return None
        return self._predict_with(model, state)

    def update_prediction(self, state: LiveState | None = None, *, force: bool = False) -> bool:
        """Run the live detector on the drawn grid and show its output (the updater thread).

        Skipped when nothing changed since the last run (same model, same step) and,
        unless ``force``, when the last run was less than ``1 / PREDICTION_HZ`` ago.
        Returns whether the shown prediction was updated.
        """
        if self._get_detector is None:
            return False
        state = state or self._shown
        if state is None:
            return False
        model = self._detector()
        model_id = self._detector_id() if model is not None else None
        key = (None if model is None else id(model), model_id, state.seed, state.step)
        if key == self._prediction_key:
            return False
        now = time.perf_counter()
        if not force and model is not None and now - self._last_prediction < 1 / PREDICTION_HZ:
            return False
        self._last_prediction = now
        self._prediction_key = key  # a model that fails is retried at the next step only
        if model is None:
            self.set_prediction(None)
        else:
            prediction = self._predict_with(model, state, model_id)
            self.set_prediction(prediction.labels, prediction.confidences)
        return True

    def _predict_with(
        self, model: nn.Module, state: LiveState, model_id: int | None = None
    ) -> Prediction:
        with self._predict_lock:  # predict_features flips the model to eval and back
            labels, confidence = predict_features(model, state.grid[None])
        return Prediction(
            labels={d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, labels[0], strict=True)},
            confidences={d: float(c) for d, c in zip(DIRECTIONS, confidence[0], strict=True)},
            model_id=model_id if model_id is not None else self._detector_id(),
        )

    def _detector(self) -> nn.Module | None:
        if self._get_detector is None:
            return None
        try:
            return self._get_detector()
        except Exception:
            log.exception("reading the live detector failed")
            return None

    def _detector_id(self) -> int | None:
        if self._get_detector_id is None:
            return None
        try:
            model_id = self._get_detector_id()
        except Exception:
            log.exception("reading the live detector's id failed")
            return None
        return None if model_id is None else int(model_id)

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
        last_poll = -math.inf
        tick = min(1.0, 1 / PREDICTION_HZ, POLL_INTERVAL_S)
        while not self._stopping.is_set():
            woke = self._wake.wait(timeout=tick)
            if self._stopping.is_set():
                return
            if woke:
                # Coalesce: wait out the rest of the frame interval, then draw the newest.
                delay = last_frame + self._min_interval - time.perf_counter()
                if delay > 0 and self._stopping.wait(delay):
                    return
                self._wake.clear()
                with self._latest_lock:
                    state, self._latest = self._latest, None
                if state is not None:
                    last_frame = time.perf_counter()
                    try:
                        # Draw the session's newest state, read under the render lock, so
                        # that a frame drawn meanwhile by another thread (render() is
                        # public) is never overwritten by an older one.
                        with self._render_lock:
                            self.render(self.live.snapshot())
                    except Exception:  # a drawing bug must not end the scene
                        log.exception("scene update failed")
            try:
                self.update_prediction()
            except Exception:  # a broken model must not end the scene
                log.exception("running the live detector failed")
            if self.training is not None and time.perf_counter() - last_poll >= POLL_INTERVAL_S:
                last_poll = time.perf_counter()
                try:
                    self.training.poll()
                except Exception:
                    log.exception("polling the training job failed")
