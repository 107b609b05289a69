"""core.learn: the concept-learning nets, Quickprop, the trainer and trash-can preprocessing.

Modules: :mod:`~core.learn.networks` (the nets), :mod:`~core.learn.quickprop` (the
optimizer), :mod:`~core.learn.tasks` (losses and measures), :mod:`~core.learn.trainer` (the
training loop and checkpoints), :mod:`~core.learn.predict` (running trained nets),
:mod:`~core.learn.hsi` (camera image -> 400 inputs, trash-can labels) and
:mod:`~core.learn.synthetic` (cartoon data sets for tests and demos).
"""

from core.learn.networks import (
    SharedQuadrantDetector,
    SingleOutputNets,
    TrashCanNet,
    WholeGridNet,
    build_model,
    grid_to_input,
    quadrants_from_grid,
)
from core.learn.predict import predict_features, predict_trashcan
from core.learn.quickprop import Quickprop
from core.learn.trainer import (
    EpochMetrics,
    TrainConfig,
    Trainer,
    TrainResult,
    TrainStatus,
    dataset_digest,
    model_from_checkpoint,
    read_checkpoint,
)

__all__ = [
    "EpochMetrics",
    "Quickprop",
    "SharedQuadrantDetector",
    "SingleOutputNets",
    "TrainConfig",
    "TrainResult",
    "TrainStatus",
    "Trainer",
    "TrashCanNet",
    "WholeGridNet",
    "build_model",
    "dataset_digest",
    "grid_to_input",
    "model_from_checkpoint",
    "predict_features",
    "predict_trashcan",
    "quadrants_from_grid",
    "read_checkpoint",
]
