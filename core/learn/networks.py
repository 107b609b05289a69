"""The small networks of the concept-learning paper and their ablation baselines.

Feature detectors (navigation, section 4.1 of the paper):

* :class:`SharedQuadrantDetector` -- one MLP ``512 -> hidden -> 4`` applied to each of the
  four quadrants of the local occupancy grid; the same weights serve all four directions
  (spatial decomposition, section 3.1).
* :class:`WholeGridNet` -- the baseline without decomposition: ``1024 -> hidden -> 16``.

Trash-can detectors (recycling, section 4.2):

* :class:`TrashCanNet` -- one multi-output net ``400 -> hidden -> 6`` (multi-class
  learning, section 3.2).
* :class:`SingleOutputNets` -- its baseline: six independent ``400 -> hidden -> 1`` nets.

All nets return *logits*; softmax (features) or sigmoid (trash can) is applied by the loss
and by the prediction helpers. Feature nets take occupancy grids in log-odds and normalise
them with :func:`grid_to_input` inside ``forward``. Initialisation draws only from an
explicitly passed :class:`torch.Generator`, so two nets built from equal generators are equal.

Grid frame: that of :mod:`core.perception.grid` (row 0 the front edge, column 0 the left
edge, the robot at the centre); :func:`quadrants_from_grid` cuts it exactly as
:func:`core.perception.quadrants` does.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from core.labels import DIRECTIONS, FEATURES
from core.perception.quadrants import QUADRANT_CELLS

GRID_CELLS: int = 32
"""Cells along each side of the local occupancy grid (1024 cells)."""

QUADRANT_SHAPE: tuple[int, int] = (GRID_CELLS // 2, GRID_CELLS)
"""(depth, width) of one quadrant: 16 rows outward from the robot x 32 across = 512 inputs."""

TRASHCAN_INPUTS: int = 400
"""Thresholded camera pixels kept (20 x 20) -- see :func:`core.learn.hsi.camera_to_input`."""

TRASHCAN_OUTPUTS: tuple[str, ...] = ("left", "front", "right", "far", "near", "very_near")
"""The six boolean trash-can outputs, in index order."""

N_FEATURES: int = len(FEATURES)
N_DIRECTIONS: int = len(DIRECTIONS)


def grid_to_input(occupancy_logodds: Tensor) -> Tensor:
    """Map occupancy log-odds to ``[-1, 1]``: ``tanh(logodds / 2) = 2 p - 1``.

    Args:
        occupancy_logodds: any shape, float, natural-log odds of occupancy (0 = unknown).

    Returns:
        Same shape: -1 certainly free, 0 unknown, +1 certainly occupied. Saturating, so the
        large log-odds of many consistent sonar hits do not dominate the first layer.
    """
    return torch.tanh(occupancy_logodds * 0.5)


def quadrants_from_grid(grids: Tensor) -> Tensor:
    """Split grids into the four overlapping half-grids, each rotated to face forward.

    The same cut as :func:`core.perception.quadrants` (one gather with its index
    table), done in torch so that it runs inside the network.

    Args:
        grids: (B, 32, 32) float, in the grid frame of :mod:`core.perception.grid`.

    Returns:
        (B, 4, 16, 32) float, same dtype, direction order of :data:`core.labels.DIRECTIONS`.
    """
    flat = grids.reshape(grids.shape[0], GRID_CELLS * GRID_CELLS)
    index = torch.as_tensor(QUADRANT_CELLS, device=grids.device)
    return flat[:, index]


def init_linear(layer: nn.Linear, generator: torch.Generator | None) -> None:
    """PyTorch's default ``nn.Linear`` initialisation, drawn from ``generator``."""
    nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5), generator=generator)
    bound = 1.0 / math.sqrt(layer.in_features)
    nn.init.uniform_(layer.bias, -bound, bound, generator=generator)


class _MLP(nn.Module):
    """``in -> hidden (tanh) -> out`` logits: the one-hidden-layer net of the paper."""

    def __init__(
        self, n_in: int, hidden: int, n_out: int, generator: torch.Generator | None
    ) -> None:
        super().__init__()
        self.hidden_layer = nn.Linear(n_in, hidden)
        self.output_layer = nn.Linear(hidden, n_out)
        init_linear(self.hidden_layer, generator)
        init_linear(self.output_layer, generator)

    def forward(self, x: Tensor) -> Tensor:
        """(N, n_in) -> (N, n_out) logits."""
        return self.output_layer(torch.tanh(self.hidden_layer(x)))


