"""The two learning tasks: their losses and the paper's error and accuracy measures.

* ``features``: per-direction multi-class. Logits (B, 4, 4) [grid, direction, feature],
  targets (B, 4) int64 feature indices. Loss: cross-entropy over the 4 features of each
  (grid, direction) pattern. Accuracy: fraction of (grid, direction) patterns whose arg-max
  feature is right -- the paper's 322 / 380.
* ``trashcan``: multi-label. Logits (B, 6), targets (B, 6) float in {0, 1}. Loss: binary
  cross-entropy per output. Accuracy: fraction of images with all six outputs right
  (sigmoid > 0.5); per-output accuracies are reported too.

"Total error" is the paper's learning-curve measure (its Figure 8, "< 1 within about 60
epochs"): the sum of squared errors between the net's outputs -- softmax probabilities or
sigmoids -- and the 0/1 targets, over all outputs and all patterns.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torch.nn import functional as F


@dataclass(frozen=True)
class Evaluation:
    """Measures of a net on one set of patterns.

    loss: mean loss (nats per output); total_error: sum of squared output errors;
    accuracy: see the task; output_accuracy: per-output accuracy (trash can only).
    """

    loss: float
    total_error: float
    accuracy: float
    output_accuracy: tuple[float, ...] | None = None


class FeaturesTask:
    """Feature detection: 4-way softmax for each of 4 directions."""

    name = "features"

    @staticmethod
    def loss(logits: Tensor, targets: Tensor) -> Tensor:
        """Mean cross-entropy over (grid, direction) patterns; logits (B,4,4), targets (B,4)."""
        return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), targets.reshape(-1))

    @staticmethod
    def evaluate(logits: Tensor, targets: Tensor) -> Evaluation:
        """Loss, total error and pattern accuracy of (B,4,4) logits against (B,4) labels."""
        probabilities = logits.softmax(dim=-1)
        one_hot = F.one_hot(targets, num_classes=logits.shape[-1]).to(probabilities.dtype)
        return Evaluation(
            loss=float(FeaturesTask.loss(logits, targets)),
            total_error=float(((probabilities - one_hot) ** 2).sum()),
            accuracy=float((logits.argmax(dim=-1) == targets).float().mean()),
        )


class TrashCanTask:
    """Trash-can detection: 6 independent sigmoid outputs."""

    name = "trashcan"

    @staticmethod
    def loss(logits: Tensor, targets: Tensor) -> Tensor:
        """Mean binary cross-entropy; logits and targets (B, 6)."""
        return F.binary_cross_entropy_with_logits(logits, targets.to(logits.dtype))

    @staticmethod
    def evaluate(logits: Tensor, targets: Tensor) -> Evaluation:
        """Loss, total error, exact-match and per-output accuracy of (B,6) logits."""
        targets = targets.to(logits.dtype)
        correct = (logits > 0) == (targets > 0.5)
        return Evaluation(
            loss=float(TrashCanTask.loss(logits, targets)),
            total_error=float(((logits.sigmoid() - targets) ** 2).sum()),
            accuracy=float(correct.all(dim=1).float().mean()),
            output_accuracy=tuple(float(a) for a in correct.float().mean(dim=0)),
        )


Task = FeaturesTask | TrashCanTask

TASKS: dict[str, Task] = {"features": FeaturesTask(), "trashcan": TrashCanTask()}

MODEL_TASKS: dict[str, str] = {
    "shared_quadrant": "features",
    "whole_grid": "features",
    "trashcan": "trashcan",
    "single_output": "trashcan",
}
"""The task each model of :data:`core.learn.networks.MODELS` is trained on."""


def evaluate_batched(
    task: Task, model: torch.nn.Module, inputs: Tensor, targets: Tensor
) -> Evaluation:
    """Evaluate ``model`` on a whole set under ``torch.no_grad()`` (one forward pass)."""
    was_training = model.training
    model.eval()
    with torch.no_grad():
        evaluation = task.evaluate(model(inputs), targets)
    model.train(was_training)
    return evaluation
