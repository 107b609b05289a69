"""The teacher's control panel in viser's GUI: drive, run control, label this grid.

Every callback here runs on one of viser's worker threads, so it only *queues* a
command for the live session (:meth:`LiveSession.submit`) and never touches the
session itself; the one exception is Save, which hands a frozen copy of a
captured :class:`LiveState` to ``save_grid`` (the database, not the session).
The panel is a server-wide GUI, so every browser (a late one too) sees the same
values; :meth:`TeacherPanel.sync` keeps them in line with the session.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from core.labels import DIRECTIONS, FEATURES
from server.live import LiveSession, LiveState
from server.scene import frames
from server.schemas import MAX_SEED

log = logging.getLogger(__name__)

DRIVE_SPEED = 0.4
"""m/s of the Forward and Back buttons."""
TURN_RATE = 0.8
"""rad/s of the Turn buttons (counter-clockwise is left)."""

SaveGrid = Callable[[LiveState, dict[str, str], str], int]
"""``save_grid(state, labels by direction, labeller) -> id`` stores a grid example."""
GetCounts = Callable[[], Any]
"""Returns per direction the count of each feature (a dict, or an object with
``by_direction`` and ``labelled_grids`` like ``storage.repositories.grids.LabelCounts``)."""
PredictGrid = Callable[[LiveState], "Prediction | None"]
"""``predict(state)`` runs the live feature detector on a state's grid (None: none live)."""


@dataclass(frozen=True)
class Prediction:
    """The feature detector's output for one grid.

    Attributes:
        labels, confidences: per direction the feature and its softmax probability.
        model_id: the detector's model id, where known.
    """

    labels: dict[str, str]
    confidences: dict[str, float]
    model_id: int | None = None


