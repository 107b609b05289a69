"""The concept-learning experiments: datasets from the simulator, quick runs, a training bound."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from core.experiments import features, trashcan
from core.experiments.datasets import collect_camera, collect_grids
from core.learn import TrainConfig, Trainer, predict_features, quadrants_from_grid
from core.world import load_world


@pytest.fixture(scope="module")
def world():
    return load_world(None)


def test_grid_dataset_shapes_and_determinism(world) -> None:
    first = collect_grids(world, seed=5, n_grids=7, every=5, warmup=10)
    again = collect_grids(world, seed=5, n_grids=7, every=5, warmup=10)
    other = collect_grids(world, seed=6, n_grids=7, every=5, warmup=10)
    assert first.grids.shape == (7, 32, 32) and first.grids.dtype == np.float32
    assert first.labels.shape == (7, 4) and first.labels.dtype == np.int64
    assert first.poses.shape == (7, 3)
    assert first.labels.min() >= 0 and first.labels.max() <= 3
    np.testing.assert_array_equal(first.grids, again.grids)
    np.testing.assert_array_equal(first.labels, again.labels)
    assert not np.array_equal(first.grids, other.grids)


def test_camera_dataset_shapes_and_determinism(world) -> None:
    first = collect_camera(world, seed=3, n_images=12)
    again = collect_camera(world, seed=3, n_images=12)
    assert first.images.shape == (12, 100, 100, 3) and first.images.dtype == np.uint8
    assert first.inputs.shape == (12, 400) and first.inputs.dtype == np.float32
    assert first.labels.shape == (12, 6) and first.labels.dtype == np.float32
    assert set(np.unique(first.inputs)) <= {0.0, 1.0}
    assert set(np.unique(first.labels)) <= {0.0, 1.0}
    np.testing.assert_array_equal(first.images, again.images)
    np.testing.assert_array_equal(first.labels, again.labels)
    room = world.room("Lab").polygon
    xs, ys = zip(*room, strict=True)
    assert np.all((first.poses[:, 0] > min(xs)) & (first.poses[:, 0] < max(xs)))
    assert np.all((first.poses[:, 1] > min(ys)) & (first.poses[:, 1] < max(ys)))


def test_camera_yellow_pixels_follow_visibility(world) -> None:
    images = collect_camera(world, seed=11, n_images=60)
    visible = images.labels.sum(axis=1) > 0
    assert 0.2 < visible.mean() < 0.8
    assert images.inputs[visible].sum(axis=1).mean() > 5 * (
        images.inputs[~visible].sum(axis=1).mean() + 0.1
    )


def test_short_training_reaches_accuracy_bound(world) -> None:
    torch.set_num_threads(1)
    train = collect_grids(world, seed=21, n_grids=60, **features.GRID_COLLECTION)
    test = collect_grids(world, seed=22, n_grids=30, **features.GRID_COLLECTION)
    config = TrainConfig(model="shared_quadrant", optimizer="quickprop", lr=0.05,
                         epochs=60, patience=0, seed=0)  # fmt: skip
    trainer = Trainer(config, quadrants_from_grid(torch.from_numpy(train.grids)), train.labels)
    trainer.run()
    predicted, _ = predict_features(trainer.model, test.grids)
    accuracy = float((predicted == test.labels).mean())
    majority = np.bincount(test.labels.ravel()).max() / test.labels.size
    assert accuracy >= 0.75
    assert accuracy > majority


def test_features_quick_run_writes_results(tmp_path) -> None:
    assert features.main(["--quick", "--seed", "1", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    for key in ("test_accuracy", "confusion", "confusion_counts", "learning_curve",
                "epoch_below_1", "ablation", "optimizers", "recommended_optimizer"):  # fmt: skip
        assert key in results
    assert 0.0 <= results["test_accuracy"] <= 1.0
    counts = np.array(results["confusion_counts"])
    assert counts.sum() == results["n_test_patterns"]
    for column in range(4):
        values = [row[column] for row in results["confusion"]]
        if counts[:, column].sum():
            assert sum(values) == pytest.approx(1.0)
        else:
            assert all(v is None for v in values)
    ablation = results["ablation"]
    for model in ("shared_quadrant", "whole_grid"):
        assert set(ablation[model]) == {str(s) for s in ablation["sizes"]}
    for name in ("report.md", "learning_curve.png", "confusion.png", "ablation.png",
                 "examples.png", "detector.pt"):  # fmt: skip
        assert (tmp_path / name).stat().st_size > 0


def test_trashcan_quick_run_writes_results(tmp_path) -> None:
    assert trashcan.main(["--quick", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    for key in ("multi_output_test_accuracy", "single_output_test_accuracy",
                "multi_output_output_accuracy", "single_output_output_accuracy",
                "multi_output_epochs_to_converge", "single_output_epochs_to_converge"):  # fmt: skip
        assert key in results
    assert 0.0 <= results["multi_output_test_accuracy"] <= 1.0
    assert len(results["multi_output_output_accuracy"]) == 6
    for name in ("report.md", "learning_curves.png", "samples.png"):
        assert (tmp_path / name).stat().st_size > 0
