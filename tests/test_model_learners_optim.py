"""The steepest-descent engine and the AMM / GLM residuals against independent derivations.

References: a brute-force Jacobian matrix (torch.autograd.functional.jacobian of the residual),
the engine's autograd residual (J^T v by backward, J d by double backward), the paper's losses
written out directly, and the derivative of the loss along the step computed by autograd.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.model.learners.filters import apply_feat_transpose, apply_filter
from eagle_cli.model.learners.residuals import AMMResidual, GLMResidual
from eagle_cli.model.learners.steepest_descent import (
    AutogradResidual,
    loss_value,
    steepest_descent,
    steepest_descent_step,
)

DT = torch.float64


def _amm_problem(seed: int = 0, n: int = 3, c: int = 4, d: int = 3, h: int = 9, k: int = 3):
    g = torch.Generator().manual_seed(seed)
    feats = torch.randn(n, c, h, h, generator=g, dtype=DT)
    labels = torch.rand(n, d, h, h, generator=g, dtype=DT)
    weights = 0.5 + torch.rand(n, 1, h, h, generator=g, dtype=DT)
    sigma = 0.1 * torch.randn(d, c, k, k, generator=g, dtype=DT)
    return AMMResidual(feats, labels, weights, reg_delta=0.05, kernel_size=k), sigma


def _glm_problem(seed: int = 0, n: int = 3, c: int = 4, h: int = 10, k: int = 4):
    g = torch.Generator().manual_seed(seed)
    feats = torch.randn(n, c, h, h, generator=g, dtype=DT)
    ho = h + 2 * (k // 2) - k + 1
    labels = torch.rand(n, 1, ho, ho, generator=g, dtype=DT) * (
        torch.rand(n, 1, ho, ho, generator=g, dtype=DT) > 0.7
    )
    masks = (torch.rand(n, 1, ho, ho, generator=g, dtype=DT) > 0.6).to(DT) * torch.rand(
        n, 1, ho, ho, generator=g, dtype=DT
    )
    sw = 0.5 + torch.rand(n, 1, ho, ho, generator=g, dtype=DT)
    c0 = 0.3 * torch.randn(1, c, k, k, generator=g, dtype=DT)
    return GLMResidual(feats, labels, masks, sw, reg_lambda=0.2, filter_size=k), c0


def _brute_force_step(module, x: torch.Tensor) -> tuple[torch.Tensor, float]:
    """g = J^T r + reg x and alpha = |g|^2 / (|J g|^2 + reg |g|^2) with an explicit Jacobian matrix."""
    r = module.residual(x).reshape(-1)
    jac = torch.autograd.functional.jacobian(
        lambda z: module.residual(z).reshape(-1), x, vectorize=True
    ).reshape(r.numel(), -1)
    xv = x.reshape(-1)
    g = jac.T @ r + module.reg * xv
    alpha = float(g @ g / ((jac @ g) @ (jac @ g) + module.reg * g @ g))
    return g.reshape(x.shape), alpha


def test_feat_transpose_is_adjoint_of_filter() -> None:
    g = torch.Generator().manual_seed(1)
    feats = torch.randn(2, 5, 8, 7, generator=g, dtype=DT)
    for k in (3, 4):
        d = torch.randn(3, 5, k, k, generator=g, dtype=DT)
        out = apply_filter(feats, d)
        a = torch.randn(out.shape, generator=g, dtype=DT)
        lhs = (out * a).sum()
        rhs = (d * apply_feat_transpose(feats, a, k)).sum()
        assert torch.allclose(lhs, rhs, rtol=1e-10)


@pytest.mark.parametrize("make", [_amm_problem, _glm_problem])
def test_closed_form_step_equals_autograd_gauss_newton(make) -> None:
    module, x = make()
    r = module.residual(x)
    g, jg, alpha = steepest_descent_step(module, x, r)
    ref = AutogradResidual(module.residual, module.reg)
    g_ag, jg_ag, alpha_ag = steepest_descent_step(ref, x, r)
    g_bf, alpha_bf = _brute_force_step(module, x)
    assert torch.allclose(g, g_ag, rtol=1e-9, atol=1e-12)
    assert torch.allclose(jg, jg_ag, rtol=1e-9, atol=1e-12)
    assert torch.allclose(g, g_bf, rtol=1e-9, atol=1e-12)
    assert float(alpha) == pytest.approx(float(alpha_ag), rel=1e-9)
    assert float(alpha) == pytest.approx(float(alpha_bf), rel=1e-9)


def test_amm_gradient_is_the_paper_formula() -> None:
    """g = sum_i F_i *^T (W^2 (F_i * sigma - P_i)) + delta sigma, with autograd of the paper's loss."""
    module, sigma = _amm_problem(seed=3)

    def paper_loss(s: torch.Tensor) -> torch.Tensor:
        res = module.weights * (apply_filter(module.feats, s) - module.labels)
        return 0.5 * (res**2).sum() + 0.5 * 0.05 * (s**2).sum()

    s = sigma.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(paper_loss(s), s)
    g, _, _ = steepest_descent_step(module, sigma, module.residual(sigma))
    assert torch.allclose(g, grad, rtol=1e-10)
    assert loss_value(module, sigma) == pytest.approx(float(paper_loss(sigma)), rel=1e-12)


