"""One steepest-descent engine with exact line search, generic over residual modules.

The loss of a residual module is ``L(x) = 1/2 ||r(x)||^2 + reg/2 ||x||^2``. Each iteration
(paper eq. 3 for the AMM, eqs. 4-5 / appendix for the GLM):

    g     = J(x)^T r(x) + reg * x
    alpha = ||g||^2 / (||J(x) g||^2 + reg ||g||^2)          (exact minimiser along -g of the
                                                            Gauss-Newton model at x)
    x    <- x - alpha * g

For a linear residual (AMM) the Gauss-Newton model is the loss itself, so the step is the exact
line-search optimum and the loss cannot increase. For the GLM's hinge residual the model is only
piecewise exact; with ``monotone=True`` a step that would increase the true loss is halved (at
most ``max_backtrack`` times) and the iteration stops if it still does not decrease, so the loss
history is non-increasing for every residual module.

A residual module may implement the Jacobian products in closed form (``jacobian`` and
``jacobian_t``); `AutogradResidual` supplies them from a plain residual function by autograd
(J^T v by one backward pass, J d by double backward), which the tests use as the reference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import torch


class ResidualModule(Protocol):
    """r(x) with Jacobian products. `reg` is the ridge weight; `linear` says r is affine in x."""

    reg: float
    linear: bool

    def residual(self, x: torch.Tensor) -> torch.Tensor: ...

    def jacobian(self, x: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """J(x) d, shaped like residual(x)."""
        ...

    def jacobian_t(self, x: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """J(x)^T v, shaped like x."""
        ...


@dataclass
class DescentResult:
    x: torch.Tensor
    losses: list[float] = field(default_factory=list)  # loss before iteration 0, then after each one
    steps: list[float] = field(default_factory=list)  # accepted alpha per iteration


def loss_value(module: ResidualModule, x: torch.Tensor, r: torch.Tensor | None = None) -> float:
    """L(x) = 1/2 ||r(x)||^2 + reg/2 ||x||^2."""
    r = module.residual(x) if r is None else r
    return float(0.5 * (r * r).sum() + 0.5 * module.reg * (x * x).sum())


def steepest_descent_step(
    module: ResidualModule, x: torch.Tensor, r: torch.Tensor, min_denominator: float = 1e-8
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The closed-form direction and step: returns (g, J g, alpha) with alpha a 0-d tensor (part of the
    autograd graph when x or the module's tensors are, which is how training unrolls the iterations)."""
    g = module.jacobian_t(x, r) + module.reg * x
    gg = (g * g).sum()
    jg = module.jacobian(x, g)
    den = (jg * jg).sum() + module.reg * gg
    alpha = gg / torch.clamp(den, min=min_denominator)
    return g, jg, alpha


def steepest_descent(
    module: ResidualModule,
    x0: torch.Tensor,
    num_iter: int,
    *,
    monotone: bool = True,
    max_backtrack: int = 4,
    min_denominator: float = 1e-8,
) -> DescentResult:
    """Run `num_iter` steepest-descent iterations from x0 (not modified). See the module docstring."""
    x = x0.detach().clone()
    r = module.residual(x)
    loss = loss_value(module, x, r)
    out = DescentResult(x=x, losses=[loss])
    for _ in range(num_iter):
        g, jg, alpha_t = steepest_descent_step(module, x, r, min_denominator)
        alpha = float(alpha_t)
        if alpha == 0.0 or not torch.isfinite(g).all():
            break
        accepted = False
        for _ in range(max_backtrack + 1):
            x_new = x - alpha * g
            r_new = r - alpha * jg if module.linear else module.residual(x_new)
            loss_new = loss_value(module, x_new, r_new)
            if not monotone or loss_new <= loss:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            break
        x, r, loss = x_new, r_new, loss_new
        out.losses.append(loss)
        out.steps.append(alpha)
    out.x = x
    return out


def steepest_descent_unrolled(
    module: ResidualModule, x0: torch.Tensor, num_iter: int, *, min_denominator: float = 1e-8
) -> list[torch.Tensor]:
    """The same iterations kept in the autograd graph, for training (LWL / DiMP style unrolling).

    No backtracking and no early stop, so every iterate is a differentiable function of the module's
    tensors (labels, weights, reg) and of x0. Returns [x_1, ..., x_num_iter] (x0 not included).
    The reg may be a 0-d tensor (a learned regularisation)."""
    x = x0
    iterates: list[torch.Tensor] = []
    for _ in range(num_iter):
        r = module.residual(x)
        g, _, alpha = steepest_descent_step(module, x, r, min_denominator)
        x = x - alpha * g
        iterates.append(x)
    return iterates


class AutogradResidual:
    """Residual module from a function r(x) alone: Jacobian products by autograd (reference)."""

    def __init__(self, fn: Callable[[torch.Tensor], torch.Tensor], reg: float, linear: bool = False) -> None:
        self.fn = fn
        self.reg = reg
        self.linear = linear

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        return self.fn(x)

    def jacobian_t(self, x: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        xg = x.detach().requires_grad_(True)
        with torch.enable_grad():
            r = self.fn(xg)
            (jt,) = torch.autograd.grad(r, xg, grad_outputs=v.detach())
        return jt

    def jacobian(self, x: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        # J d = d/du <J^T u, d> (double-backward trick): u is a dummy cotangent
        xg = x.detach().requires_grad_(True)
        with torch.enable_grad():
            r = self.fn(xg)
            u = torch.zeros_like(r, requires_grad=True)
            (jtu,) = torch.autograd.grad(r, xg, grad_outputs=u, create_graph=True)
            (jd,) = torch.autograd.grad(jtu, u, grad_outputs=d.detach())
        return jd
