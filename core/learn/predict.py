"""Running trained nets: labels and confidences for the navigator and the recycler."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from core.learn.networks import quadrants_from_grid


def _as_tensor(values: np.ndarray | Tensor) -> Tensor:
    if isinstance(values, Tensor):
        return values.to(torch.float32)
    return torch.from_numpy(np.ascontiguousarray(values, dtype=np.float32))


def predict_features(
    model: nn.Module, grids_or_quadrants: np.ndarray | Tensor
) -> tuple[np.ndarray, np.ndarray]:
    """The feature each direction shows, by arg-max of the net's softmax (as in the paper).

    Args:
        model: a feature net (``input_kind`` ``"quadrants"`` or ``"grid"``).
        grids_or_quadrants: (B, 32, 32) occupancy log-odds grids, or -- for quadrant nets
            only -- (B, 4, 16, 32) quadrants from :func:`quadrants_from_grid`.

    Returns:
        labels: (B, 4) int64 feature indices (:data:`core.labels.FEATURES`) per direction
        (:data:`core.labels.DIRECTIONS`); confidence: (B, 4) float32 softmax probability of
        the chosen feature.
    """
    inputs = _as_tensor(grids_or_quadrants)
    kind = getattr(model, "input_kind", "quadrants")
    if inputs.ndim == 3 and kind == "quadrants":
        inputs = quadrants_from_grid(inputs)
    elif inputs.ndim == 4 and kind == "grid":
        raise ValueError("a whole-grid net needs (B, 32, 32) grids, not quadrants")
    was_training = model.training
    model.eval()
    with torch.no_grad():
        probabilities = model(inputs).softmax(dim=-1)
    model.train(was_training)
    confidence, labels = probabilities.max(dim=-1)
    return labels.numpy().astype(np.int64), confidence.numpy().astype(np.float32)


def predict_trashcan(
    model: nn.Module, pixels: np.ndarray | Tensor
) -> tuple[np.ndarray, np.ndarray]:
    """Trash-can outputs of a net.

    Args:
        model: :class:`~core.learn.networks.TrashCanNet` or ``SingleOutputNets``.
        pixels: (B, 400) float32 in {0, 1}, from :func:`core.learn.hsi.camera_to_input`.

    Returns:
        on: (B, 6) bool, sigmoid > 0.5; probability: (B, 6) float32 sigmoid outputs, order
        :data:`~core.learn.networks.TRASHCAN_OUTPUTS`.
    """
    inputs = _as_tensor(pixels)
    was_training = model.training
    model.eval()
    with torch.no_grad():
        probability = model(inputs).sigmoid()
    model.train(was_training)
    return (probability > 0.5).numpy(), probability.numpy().astype(np.float32)