class TeacherPanel:
    """Builds the GUI once; its handles are public so tests can press them."""

    def __init__(
        self,
        server: viser.ViserServer,
        live: LiveSession,
        save_grid: SaveGrid | None,
        get_counts: GetCounts | None = None,
        predict: PredictGrid | None = None,
    ) -> None:
        self._live = live
        self._save_grid = save_grid
        self._get_counts = get_counts
        self._predict = predict
        self._lock = threading.Lock()  # callbacks run concurrently on viser's pool
        self._captured: LiveState | None = None
        self._local_counts = {d: dict.fromkeys(FEATURES, 0) for d in DIRECTIONS}
        self._local_grids = 0
        self._last_synced: LiveState | None = None
        # Set while sync() assigns inputs: viser runs their callbacks on the assigning
        # thread, and those echoes must not queue commands from a stale frame.
        self._syncing = threading.local()
        state = live.snapshot()
        gui = server.gui
        self.status = gui.add_markdown(_status_text(state))
        self._build_drive(gui, state)
        self._build_labelling(gui)
        self.sync(state)

    # ------------------------------------------------------------------ layout

    def _build_drive(self, gui: viser.GuiApi, state: LiveState) -> None:
        with gui.add_folder("Drive"):
            self.forward = gui.add_button("Forward", icon=viser.Icon.ARROW_UP)
            self.turn_left = gui.add_button("Turn left", icon=viser.Icon.ARROW_BACK_UP)
            self.turn_right = gui.add_button("Turn right", icon=viser.Icon.ROTATE_CLOCKWISE)
            self.back = gui.add_button("Back", icon=viser.Icon.ARROW_DOWN)
            self.stop = gui.add_button("Stop", icon=viser.Icon.HAND_STOP, color="red")
            self.wander = gui.add_checkbox(
                "Wander", state.mode == "wander", hint="Drive itself, avoiding obstacles"
            )
        with gui.add_folder("Run"):
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.step = gui.add_button(
                "Step", icon=viser.Icon.PLAYER_TRACK_NEXT, hint="One step (while paused)"
            )
            self.rate = gui.add_slider(
                "Rate (Hz)", min=0.5, max=50.0, step=0.5, initial_value=float(state.rate_hz)
            )
            self.seed = gui.add_number("Seed", int(state.seed), min=0, max=MAX_SEED, step=1)
            self.reset = gui.add_button("Reset", icon=viser.Icon.REFRESH)

        for button, v, w in (
            (self.forward, DRIVE_SPEED, 0.0),
            (self.back, -DRIVE_SPEED, 0.0),
            (self.turn_left, 0.0, TURN_RATE),
            (self.turn_right, 0.0, -TURN_RATE),
            (self.stop, 0.0, 0.0),
        ):
            button.on_click(lambda _, v=v, w=w: self._live.submit(lambda s: s.set_velocity(v, w)))
        self.wander.on_update(lambda _: self._submit_mode())
        self.pause.on_click(lambda _: self._live.submit(lambda s: s.set_paused(not s.paused)))
        self.step.on_click(lambda _: self._live.submit(lambda s: s.step_once()))
        self.rate.on_update(lambda _: self._submit_rate())
        self.reset.on_click(lambda _: self._submit_reset())

    def _build_labelling(self, gui: viser.GuiApi) -> None:
        with gui.add_folder("Label this grid"):
            self.capture = gui.add_button(
                "Capture", icon=viser.Icon.CAMERA, hint="Freeze the current grid to label it"
            )
            self.captured_text = gui.add_markdown("*No grid captured yet.*")
            self.captured_image = gui.add_image(
                frames.grid_picture(np.zeros((32, 32), dtype=np.float32)),
                label="Captured grid (robot faces up)",
                format="png",
                visible=False,
            )
            self.dropdowns = {
                direction: gui.add_dropdown(
                    direction.capitalize(),
                    FEATURES,
                    initial_value="undefined",
                    hint="Pre-filled with the oracle's feature; correct it if it is wrong",
                )
                for direction in DIRECTIONS
            }
            self.save = gui.add_button(
                "Save", icon=viser.Icon.DEVICE_FLOPPY, color="green", disabled=True
            )
            self.saved = gui.add_markdown("")
            self.counts = gui.add_markdown(self._counts_text())
        self.capture.on_click(lambda _: self.capture_grid())
        self.save.on_click(lambda _: self.save_labels())

    # ------------------------------------------------------------------ callbacks

    def _from_sync(self) -> bool:
        """Whether the current callback echoes :meth:`sync` setting an input (no command)."""
        return bool(getattr(self._syncing, "active", False))

    def _submit_mode(self) -> None:
        if self._from_sync():
            return
        mode = "wander" if self.wander.value else "manual"
        # Only switch when it differs, so syncing the checkbox to the session is a no-op.
        self._live.submit(lambda s: s.set_mode(mode) if s.mode != mode else None)

    def _submit_rate(self) -> None:
        if self._from_sync():
            return
        rate = float(self.rate.value)
        self._live.submit(lambda s: s.set_rate(rate) if s.rate_hz != rate else None)

    def _submit_reset(self) -> None:
        seed = int(self.seed.value)
        # The field's bounds are the browser's to keep; a seed beyond them is refused here,
        # since each saved grid stores the seed in a 32-bit column.
        if not 0 <= seed <= MAX_SEED:
            self.seed.value = int(self._live.seed)
            return
        self._live.submit(lambda s: s.reset(seed))

    def capture_grid(self) -> LiveState:
        """Freeze the latest state as the grid to label and pre-fill the dropdowns.

        With a live feature detector they show its prediction for the captured grid
        (so the teacher only corrects it); without one, the oracle's features.
        """
        state = self._live.snapshot()  # an immutable copy: reading it mutates nothing
        with self._lock:
            self._captured = state
        oracle = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, state.oracle, strict=True)}
        prediction = None
        if self._predict is not None:
            try:
                prediction = self._predict(state)
            except Exception:  # fall back to the oracle
                log.exception("the detector failed on the captured grid")
        if prediction is None:
            source = "Dropdowns show the oracle's features."
            hint = "Pre-filled with the oracle's feature"
            prefill = oracle
        else:
            model = "" if prediction.model_id is None else f" (model #{prediction.model_id})"
            source = f"Dropdowns are pre-filled by the detector{model}: correct any that are wrong."
            hint = f"Pre-filled by the detector{model}"
            prefill = {d: prediction.labels.get(d, "undefined") for d in DIRECTIONS}
        for direction in DIRECTIONS:
            dropdown = self.dropdowns[direction]
            dropdown.value = prefill[direction]
            detail = ""
            if prediction is not None:
                confidence = prediction.confidences.get(direction)
                detail = "" if confidence is None else f" ({confidence:.0%} sure)"
                detail += f"; the oracle says {oracle[direction]}"
            dropdown.hint = f"{hint}{detail}; correct it if it is wrong"
        self.captured_image.image = frames.grid_picture(state.grid)
        self.captured_image.visible = True
        x, y, theta = (float(v) for v in state.true_pose)
        text = (
            f"**Captured** step {state.step} at ({x:.2f}, {y:.2f}) m, "
            f"{np.degrees(theta):.0f}°. {source}"
        )
        if prediction is not None:
            differ = [d for d in DIRECTIONS if prefill[d] != oracle[d]]
            if differ:
                text += (
                    " The oracle differs at "
                    + ", ".join(f"{d} ({oracle[d]})" for d in differ)
                    + "."
                )
        self.captured_text.content = text
        self.saved.content = ""
        self.save.disabled = False
        return state

    def save_labels(self) -> int | None:
        """Store the captured grid with the dropdowns' labels; returns its id."""
        with self._lock:
            state, self._captured = self._captured, None
        if state is None:
            self.saved.content = "*Capture a grid first.*"
            return None
        labels = {direction: str(self.dropdowns[direction].value) for direction in DIRECTIONS}
        if self._save_grid is None:
            self.saved.content = "*Saving is not available (no database).*"
            return None
        self.save.disabled = True
        try:
            grid_id = int(self._save_grid(state, labels, "human"))
        except Exception as exc:  # show the teacher what went wrong; keep the capture
            log.exception("saving a labelled grid failed")
            with self._lock:
                self._captured = self._captured or state
            self.save.disabled = False
            self.saved.content = f"**Not saved:** {exc}"
            return None
        with self._lock:
            self._local_grids += 1
            for direction, feature in labels.items():
                self._local_counts[direction][feature] += 1
        self.saved.content = f"**Saved grid #{grid_id}** ({', '.join(labels.values())})."
        self.captured_text.content = "*Saved. Capture another grid to label it.*"
        self.counts.content = self._counts_text()
        return grid_id

    # ------------------------------------------------------------------ sync

    def sync(self, state: LiveState) -> None:
        """Make the panel show ``state`` (the updater thread calls this per frame).

        The rate and seed inputs are only set when the session's value changed since
        the last frame, so a teacher dragging the slider is not fought by a frame still
        in flight; the Wander checkbox follows the session's mode whenever they differ.
        Assigning an input here never queues a command (its callback sees the echo).
        """
        previous = self._last_synced
        self._last_synced = state
        self.status.content = _status_text(state)
        self._syncing.active = True
        try:
            self._sync_inputs(previous, state)
        finally:
            self._syncing.active = False

    def _sync_inputs(self, previous: LiveState | None, state: LiveState) -> None:
        # The checkbox follows the session's mode whenever they differ (a click that
        # the session undid before any frame showed it, e.g. driving by hand, too).
        wander = state.mode == "wander"
        if self.wander.value != wander:
            self.wander.value = wander
        if previous is None or previous.paused != state.paused:
            self.pause.label = "Resume" if state.paused else "Pause"
            self.pause.icon = viser.Icon.PLAYER_PLAY if state.paused else viser.Icon.PLAYER_PAUSE
        if previous is None or previous.rate_hz != state.rate_hz:
            self.rate.value = float(state.rate_hz)
        if previous is None or previous.seed != state.seed:
            self.seed.value = int(state.seed)

    def _counts_text(self) -> str:
        by_direction, total = self._counts()
        header = "| | " + " | ".join(d.capitalize() for d in DIRECTIONS) + " |"
        rule = "|---|" + "---:|" * len(DIRECTIONS)
        rows = [
            f"| {feature} | "
            + " | ".join(str(by_direction.get(d, {}).get(feature, 0)) for d in DIRECTIONS)
            + " |"
            for feature in FEATURES
        ]
        return "\n".join([f"**Labelled grids: {total}**", "", header, rule, *rows])

    def _counts(self) -> tuple[Mapping[str, Mapping[str, int]], int]:
        if self._get_counts is not None:
            try:
                counts = self._get_counts()
                by_direction = getattr(counts, "by_direction", counts)
                total = getattr(counts, "labelled_grids", None)
                if total is None:
                    total = max((sum(c.values()) for c in by_direction.values()), default=0)
                return by_direction, int(total)
            except Exception:  # the panel still works without the database's counts
                log.exception("reading label counts failed; counting this session's saves")
        with self._lock:
            return {d: dict(c) for d, c in self._local_counts.items()}, self._local_grids


def _status_text(state: LiveState) -> str:
    run = "paused" if state.paused else f"{state.achieved_hz:.0f} / {state.rate_hz:g} Hz"
    return f"**Step {state.step}** · {state.mode} · {run} · seed {state.seed}"
