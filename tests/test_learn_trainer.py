"""The trainer: learning a structured synthetic set, callbacks, cancellation, early stopping,
checkpoints and reproducibility."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from core.learn.networks import SharedQuadrantDetector, WholeGridNet
from core.learn.predict import predict_features, predict_trashcan
from core.learn.synthetic import synthetic_camera_inputs, synthetic_quadrants
from core.learn.trainer import (
    EpochMetrics,
    TrainConfig,
    Trainer,
    TrainStatus,
    dataset_digest,
    model_from_checkpoint,
    read_checkpoint,
)

FeatureSet = tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]
"""(train quadrants, train labels, validation quadrants, validation labels)."""


@pytest.fixture(scope="module")
def feature_set() -> FeatureSet:
    rng = np.random.default_rng(0)
    train_quadrants, train_labels = synthetic_quadrants(200, rng)
    val_quadrants, val_labels = synthetic_quadrants(100, rng)
    return tuple(
        torch.from_numpy(a) for a in (train_quadrants, train_labels, val_quadrants, val_labels)
    )


def make_trainer(feature_set: FeatureSet, **overrides: object) -> Trainer:
    inputs, targets, val_inputs, val_targets = feature_set
    callbacks = overrides.pop("on_epoch_end", ())
    cancel = overrides.pop("cancel", None)
    config = TrainConfig(**{"epochs": 40, "hidden": 16, "patience": 0, **overrides})
    return Trainer(
        config,
        inputs,
        targets,
        val_inputs=val_inputs,
        val_targets=val_targets,
        on_epoch_end=callbacks,
        cancel=cancel,
    )


@pytest.mark.parametrize("optimizer", ["quickprop", "rprop", "adam"])
def test_detector_learns_synthetic_features(feature_set: FeatureSet, optimizer: str) -> None:
    lr = {"quickprop": 0.05, "rprop": 0.01, "adam": 0.01}[optimizer]
    result = make_trainer(feature_set, optimizer=optimizer, lr=lr).run()
    assert result.status is TrainStatus.COMPLETED
    assert result.epoch == 40 and len(result.history) == 40
    assert result.history[-1].train_total_error < result.history[0].train_total_error
    assert max(m.val_accuracy for m in result.history) >= 0.9


def test_callbacks_get_every_epoch_in_order(feature_set: FeatureSet) -> None:
    seen: list[EpochMetrics] = []
    make_trainer(feature_set, epochs=5, on_epoch_end=[seen.append]).run()
    assert [m.epoch for m in seen] == [1, 2, 3, 4, 5]
    first = seen[0]
    # 200 grids x 4 directions, random init: total error is about 800 * 0.75
    assert 300 < first.train_total_error < 1600
    assert 0.0 <= first.train_accuracy <= 1.0 and first.val_output_accuracy is None


def test_target_total_error_stops_training(feature_set: FeatureSet) -> None:
    result = make_trainer(feature_set, epochs=200, target_total_error=1.0).run()
    assert result.status is TrainStatus.TARGET_REACHED
    assert result.history[-1].train_total_error < 1.0
    assert result.epoch < 200


def test_cancel_event_stops_the_run_early(feature_set: FeatureSet) -> None:
    stop = threading.Event()

    def stop_after_three(metrics: EpochMetrics) -> None:
        if metrics.epoch == 3:
            stop.set()

    result = make_trainer(feature_set, on_epoch_end=[stop_after_three], cancel=stop).run()
    assert result.status is TrainStatus.CANCELLED
    assert result.epoch == 3


def test_cancel_callable_checked_before_the_first_epoch(feature_set: FeatureSet) -> None:
    result = make_trainer(feature_set, cancel=lambda: True).run()
    assert result.status is TrainStatus.CANCELLED
    assert result.epoch == 0 and result.history == ()


def test_early_stopping_when_validation_gets_worse(feature_set: FeatureSet) -> None:
    inputs, targets, _, _ = feature_set
    # Validation labels are the training labels shifted by one: learning makes them worse.
    config = TrainConfig(epochs=100, hidden=16, patience=4)
    trainer = Trainer(config, inputs, targets, val_inputs=inputs, val_targets=(targets + 1) % 4)
    result = trainer.run()
    assert result.status is TrainStatus.EARLY_STOPPED
    assert result.epoch == result.best_epoch + 4 < 100
    # restore_best: the model holds the best epoch's weights again
    for name, value in trainer.model.state_dict().items():
        torch.testing.assert_close(value, trainer.best_state[name])


def test_validation_split_from_fraction(feature_set: FeatureSet) -> None:
    inputs, targets, _, _ = feature_set
    trainer = Trainer(TrainConfig(epochs=2, hidden=8, val_fraction=0.25), inputs, targets)
    assert len(trainer.val_inputs) == 50 and len(trainer.inputs) == 150
    assert trainer.run().history[-1].val_accuracy is not None


def test_same_seed_same_run(feature_set: FeatureSet) -> None:
    first = make_trainer(feature_set, epochs=8, batch_size=64).run()
    second = make_trainer(feature_set, epochs=8, batch_size=64).run()
    assert first.history == second.history
    other_seed = make_trainer(feature_set, epochs=8, batch_size=64, seed=1).run()
    assert other_seed.history != first.history


@pytest.mark.parametrize("optimizer", ["quickprop", "adam"])
def test_checkpoint_round_trip_resumes_exactly(
    feature_set: FeatureSet, tmp_path: Path, optimizer: str
) -> None:
    overrides = {
        "epochs": 10,
        "batch_size": 64,
        "optimizer": optimizer,
        "lr": 0.01,
        "restore_best": False,
    }
    straight = make_trainer(feature_set, **overrides)
    straight.run()

    first_half = make_trainer(feature_set, **{**overrides, "epochs": 10})
    first_half.cancel = lambda: first_half.epoch >= 5
    assert first_half.run().status is TrainStatus.CANCELLED
    path = tmp_path / "detector.pt"
    first_half.save_checkpoint(path)

    resumed = make_trainer(feature_set, **overrides)
    resumed.load_checkpoint(path)
    assert resumed.epoch == 5 and resumed.best_epoch == first_half.best_epoch
    assert resumed.best_score == first_half.best_score
    assert resumed.dataset_digest == first_half.dataset_digest
    assert torch.equal(resumed.generator.get_state(), first_half.generator.get_state())
    for name, value in first_half.model.state_dict().items():
        assert torch.equal(resumed.model.state_dict()[name], value)

    resumed.run()
    for name, value in straight.model.state_dict().items():
        torch.testing.assert_close(resumed.model.state_dict()[name], value, rtol=0, atol=0)

    saved = read_checkpoint(path)
    assert saved["config"]["optimizer"] == optimizer and saved["epoch"] == 5
    assert TrainConfig.from_dict(saved["config"]) == first_half.config


def test_checkpoint_of_another_dataset_is_refused(feature_set: FeatureSet, tmp_path: Path) -> None:
    trainer = make_trainer(feature_set, epochs=1)
    trainer.run()
    path = tmp_path / "detector.pt"
    trainer.save_checkpoint(path)
    inputs, targets, _, _ = feature_set
    other = Trainer(trainer.config, inputs, (targets + 1) % 4)
    with pytest.raises(ValueError, match="different dataset"):
        other.load_checkpoint(path)
    other.load_checkpoint(path, check_dataset=False)
    assert other.epoch == 1


def test_model_from_checkpoint_predicts_like_the_trained_model(
    feature_set: FeatureSet, tmp_path: Path
) -> None:
    trainer = make_trainer(feature_set, epochs=10)
    trainer.run()
    path = tmp_path / "detector.pt"
    trainer.save_checkpoint(path)
    quadrants = feature_set[2][:8]
    labels, confidence = predict_features(trainer.model, quadrants.numpy())
    loaded_labels, loaded_confidence = predict_features(model_from_checkpoint(path), quadrants)
    np.testing.assert_array_equal(labels, loaded_labels)
    np.testing.assert_allclose(confidence, loaded_confidence)
    assert labels.shape == (8, 4) and labels.dtype == np.int64
    assert confidence.dtype == np.float32 and ((confidence >= 0.25) & (confidence <= 1)).all()


def test_predict_features_from_grids() -> None:
    grids = np.random.default_rng(3).normal(size=(3, 32, 32)).astype(np.float32)
    labels, confidence = predict_features(SharedQuadrantDetector(hidden=8), grids)
    assert labels.shape == (3, 4) and confidence.shape == (3, 4)
    labels, _ = predict_features(WholeGridNet(hidden=8), grids)
    assert labels.shape == (3, 4)
    with pytest.raises(ValueError, match="whole-grid"):
        predict_features(WholeGridNet(hidden=8), np.zeros((3, 4, 16, 32), np.float32))


def test_dataset_digest_identifies_the_data() -> None:
    inputs = np.arange(24, dtype=np.float32).reshape(2, 3, 4)
    targets = np.array([[0, 1, 2, 3], [3, 2, 1, 0]], dtype=np.int64)
    digest = dataset_digest(inputs, targets)
    assert len(digest) == 64
    assert dataset_digest(torch.from_numpy(inputs), torch.from_numpy(targets)) == digest
    assert dataset_digest(inputs.copy(), targets.copy()) == digest
    assert dataset_digest(inputs, targets[::-1]) != digest
    assert dataset_digest(inputs.reshape(2, 12), targets) != digest
    assert dataset_digest(inputs, targets, val_inputs=inputs, val_targets=targets) != digest


@pytest.mark.parametrize("model", ["trashcan", "single_output"])
def test_trashcan_task_trains_and_reports_per_output_accuracy(model: str) -> None:
    rng = np.random.default_rng(0)
    inputs, labels = synthetic_camera_inputs(300, rng)
    val_inputs, val_labels = synthetic_camera_inputs(100, rng)
    config = TrainConfig(model=model, hidden=16, epochs=40, patience=0, optimizer="adam", lr=0.01)
    trainer = Trainer(
        config,
        torch.from_numpy(inputs),
        torch.from_numpy(labels),
        val_inputs=torch.from_numpy(val_inputs),
        val_targets=torch.from_numpy(val_labels),
    )
    result = trainer.run()
    last = result.history[-1]
    assert last.train_total_error < 0.5 * result.history[0].train_total_error
    assert last.val_output_accuracy is not None and len(last.val_output_accuracy) == 6
    assert min(last.val_output_accuracy) >= 0.6  # well above guessing for each output
    on, probability = predict_trashcan(trainer.model, val_inputs)
    assert on.shape == (100, 6) and on.dtype == bool and probability.dtype == np.float32


@pytest.mark.parametrize(
    "fields",
    [
        {"optimizer": "sgd"},
        {"model": "convnet"},
        {"val_fraction": 1.0},
        {"optimizer": "rprop", "weight_decay": 1e-3},
    ],
)
def test_invalid_config_raises(fields: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        TrainConfig(**fields)
