"""The feature and trash-can nets: shapes, weight sharing, quadrant geometry, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.learn.networks import (
    SharedQuadrantDetector,
    SingleOutputNets,
    TrashCanNet,
    WholeGridNet,
    build_model,
    grid_to_input,
    quadrants_from_grid,
)
from core.perception import quadrants as perception_quadrants


def random_quadrants(batch: int, seed: int = 0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return 3.0 * torch.randn(batch, 4, 16, 32, generator=generator)


def test_detector_maps_quadrants_to_direction_feature_logits() -> None:
    detector = SharedQuadrantDetector(hidden=32, generator=torch.Generator().manual_seed(0))
    assert detector(random_quadrants(5)).shape == (5, 4, 4)


def test_detector_has_exactly_one_set_of_weights_for_all_directions() -> None:
    hidden = 20
    detector = SharedQuadrantDetector(hidden=hidden)
    shapes = [tuple(p.shape) for p in detector.parameters()]
    assert shapes.count((hidden, 512)) == 1
    assert sum(p.numel() for p in detector.parameters()) == 512 * hidden + hidden + hidden * 4 + 4


def test_permuting_directions_permutes_outputs_identically() -> None:
    detector = SharedQuadrantDetector(generator=torch.Generator().manual_seed(1))
    quadrants = random_quadrants(3, seed=2)
    permutation = torch.tensor([2, 0, 3, 1])
    with torch.no_grad():
        torch.testing.assert_close(
            detector(quadrants[:, permutation]), detector(quadrants)[:, permutation]
        )


def test_whole_grid_net_shape_and_size() -> None:
    net = WholeGridNet(hidden=8)
    assert net(torch.zeros(2, 32, 32)).shape == (2, 4, 4)
    assert sum(p.numel() for p in net.parameters()) == 1024 * 8 + 8 + 8 * 16 + 16


@pytest.mark.parametrize("net_class", [TrashCanNet, SingleOutputNets])
def test_trashcan_nets_map_400_pixels_to_6_logits(net_class: type[torch.nn.Module]) -> None:
    net = net_class(hidden=16)
    assert net(torch.zeros(7, 400)).shape == (7, 6)


def test_single_output_nets_share_nothing() -> None:
    nets = SingleOutputNets(hidden=4, generator=torch.Generator().manual_seed(0))
    nets(torch.ones(1, 400))[0, 2].backward()
    touched = [
        any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
        for net in nets.nets
    ]
    assert touched == [False, False, True, False, False, False]


def test_equal_generators_give_equal_nets_and_global_seed_is_untouched() -> None:
    global_state = torch.random.get_rng_state()
    first = build_model("shared_quadrant", 16, torch.Generator().manual_seed(7))
    torch.random.set_rng_state(global_state)
    second = build_model("shared_quadrant", 16, torch.Generator().manual_seed(7))
    third = build_model("shared_quadrant", 16, torch.Generator().manual_seed(8))
    for a, b, c in zip(first.parameters(), second.parameters(), third.parameters(), strict=True):
        torch.testing.assert_close(a, b)
        assert not torch.equal(a, c)


def test_unknown_model_name_raises() -> None:
    with pytest.raises(ValueError, match="unknown model"):
        build_model("convnet", 8)


def test_grid_to_input_maps_logodds_to_minus_one_one() -> None:
    logodds = torch.tensor([-50.0, -2.0, 0.0, 2.0, 50.0])
    values = grid_to_input(logodds)
    assert values[2] == 0.0
    assert values[0] == pytest.approx(-1.0) and values[-1] == pytest.approx(1.0)
    # tanh(l/2) = 2 sigmoid(l) - 1: the occupancy probability rescaled to [-1, 1]
    torch.testing.assert_close(values, 2 * torch.sigmoid(logodds) - 1)


def test_torch_quadrants_match_perception_quadrants() -> None:
    grids = np.random.default_rng(5).normal(size=(3, 32, 32)).astype(np.float32)
    expected = perception_quadrants(grids)
    got = quadrants_from_grid(torch.from_numpy(grids)).numpy()
    np.testing.assert_array_equal(got, expected)


def test_quadrants_of_a_symmetric_wall_box_are_equal() -> None:
    grid = -torch.ones(1, 32, 32)
    grid[0, [0, 31], :] = 3.0
    grid[0, :, [0, 31]] = 3.0
    quads = quadrants_from_grid(grid)[0]
    for k in range(1, 4):
        assert torch.equal(quads[k], quads[0])
    assert (quads[0, 0] == 3.0).all()  # row 0 is the far edge of each half-grid
