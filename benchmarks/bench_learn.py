"""Speed of concept learning on the built-in map, one core.

Prints:

* ``features_train_s`` -- train the shared-quadrant detector on 872 quadrant patterns (218
  grids) with quickprop until early stopping on a validation route (patience 30 epochs);
* ``trashcan_train_s`` -- train the multi-output trash-can net on 400 images the same way;
* ``features_infer_us`` -- median time of one grid -> four directions' features
  (quadrant cut + net, ``torch.no_grad``);
* ``preprocess_us`` -- median time of :func:`core.learn.hsi.camera_to_input` on one image.

Data collection is not timed.

    python benchmarks/bench_learn.py [--json] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch  # noqa: E402
from timing import median_us  # noqa: E402

from core.experiments.datasets import collect_camera, collect_grids  # noqa: E402
from core.experiments.features import GRID_COLLECTION  # noqa: E402
from core.learn import TrainConfig, Trainer, quadrants_from_grid  # noqa: E402
from core.learn.hsi import camera_to_input  # noqa: E402
from core.world import load_world  # noqa: E402


def timed_training(config: TrainConfig, inputs, targets, val_inputs, val_targets) -> tuple:
    """Seconds to run a trainer to its stopping point, and the trainer."""
    trainer = Trainer(config, inputs, targets, val_inputs=val_inputs, val_targets=val_targets)
    start = time.perf_counter()
    trainer.run()
    return time.perf_counter() - start, trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)

    world = load_world()
    train = collect_grids(world, seed=1, n_grids=218, **GRID_COLLECTION)
    val = collect_grids(world, seed=2, n_grids=60, **GRID_COLLECTION)
    features_config = TrainConfig(model="shared_quadrant", optimizer="quickprop", lr=0.05,
                                  epochs=500, patience=30, seed=0)  # fmt: skip
    features_s, features_trainer = timed_training(
        features_config,
        quadrants_from_grid(torch.from_numpy(train.grids)),
        torch.from_numpy(train.labels),
        quadrants_from_grid(torch.from_numpy(val.grids)),
        torch.from_numpy(val.labels),
    )

    images = collect_camera(world, seed=1, n_images=400)
    images_val = collect_camera(world, seed=2, n_images=150)
    trashcan_config = TrainConfig(model="trashcan", optimizer="quickprop", lr=0.05, hidden=16,
                                  epochs=400, patience=30, seed=0)  # fmt: skip
    trashcan_s, _ = timed_training(
        trashcan_config, images.inputs, images.labels, images_val.inputs, images_val.labels
    )

    model = features_trainer.model.eval()
    grids = [torch.from_numpy(g[None]) for g in val.grids[:50]]

    def infer(grid: torch.Tensor) -> None:
        with torch.no_grad():
            model(quadrants_from_grid(grid)).argmax(dim=-1)

    infer_us = median_us(infer, grids, args.repeats)
    preprocess_us = median_us(camera_to_input, list(images.images[:50]), args.repeats)
    figures = {
        "features_train_s": round(features_s, 3),
        "features_train_epochs": features_trainer.epoch,
        "trashcan_train_s": round(trashcan_s, 3),
        "features_infer_us": round(infer_us, 1),
        "preprocess_us": round(preprocess_us, 1),
    }
    if args.json:
        print(json.dumps(figures))
    else:
        for name, value in figures.items():
            print(f"{name:24s} {value}")


if __name__ == "__main__":
    main()
