"""EAGLE's learned parts as torch modules (their checkpoint file: `checkpoint.py`).

`EagleWeights` groups what `eagle train` learns on top of the frozen backbone:

- `label_encoder` P and `weight_encoder` W of the AMM (`memories/label_encoder.py`: one conv net,
  `LearnedMaskEncoder`, used twice; LWL style, D = amm.label_dim);
- `fusion`: kappa (conv-bn-relu on the GLM map, 1 -> D) and the decoder D (D -> 1 logits) (`fusion.py`);
- `glm_label`: the GLM's label y(d) and spatial weight sw(d) as functions of the distance d (canonical
  cells) to the target centre, piecewise linear over `bins` bins (DiMP's distance-binned label encoders),
  initialised to the weight-free Gaussian and centre weight;
- the steepest-descent regularisations delta (AMM) and lambda (GLM), as log-parameters;
- optionally (`train.feature_adapter`) `adapter`: a residual 1x1 conv on the normalised backbone features
  that both memories read, starting at the identity.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from eagle_cli.config import EagleConfig
from eagle_cli.model.fusion import LearnedFusion
from eagle_cli.model.memories.label_encoder import LearnedMaskEncoder


class DistanceLabelEncoder(nn.Module):
    """d (N, 1, h, w) distance in canonical cells -> (label y, spatial weight sw), each (N, 1, h, w).

    y and sw are piecewise linear in d over knots 0, w, 2w, ... (n - 1) w (constant beyond), with
    sw = softplus(.) >= 0. Initialised to the weight-free labels: y = exp(-d^2 / 2 s^2) and sw =
    centre_weight for d <= radius, 1 beyond."""

    def __init__(
        self, bins: int, bin_width: float, sigma: float, centre_weight: float, radius: float
    ) -> None:
        super().__init__()
        self.bins = bins
        self.bin_width = bin_width
        knots = torch.arange(bins, dtype=torch.float32) * bin_width
        self.label_values = nn.Parameter(torch.exp(-(knots**2) / (2 * sigma**2)))
        target_sw = torch.where(knots <= radius, torch.tensor(float(centre_weight)), torch.tensor(1.0))
        self.weight_values = nn.Parameter(target_sw + torch.log(-torch.expm1(-target_sw)))  # softplus^-1

    def basis(self, d: torch.Tensor) -> torch.Tensor:
        """(N, 1, h, w) -> (N, bins, h, w) hat functions (a partition of unity)."""
        knots = torch.arange(self.bins, dtype=d.dtype) * self.bin_width
        dc = d.clamp(max=float(knots[-1]))
        return torch.relu(1.0 - (dc - knots[None, :, None, None]).abs() / self.bin_width)

    def forward(self, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = self.basis(d)
        y = (b * self.label_values[None, :, None, None]).sum(1, keepdim=True)
        sw = F.softplus((b * self.weight_values[None, :, None, None]).sum(1, keepdim=True))
        return y, sw


class FeatureAdapter(nn.Module):
    """(N, C, h, w) normalised backbone features -> (N, C, h, w): f + W f + b (hidden = 0), or
    f + W relu(V f + a) + b with `hidden` channels (V drawn at random, a = 0), a learned 1x1 map added to
    the features both memories read. W and b start at zero, so an untrained adapter is the identity."""

    def __init__(self, channels: int, hidden: int = 0) -> None:
        super().__init__()
        self.hidden = hidden
        if hidden > 0:
            self.inner = nn.Parameter(torch.randn(hidden, channels) / channels**0.5)
            self.inner_bias = nn.Parameter(torch.zeros(hidden))
        self.weight = nn.Parameter(torch.zeros(channels, hidden if hidden > 0 else channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        x = f
        if self.hidden > 0:
            pre = torch.einsum("dc,nchw->ndhw", self.inner, f) + self.inner_bias[None, :, None, None]
            x = torch.relu(pre)
        return f + torch.einsum("dc,nchw->ndhw", self.weight, x) + self.bias[None, :, None, None]


class EagleWeights(nn.Module):
    """Everything `eagle train` learns (see the module docstring). `adapter_channels` > 0 adds a
    FeatureAdapter over that many backbone channels (`train.feature_adapter`)."""

    def __init__(
        self, cfg: EagleConfig, residual: bool = True, adapter_channels: int = 0, adapter_hidden: int = 0
    ) -> None:
        super().__init__()
        d = cfg.amm.label_dim
        g = cfg.glm
        self.residual = residual
        self.label_encoder = LearnedMaskEncoder(d, role="label")
        self.weight_encoder = LearnedMaskEncoder(d, role="weight", residual=residual)
        self.fusion = LearnedFusion(d, residual=residual)
        self.glm_label = DistanceLabelEncoder(
            bins=12,
            bin_width=0.5,
            sigma=g.label_sigma_factor * g.target_cells,
            centre_weight=g.centre_weight,
            radius=0.5 * g.snapshot_scale * g.target_cells,
        )
        self.log_reg_delta = nn.Parameter(torch.tensor(math.log(cfg.amm.reg_delta)))
        self.log_reg_lambda = nn.Parameter(torch.tensor(math.log(g.reg_lambda)))
        # a batch of one frame has no useful batch statistics: kappa's BN keeps its (identity) running
        # statistics and learns only its affine part, in training as at inference
        self.fusion.kappa[1].eval()
        self.init_like_weight_free()
        # created after the seeded initialisation above, so that the other parts start as they did
        # without it
        self.adapter = FeatureAdapter(adapter_channels, adapter_hidden) if adapter_channels > 0 else None

    def adapt(self, f: torch.Tensor) -> torch.Tensor:
        """(N, C, h, w) normalised features -> what the memories read (the adapter's output, if any)."""
        return f if self.adapter is None else self.adapter(f)

    @torch.no_grad()
    def init_like_weight_free(self, gain_amm: float = 4.0, gain_glm: float = 2.0, small: float = 0.1) -> None:
        """Start at (residual form) or near (direct form) the weight-free model, so that short CPU runs
        refine a working model. Both forms: P's channel 0 is the mask itself (what the weight-free
        read-out calibrates) and channel 1 is left to the GLM. Residual form: W and the decoder's last
        conv start at 0 (see LearnedMaskEncoder, LearnedFusion), so p is the weight-free p.
        Direct form: kappa puts relu(h / h_query) on channel 1 and the decoder starts as logit =
        gain_amm x F_N[0] + gain_glm x F_N[1] - (gain_amm + gain_glm) / 2 (both branches at half strength
        give p = 0.5). Every other weight keeps a small random value (x `small`) to break the symmetry of
        the remaining channels."""
        enc = self.label_encoder.net
        for conv in (enc[0], enc[2], enc[4]):
            conv.weight.mul_(small)
            conv.bias.mul_(small)
        for conv in (enc[0], enc[2]):
            k = conv.weight.shape[-1] // 2
            conv.weight[0].zero_()
            conv.bias[0] = 0.0
            conv.weight[0, 0, k, k] = 1.0
        enc[4].weight[:2].zero_()
        enc[4].bias[:2].zero_()
        enc[4].weight[0, 0, 0, 0] = 1.0
        if self.residual:
            return
        kappa = self.fusion.kappa[0]
        kappa.weight.zero_()
        kappa.bias.zero_()
        kappa.weight[1, 0, 1, 1] = 1.0
        dec0, dec2 = self.fusion.decoder[0], self.fusion.decoder[2]
        dec0.weight.mul_(small)
        dec0.bias.mul_(small)
        dec2.weight.mul_(small)
        for ch in (0, 1):
            dec0.weight[ch].zero_()
            dec0.bias[ch] = 0.0
            dec0.weight[ch, ch, 1, 1] = 1.0
        dec2.weight[0, 0, 1, 1] = gain_amm
        dec2.weight[0, 1, 1, 1] = gain_glm
        dec2.bias[0] = -(gain_amm + gain_glm) / 2

    def train(self, mode: bool = True) -> EagleWeights:
        super().train(mode)
        self.fusion.kappa[1].eval()
        return self

    def reg_delta(self) -> torch.Tensor:
        return self.log_reg_delta.exp()

    def reg_lambda(self) -> torch.Tensor:
        return self.log_reg_lambda.exp()
