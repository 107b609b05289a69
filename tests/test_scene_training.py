"""The scene's detector overlay, prediction pre-fill and Training folder, without a browser.

The app's collaborators (the live detector, the job queue, promotion) are stood in for
by small fakes here; the detector is a real, untrained SharedQuadrantDetector. Buttons
are pressed as in tests/test_scene.py: assigning ``value`` runs a handle's callbacks.
The live session is not started, so queued commands run at once.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import torch

from core.labels import DIRECTIONS, FEATURES
from core.learn.networks import SharedQuadrantDetector
from core.learn.predict import predict_features
from core.world import load_world
from server.live import LiveSession
from server.scene import SceneAdapter
from server.scene.robot import DISAGREE_MARK
from tests.scene_tools import press


class Collaborators:
    """The app's side: a live detector, a job queue with scripted statuses, promotion."""

    def __init__(self) -> None:
        self.model: torch.nn.Module | None = SharedQuadrantDetector(
            hidden=4, generator=torch.Generator().manual_seed(0)
        )
        self.model_id: int | None = 7
        self.started: list[tuple[str, dict[str, Any]]] = []
        self.start_error: Exception | None = None
        self.statuses: dict[int, dict[str, Any]] = {}
        self.status_calls: list[int] = []
        self.promoted: list[int] = []

    def get_detector(self) -> torch.nn.Module | None:
        return self.model

    def get_detector_id(self) -> int | None:
        return self.model_id if self.model is not None else None

    def start_job(self, kind: str, config: dict[str, Any]) -> int:
        if self.start_error is not None:
            raise self.start_error
        self.started.append((kind, dict(config)))
        job_id = 40 + len(self.started)
        self.statuses[job_id] = {"status": "queued", "epochs": [], "error": None, "model_id": None}
        return job_id

    def job_status(self, job_id: int) -> dict[str, Any]:
        self.status_calls.append(job_id)
        if job_id not in self.statuses:
            raise LookupError(f"no job {job_id}")
        return self.statuses[job_id]

    def promote(self, model_id: int) -> None:
        self.promoted.append(model_id)
        self.model_id = model_id


@pytest.fixture(scope="module")
def world():
    return load_world()


@pytest.fixture
def live(world) -> LiveSession:
    return LiveSession(world, seed=3)


@pytest.fixture
def app() -> Collaborators:
    return Collaborators()


@pytest.fixture
def scene(live: LiveSession, app: Collaborators) -> Iterator[SceneAdapter]:
    with SceneAdapter(
        live,
        port=0,
        get_detector=app.get_detector,
        get_detector_id=app.get_detector_id,
        start_job=app.start_job,
        job_status=app.job_status,
        promote=app.promote,
    ) as adapter:
        yield adapter


def _wait_until(predicate, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for the scene")
        time.sleep(0.01)


def _drive(live: LiveSession, steps: int = 6) -> None:
    live.submit(lambda s: s.set_velocity(0.4, 0.2))
    for _ in range(steps):
        live.step_once()


def _expected(model: torch.nn.Module, grid: np.ndarray) -> tuple[dict[str, str], np.ndarray]:
    labels, confidence = predict_features(model, grid[None])
    return {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, labels[0], strict=True)}, confidence[0]


# ---------------------------------------------------------------- the overlay


def test_the_live_detector_is_drawn_beside_the_oracle(
    scene: SceneAdapter, live: LiveSession, app: Collaborators, monkeypatch
) -> None:
    shown: list[tuple[int, dict[str, str] | None, dict[str, float] | None]] = []
    original = scene.set_prediction

    def spy(labels, confidences=None):
        step = scene._prediction_key[3]  # the step whose grid the detector saw
        original(labels, confidences)
        shown.append((step, labels and dict(labels), confidences and dict(confidences)))

    monkeypatch.setattr(scene, "set_prediction", spy)
    _drive(live)
    state = live.snapshot()
    # The listener wakes the updater, which draws the state and then runs the detector.
    _wait_until(lambda: any(step == state.step for step, _, _ in shown))
    _, labels, confidences = next(entry for entry in shown if entry[0] == state.step)
    expected, confidence = _expected(app.model, state.grid)
    assert labels == expected
    np.testing.assert_allclose([confidences[d] for d in DIRECTIONS], confidence, rtol=1e-6)

    oracle = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, state.oracle, strict=True)}
    for k, direction in enumerate(DIRECTIONS):
        text = scene.robot.direction_labels[direction].text
        assert text.startswith(f"{direction}: {oracle[direction]}")
        assert text.endswith(f"net: {expected[direction]} {confidence[k]:.0%}")
        agrees = expected[direction] == oracle[direction]
        assert (DISAGREE_MARK in text) is (not agrees)
        dot = scene.robot.agreement[direction]
        assert dot.visible
        assert tuple(dot.color) == ((39, 174, 96) if agrees else (231, 76, 60))
    assert set(scene.robot.disagreements()) == {d for d in DIRECTIONS if expected[d] != oracle[d]}

    # The same step is not predicted twice.
    count = len(shown)
    assert not scene.update_prediction(force=True)
    assert len(shown) == count


