"""Quickprop: faster than gradient descent on a quadratic, and it trains a small MLP."""

from __future__ import annotations

import pytest
import torch

from core.learn.quickprop import Quickprop

CURVATURES = torch.logspace(0, 2, 10, dtype=torch.float64)  # condition number 100


def steps_to_converge(
    optimizer_class: type[torch.optim.Optimizer], lr: float, max_steps: int = 5000
) -> int:
    """Steps until 0.5 * sum(a_i w_i^2) < 1e-8, starting from w = 1."""
    weights = torch.nn.Parameter(torch.ones(10, dtype=torch.float64))
    optimizer = optimizer_class([weights], lr=lr)
    for step in range(max_steps):
        optimizer.zero_grad()
        loss = 0.5 * (CURVATURES * weights**2).sum()
        if loss.item() < 1e-8:
            return step
        loss.backward()
        optimizer.step()
    return max_steps


def test_quickprop_converges_far_faster_than_gradient_descent_on_a_quadratic() -> None:
    lr = 0.009  # stable for gradient descent: below 2 / max curvature
    quickprop_steps = steps_to_converge(Quickprop, lr)
    gd_steps = steps_to_converge(torch.optim.SGD, lr)
    assert quickprop_steps < 50
    assert gd_steps > 10 * quickprop_steps


def test_quickprop_on_a_rotated_quadratic_still_beats_gradient_descent() -> None:
    generator = torch.Generator().manual_seed(0)
    rotation, _ = torch.linalg.qr(torch.randn(10, 10, dtype=torch.float64, generator=generator))
    hessian = rotation @ torch.diag(CURVATURES) @ rotation.T

    def run(optimizer_class: type[torch.optim.Optimizer]) -> float:
        weights = torch.nn.Parameter(torch.ones(10, dtype=torch.float64))
        optimizer = optimizer_class([weights], lr=0.009)
        for _ in range(200):
            optimizer.zero_grad()
            loss = 0.5 * weights @ hessian @ weights
            loss.backward()
            optimizer.step()
        final = weights.detach()
        return float(0.5 * final @ hessian @ final)

    assert run(Quickprop) < 1e-3 * run(torch.optim.SGD)


def test_first_step_is_a_gradient_step() -> None:
    weights = torch.nn.Parameter(torch.tensor([1.0, -2.0]))
    optimizer = Quickprop([weights], lr=0.1)
    (weights**2).sum().backward()  # gradient 2w
    optimizer.step()
    torch.testing.assert_close(weights.detach(), torch.tensor([0.8, -1.6]))


def test_growth_is_capped_by_mu_on_a_linear_slope() -> None:
    # Constant slope: the parabola has no minimum, so each step grows by exactly mu
    # (plus the gradient term, since the slope still points the same way).
    weights = torch.nn.Parameter(torch.zeros(1))
    optimizer = Quickprop([weights], lr=0.1, mu=1.75)
    steps = []
    for _ in range(4):
        before = weights.detach().clone()
        optimizer.zero_grad()
        (-weights).sum().backward()  # slope -1 everywhere: descent moves +
        optimizer.step()
        steps.append(float(weights.detach() - before))
    assert steps[0] == pytest.approx(0.1)
    for previous, current in zip(steps, steps[1:], strict=False):
        assert current == pytest.approx(1.75 * previous + 0.1)


def test_weight_decay_pulls_weights_to_zero() -> None:
    weights = torch.nn.Parameter(torch.tensor([3.0]))
    optimizer = Quickprop([weights], lr=0.1, weight_decay=1.0)
    for _ in range(20):
        optimizer.zero_grad()
        (0.0 * weights).sum().backward()
        optimizer.step()
    assert abs(float(weights.detach())) < 1e-3


def test_quickprop_decreases_the_loss_of_a_small_mlp() -> None:
    generator = torch.Generator().manual_seed(0)
    inputs = torch.randn(64, 4, generator=generator)
    targets = (inputs[:, :1] * inputs[:, 1:2] > 0).float()
    model = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1))
    for layer in (model[0], model[2]):
        torch.nn.init.normal_(layer.weight, std=0.5, generator=generator)
        torch.nn.init.zeros_(layer.bias)
    optimizer = Quickprop(model.parameters(), lr=0.1)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    losses = []
    for _ in range(100):
        optimizer.zero_grad()
        loss = loss_fn(model(inputs), targets)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert all(torch.isfinite(torch.tensor(losses)))
    assert losses[-1] < 0.5 * losses[0]


def test_optimizer_state_round_trips() -> None:
    weights = torch.nn.Parameter(torch.tensor([1.0, 2.0]))
    optimizer = Quickprop([weights], lr=0.1)
    (weights**2).sum().backward()
    optimizer.step()
    restored = Quickprop([weights], lr=0.1)
    restored.load_state_dict(optimizer.state_dict())
    torch.testing.assert_close(
        restored.state[weights]["prev_step"], optimizer.state[weights]["prev_step"]
    )


@pytest.mark.parametrize("kwargs", [{"lr": 0.0}, {"lr": 0.1, "mu": 0.0}, {"weight_decay": -1}])
def test_invalid_hyperparameters_raise(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        Quickprop([torch.nn.Parameter(torch.zeros(1))], **kwargs)
