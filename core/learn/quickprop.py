"""Quickprop (Fahlman, 1988), batch mode, as a :class:`torch.optim.Optimizer`.

Quickprop treats every weight independently and fits a parabola through the current and
previous slope of the error with respect to it, then jumps to the parabola's minimum::

    s(t)  = dE/dw(t) + weight_decay * w(t)                 (slope)
    dw(t) = dw(t-1) * s(t) / (s(t-1) - s(t))                (secant / quadratic step)

with Fahlman's safeguards:

* If the previous step was zero (first step, or a stalled weight) take a plain gradient step
  ``dw = -lr * s``.
* If the quadratic step would be more than ``mu`` times the previous step -- or the slope did
  not shrink, so the parabola opens downwards or is flat -- take ``mu * dw(t-1)`` instead.
  The test is ``-s(t)`` beyond ``mu / (1 + mu) * -s(t-1)`` in the direction of the last step.
* While the slope still points the same way as the previous step, the gradient term
  ``-lr * s`` is added to the quadratic step.

It is meant for full-batch training: the secant needs the slope of the same error function
at two points. With mini-batches it still runs, but the steps are noisy.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
from torch import Tensor
from torch.optim import Optimizer


class Quickprop(Optimizer):
    """Batch Quickprop.

    Args:
        params: parameters or parameter groups.
        lr: epsilon, the gradient-step size of the first step and of the added gradient term.
        mu: maximum growth factor: no step is more than ``mu`` times the previous one (1.75 in
            Fahlman's paper).
        weight_decay: L2 coefficient added to the slope (``s += weight_decay * w``).
    """

    def __init__(
        self,
        params: Iterable[Tensor] | Iterable[dict],
        lr: float = 0.01,
        mu: float = 1.75,
        weight_decay: float = 0.0,
    ) -> None:
        if lr <= 0.0:
            raise ValueError(f"lr must be positive, got {lr}")
        if mu <= 0.0:
            raise ValueError(f"mu must be positive, got {mu}")
        if weight_decay < 0.0:
            raise ValueError(f"weight_decay must be >= 0, got {weight_decay}")
        super().__init__(params, {"lr": lr, "mu": mu, "weight_decay": weight_decay})

    @torch.no_grad()
    def step(self, closure: Callable[[], float] | None = None) -> float | None:  # type: ignore[override]
        """Take one Quickprop step from the gradients in ``param.grad``."""
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            for param in group["params"]:
                if param.grad is None:
                    continue
                self._update(param, group["lr"], group["mu"], group["weight_decay"])
        return loss

    def _update(self, param: Tensor, lr: float, mu: float, weight_decay: float) -> None:
        slope = param.grad.detach().clone()
        if weight_decay != 0.0:
            slope.add_(param, alpha=weight_decay)
        state = self.state[param]
        if not state:
            state["prev_step"] = torch.zeros_like(param)
            state["prev_slope"] = torch.zeros_like(param)
        prev_step: Tensor = state["prev_step"]
        prev_slope: Tensor = state["prev_slope"]

        # Work with the descent direction g = -slope, so a step follows g's sign.
        g, g_prev = -slope, -prev_slope
        moving_up, moving_down = prev_step > 0, prev_step < 0
        stalled = prev_step == 0
        shrink = mu / (1.0 + mu)

        same_way = (moving_up & (g > 0)) | (moving_down & (g < 0))
        gradient_term = torch.where(same_way | stalled, lr * g, torch.zeros_like(g))

        capped = torch.where(moving_up, g > shrink * g_prev, g < shrink * g_prev) & ~stalled
        denominator = g_prev - g
        safe_denominator = torch.where(denominator == 0, torch.ones_like(g), denominator)
        secant = torch.where(
            denominator == 0, torch.zeros_like(g), prev_step * g / safe_denominator
        )
        quadratic_term = torch.where(capped, mu * prev_step, secant)
        quadratic_term = torch.where(stalled, torch.zeros_like(g), quadratic_term)

        step = gradient_term + quadratic_term
        param.add_(step)
        prev_step.copy_(step)
        prev_slope.copy_(slope)
