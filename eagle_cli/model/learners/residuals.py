"""Residual modules for the steepest-descent engine (`learners/steepest_descent.py`): the AMM and GLM losses.

Both are written so that ``L = 1/2 ||r||^2 + reg/2 ||x||^2`` (the engine's convention):

- AMM (paper eq. 2): ``r_i = W(M_i) . (F_i * sigma - P(M_i))``, ``reg = delta``.
- GLM (paper eqs. 5-6): ``L(c) = 1/|O| sum_i ||H_i||^2 + ||lambda c||^2`` with
  ``H_i = sw_i . (S_i . h_i + (1 - S_i) . max(0, h_i) - G_i)``, ``h_i = F_i * c``. Written as
  ``r_i = sqrt(2/|O|) H_i`` and ``reg = 2 lambda^2`` this is exactly the same loss
  (1/2 * 2/|O| = 1/|O|; 1/2 * 2 lambda^2 = lambda^2), so g = J^T r + reg c is the
  paper's gradient (appendix eq. s5) and ||J g||^2 + reg ||g||^2 is g^T (J^T J) g with the
  Gauss-Newton matrix of L.
  The Gauss-Newton Jacobian is ``diag(q) dh/dc`` with ``q = sw . (S + (1 - S) . 1[h > 0])``
  (the appendix drops sw on the hinge term; the derivative of H keeps it, as autograd confirms).

Shapes: features (N, C, H, W); AMM labels/weights (N, D, H, W) (weights may be (N, 1, H, W));
GLM label/mask/spatial weight (N, 1, Ho, Wo) on the filter's output grid.
"""

from __future__ import annotations

import math

import torch

from eagle_cli.model.learners.filters import apply_feat_transpose, apply_filter, default_padding


class AMMResidual:
    """Weighted least squares of the target model A_sigma over the AMM memory."""

    linear = True

    def __init__(
        self,
        feats: torch.Tensor,
        labels: torch.Tensor,
        weights: torch.Tensor,
        reg_delta: float | torch.Tensor,
        kernel_size: int,
    ) -> None:
        self.feats = feats
        self.labels = labels
        self.weights = weights
        self.reg = reg_delta if isinstance(reg_delta, torch.Tensor) else float(reg_delta)
        self.kernel_size = kernel_size
        self.padding = default_padding(kernel_size)

    def residual(self, sigma: torch.Tensor) -> torch.Tensor:
        return self.weights * (apply_filter(self.feats, sigma, self.padding) - self.labels)

    def jacobian(self, sigma: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        return self.weights * apply_filter(self.feats, d, self.padding)

    def jacobian_t(self, sigma: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        w = self.weights * v
        if w.shape[1] != self.labels.shape[1]:
            w = w.expand_as(self.labels)
        return apply_feat_transpose(self.feats, w, self.kernel_size, self.padding)


class GLMResidual:
    """DiMP-style hinge/mask residual of the correlation filter c (C -> 1), Gauss-Newton Jacobian."""

    linear = False

    def __init__(
        self,
        feats: torch.Tensor,
        labels: torch.Tensor,
        masks: torch.Tensor,
        spatial_weight: torch.Tensor,
        reg_lambda: float | torch.Tensor,
        filter_size: int,
    ) -> None:
        self.feats = feats
        self.labels = labels
        self.masks = masks
        self.spatial_weight = spatial_weight
        self.filter_size = filter_size
        self.padding = default_padding(filter_size)
        self.scale = math.sqrt(2.0 / max(1, feats.shape[0]))
        lam = reg_lambda if isinstance(reg_lambda, torch.Tensor) else float(reg_lambda)
        self.reg = 2.0 * lam**2
        self._x: torch.Tensor | None = None
        self._h: torch.Tensor | None = None

    def scores(self, c: torch.Tensor) -> torch.Tensor:
        """h = F * c, (N, 1, Ho, Wo); cached for the last c seen (the engine reuses one tensor)."""
        if self._x is not c:
            self._x = c
            self._h = apply_filter(self.feats, c, self.padding)
        assert self._h is not None
        return self._h

    def residual(self, c: torch.Tensor) -> torch.Tensor:
        h = self.scores(c)
        s = self.masks
        return self.scale * self.spatial_weight * (s * h + (1.0 - s) * torch.relu(h) - self.labels)

    def _q(self, c: torch.Tensor) -> torch.Tensor:
        h = self.scores(c)
        s = self.masks
        return self.scale * self.spatial_weight * (s + (1.0 - s) * (h > 0).to(h.dtype))

    def jacobian(self, c: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        return self._q(c) * apply_filter(self.feats, d, self.padding)

    def jacobian_t(self, c: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        return apply_feat_transpose(self.feats, self._q(c) * v, self.filter_size, self.padding)