def test_glm_loss_and_gradient_are_the_paper_formulas() -> None:
    """L(c) = 1/|O| sum ||H||^2 + ||lambda c||^2 (eq. 5-6) and its gradient (appendix eq. s5)."""
    module, c0 = _glm_problem(seed=4)
    lam, n = 0.2, module.feats.shape[0]

    def paper_loss(c: torch.Tensor) -> torch.Tensor:
        h = apply_filter(module.feats, c)
        s = module.masks
        hres = module.spatial_weight * (s * h + (1 - s) * torch.clamp(h, min=0) - module.labels)
        return (hres**2).sum() / n + ((lam * c) ** 2).sum()

    c = c0.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(paper_loss(c), c)
    g, _, _ = steepest_descent_step(module, c0, module.residual(c0))
    assert torch.allclose(g, grad, rtol=1e-10)
    assert loss_value(module, c0) == pytest.approx(float(paper_loss(c0)), rel=1e-12)


def test_line_search_step_is_optimal_for_amm() -> None:
    """d/dalpha L(sigma - alpha g) = 0 at the closed-form alpha (the loss is exactly quadratic)."""
    module, sigma = _amm_problem(seed=5)
    g, _, alpha = steepest_descent_step(module, sigma, module.residual(sigma))
    a = torch.tensor(alpha, dtype=DT, requires_grad=True)
    x = sigma - a * g
    loss = 0.5 * (module.residual(x) ** 2).sum() + 0.5 * module.reg * (x**2).sum()
    (dl,) = torch.autograd.grad(loss, a)
    # scale: the derivative at alpha = 0 is -|g|^2
    assert abs(float(dl)) < 1e-9 * float((g * g).sum())
    # and it is a minimum: the loss is larger a little before and after
    for eps in (-1e-3, 1e-3):
        assert loss_value(module, sigma - (alpha + eps * alpha) * g) > loss_value(module, sigma - alpha * g)


def test_line_search_step_is_optimal_for_glm_model() -> None:
    """For the GLM the step minimises the Gauss-Newton model along g; where no score changes sign
    along the step (all-regression mask S = 1) the model is the loss, so the true derivative is 0."""
    module, c0 = _glm_problem(seed=6)
    module.masks = torch.ones_like(module.masks)
    g, _, alpha = steepest_descent_step(module, c0, module.residual(c0))
    a = torch.tensor(alpha, dtype=DT, requires_grad=True)
    module._x = None
    x = c0 - a * g
    r = module.residual(x)
    module._x = None
    loss = 0.5 * (r**2).sum() + 0.5 * module.reg * (x**2).sum()
    (dl,) = torch.autograd.grad(loss, a)
    assert abs(float(dl)) < 1e-9 * float((g * g).sum())
    # with the hinge active: the derivative of the GN model m(a) = 1/2|r - a Jg|^2 + reg/2 |x - a g|^2
    module, c0 = _glm_problem(seed=7)
    r0 = module.residual(c0)
    g, jg, alpha = steepest_descent_step(module, c0, r0)
    dm = (
        -(jg * r0).sum()
        + alpha * (jg * jg).sum()
        - module.reg * (g * c0).sum()
        + alpha * module.reg * (g * g).sum()
    )
    assert abs(float(dm)) < 1e-9 * float((g * g).sum())


@pytest.mark.parametrize("make", [_amm_problem, _glm_problem])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_loss_never_increases(make, seed: int) -> None:
    module, x0 = make(seed=seed)
    res = steepest_descent(module, x0, 25)
    losses = np.array(res.losses)
    assert len(losses) >= 2
    assert np.all(np.diff(losses) <= 1e-12 * losses[0])
    assert losses[-1] < 0.9 * losses[0]  # and it actually descends
    # the reported losses are the true losses of the iterates' end point
    assert losses[-1] == pytest.approx(loss_value(module, res.x), rel=1e-9)


def test_amm_converges_to_the_normal_equations_solution() -> None:
    """Many iterations reach the ridge solution (J^T J + delta I) x = J^T p of the quadratic loss."""
    module, _ = _amm_problem(seed=8, n=2, c=2, d=1, h=6)
    x0 = torch.zeros(1, 2, 3, 3, dtype=DT)
    jac = torch.autograd.functional.jacobian(lambda z: module.residual(z).reshape(-1), x0).reshape(-1, 18)
    b = -module.residual(x0).reshape(-1)  # residual at 0 is -W P
    x_star = torch.linalg.solve(jac.T @ jac + module.reg * torch.eye(18, dtype=DT), jac.T @ b)
    res = steepest_descent(module, x0, 400)
    assert torch.allclose(res.x.reshape(-1), x_star, atol=1e-6)