class SharedQuadrantDetector(nn.Module):
    """One feature detector, shared by the four virtual sensors (front, left, back, right).

    Each (16, 32) quadrant becomes one pattern of 512 inputs; the four quadrants of a batch
    are folded into the batch axis, so exactly one set of weights is learned and every grid
    gives four training patterns.
    """

    input_kind: str = "quadrants"

    def __init__(self, hidden: int = 32, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.hidden = hidden
        self.mlp = _MLP(QUADRANT_SHAPE[0] * QUADRANT_SHAPE[1], hidden, N_FEATURES, generator)

    def forward(self, quadrants: Tensor) -> Tensor:
        """Logits for every feature in every direction.

        Args:
            quadrants: (B, 4, 16, 32) float32 occupancy log-odds, from
                :func:`quadrants_from_grid` (direction order front, left, back, right).

        Returns:
            (B, 4, 4) logits indexed [batch, direction, feature] (feature order
            :data:`core.labels.FEATURES`).
        """
        batch, n_dir = quadrants.shape[:2]
        flat = grid_to_input(quadrants).reshape(batch * n_dir, -1)
        return self.mlp(flat).reshape(batch, n_dir, N_FEATURES)


class WholeGridNet(nn.Module):
    """Ablation baseline: one net sees the whole 32 x 32 grid and outputs all 16 logits."""

    input_kind: str = "grid"

    def __init__(self, hidden: int = 32, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.hidden = hidden
        self.mlp = _MLP(GRID_CELLS * GRID_CELLS, hidden, N_DIRECTIONS * N_FEATURES, generator)

    def forward(self, grids: Tensor) -> Tensor:
        """(B, 32, 32) float32 log-odds grids -> (B, 4, 4) logits [batch, direction, feature]."""
        flat = grid_to_input(grids).reshape(grids.shape[0], -1)
        return self.mlp(flat).reshape(-1, N_DIRECTIONS, N_FEATURES)


class TrashCanNet(nn.Module):
    """Multi-output trash-can detector: 400 binary pixels -> 6 independent sigmoid logits."""

    input_kind: str = "camera"

    def __init__(self, hidden: int = 16, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.hidden = hidden
        self.mlp = _MLP(TRASHCAN_INPUTS, hidden, len(TRASHCAN_OUTPUTS), generator)

    def forward(self, pixels: Tensor) -> Tensor:
        """(B, 400) float32 in {0, 1} (1 = yellow) -> (B, 6) logits, order TRASHCAN_OUTPUTS."""
        return self.mlp(pixels)


class SingleOutputNets(nn.Module):
    """Baseline for :class:`TrashCanNet`: six separate ``400 -> hidden -> 1`` nets.

    Same signature as :class:`TrashCanNet`; no hidden unit is shared between outputs.
    """

    input_kind: str = "camera"

    def __init__(self, hidden: int = 16, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.hidden = hidden
        self.nets = nn.ModuleList(
            _MLP(TRASHCAN_INPUTS, hidden, 1, generator) for _ in TRASHCAN_OUTPUTS
        )

    def forward(self, pixels: Tensor) -> Tensor:
        """(B, 400) float32 in {0, 1} -> (B, 6) logits, order TRASHCAN_OUTPUTS."""
        return torch.cat([net(pixels) for net in self.nets], dim=1)


MODELS: dict[str, type[nn.Module]] = {
    "shared_quadrant": SharedQuadrantDetector,
    "whole_grid": WholeGridNet,
    "trashcan": TrashCanNet,
    "single_output": SingleOutputNets,
}
"""Model names accepted by :func:`build_model` (and ``TrainConfig.model``)."""


def build_model(name: str, hidden: int, generator: torch.Generator | None = None) -> nn.Module:
    """Construct the model called ``name`` (a key of :data:`MODELS`)."""
    try:
        model_class = MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; choose one of {sorted(MODELS)}") from None
    return model_class(hidden=hidden, generator=generator)