def test_a_disagreeing_detector_is_marked(scene: SceneAdapter, live: LiveSession) -> None:
    state = live.snapshot()
    wrong = {
        d: next(f for f in FEATURES if f != FEATURES[int(k)])
        for d, k in zip(DIRECTIONS, state.oracle, strict=True)
    }
    with scene._render_lock:  # hold the updater off while the manual prediction is read
        scene.robot.set_prediction(wrong, dict.fromkeys(DIRECTIONS, 0.5))
        assert scene.robot.disagreements() == DIRECTIONS
        assert all(DISAGREE_MARK in label.text for label in scene.robot.direction_labels.values())


def test_no_detector_no_prediction(scene: SceneAdapter, live: LiveSession, app) -> None:
    _wait_until(lambda: "net:" in scene.robot.direction_labels["front"].text)
    app.model = None
    _wait_until(lambda: "net" not in scene.robot.direction_labels["front"].text)
    assert not any(dot.visible for dot in scene.robot.agreement.values())
    _wait_until(lambda: "none" in scene.training.current_model.content)


def test_a_plain_adapter_has_no_training_folder(live: LiveSession) -> None:
    with SceneAdapter(live, port=0) as adapter:
        assert adapter.training is None
        assert not adapter.update_prediction(force=True)
        assert "net" not in adapter.robot.direction_labels["front"].text


# ---------------------------------------------------------------- labelling


def test_capture_prefills_the_detectors_prediction(
    scene: SceneAdapter, live: LiveSession, app: Collaborators
) -> None:
    _drive(live)
    press(scene.gui.capture)
    captured = scene.gui._captured
    assert captured is not None
    expected, _ = _expected(app.model, captured.grid)
    assert {d: scene.gui.dropdowns[d].value for d in DIRECTIONS} == expected
    assert "pre-filled by the detector (model #7)" in scene.gui.captured_text.content
    assert "Pre-filled by the detector (model #7)" in scene.gui.dropdowns["front"].hint


def test_capture_without_a_live_detector_prefills_the_oracle(
    scene: SceneAdapter, live: LiveSession, app: Collaborators
) -> None:
    app.model = None
    _drive(live)
    press(scene.gui.capture)
    captured = scene.gui._captured
    oracle = {d: FEATURES[int(k)] for d, k in zip(DIRECTIONS, captured.oracle, strict=True)}
    assert {d: scene.gui.dropdowns[d].value for d in DIRECTIONS} == oracle
    assert "oracle" in scene.gui.captured_text.content


# ---------------------------------------------------------------- training


def test_start_training_queues_a_job_and_draws_its_curve(
    scene: SceneAdapter, app: Collaborators
) -> None:
    panel = scene.training
    assert panel is not None
    panel.kind.value = "trashcan"
    panel.epochs.value = 25
    panel.optimizer.value = "adam"
    press(panel.start)
    assert app.started == [("trashcan", {"epochs": 25, "optimizer": "adam"})]
    assert panel.job_id == 41
    assert "Job #41 queued" in panel.job_text.content

    app.statuses[41] = {
        "status": "running",
        "epochs": [
            {"epoch": 1, "train_total_error": 12.5, "val_accuracy": None},
            {"epoch": 2, "train_total_error": 7.25, "val_accuracy": 0.6},
        ],
        "error": None,
        "model_id": None,
    }
    # The updater thread polls about once a second while the job runs.
    _wait_until(lambda: len(panel.curve.data[0]) == 2)
    x, err, acc = panel.curve.data
    np.testing.assert_array_equal(x, [1.0, 2.0])
    np.testing.assert_array_equal(err, [12.5, 7.25])
    assert np.isnan(acc[0]) and acc[1] == pytest.approx(0.6)
    assert "running" in panel.job_text.content and not panel.promote.visible

    app.statuses[41] = {**app.statuses[41], "status": "completed", "model_id": 9}
    _wait_until(lambda: "Model #9 ready" in panel.job_text.content)
    assert "POST /api/models/9/promote" in panel.job_text.content
    assert panel.promote.visible
    calls = len(app.status_calls)
    time.sleep(1.3)  # a finished job is not polled again
    assert len(app.status_calls) == calls

    press(panel.promote)
    assert app.promoted == [9]
    assert "Model #9 is now the live model" in panel.job_text.content
    _wait_until(lambda: "#9" in panel.current_model.content)


def test_a_failed_job_shows_its_error(scene: SceneAdapter, app: Collaborators) -> None:
    press(scene.training.start)
    job_id = scene.training.job_id
    app.statuses[job_id] = {"status": "failed", "epochs": [], "error": "boom", "model_id": None}
    _wait_until(lambda: f"Job #{job_id} failed" in scene.training.job_text.content)
    assert "boom" in scene.training.job_text.content
    assert not scene.training.promote.visible


@pytest.mark.parametrize(
    "error", [ValueError("no labelled grids yet: label some first"), LookupError("no such map")]
)
def test_start_training_errors_are_shown(
    scene: SceneAdapter, app: Collaborators, error: Exception
) -> None:
    app.start_error = error
    press(scene.training.start)
    assert str(error) in scene.training.job_text.content
    assert scene.training.job_id is None and app.started == []


def test_the_current_model_line(scene: SceneAdapter, app: Collaborators) -> None:
    assert "#7" in scene.training.current_model.content
    app.model_id = 12
    _wait_until(lambda: "#12" in scene.training.current_model.content)
