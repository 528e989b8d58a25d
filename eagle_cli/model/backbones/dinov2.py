"""DINOv2 ViT-S/14 and ViT-B/14, written in-project, loading the official checkpoints.

Architecture (Oquab et al. 2023, the hub models `dinov2_vits14` / `dinov2_vitb14`): patch embedding
(conv 14x14, stride 14), a cls token, learned absolute position embeddings for the 518/14 = 37x37
training grid (interpolated bicubically to the input grid), pre-norm blocks
`x + ls1(attn(norm1(x)))`, `x + ls2(mlp(norm2(x)))` with LayerScale, GELU MLP (ratio 4), LayerNorm
eps 1e-6, and a final LayerNorm. Inputs are ImageNet-normalised. The backbone returns the normalised
patch tokens (`x_norm_patchtokens`) as a (B, D, S/14, S/14) map; 448 -> 32x32 tokens.

Official state-dict keys (dinov2_vits14_pretrain.pth / dinov2_vitb14_pretrain.pth from the DINOv2
release, https://github.com/facebookresearch/dinov2; D = 384 / 768, depth 12, heads 6 / 12):
    cls_token (1, 1, D)           pos_embed (1, 1 + 37*37, D)     mask_token (1, D)
    patch_embed.proj.weight (D, 3, 14, 14)   patch_embed.proj.bias (D)
    blocks.N.norm1.weight/bias (D)           blocks.N.attn.qkv.weight (3D, D) / .bias (3D)
    blocks.N.attn.proj.weight (D, D) / .bias blocks.N.ls1.gamma (D)
    blocks.N.norm2.weight/bias (D)           blocks.N.mlp.fc1.weight (4D, D) / .bias (4D)
    blocks.N.mlp.fc2.weight (D, 4D) / .bias  blocks.N.ls2.gamma (D)
    norm.weight / norm.bias (D)
`mask_token` is only used in training; it is loaded (so the key check is exact) but unused here.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError
from eagle_cli.model.backbones.weights import IMAGENET_MEAN, IMAGENET_STD, check_state_dict, read_state_dict


@dataclass(frozen=True)
class ViTSpec:
    dim: int
    depth: int
    heads: int
    patch: int = 14
    train_grid: int = 37  # 518 / 14
    mlp_ratio: float = 4.0
    checkpoint: str = ""


SPECS: dict[str, ViTSpec] = {
    "dinov2_vits14": ViTSpec(384, 12, 6, checkpoint="dinov2_vits14_pretrain.pth"),
    "dinov2_vitb14": ViTSpec(768, 12, 12, checkpoint="dinov2_vitb14_pretrain.pth"),
}


class PatchEmbed(nn.Module):
    def __init__(self, patch: int, dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch, stride=patch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)  # (B, N, D)


class Attention(nn.Module):
    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, d = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])
        return self.proj(out.transpose(1, 2).reshape(b, n, d))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))


class LayerScale(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), 1e-5))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma


class Block(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.attn = Attention(dim, heads)
        self.ls1 = LayerScale(dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class DinoViT(nn.Module):
    """ViT with the official DINOv2 parameter names; forward returns (B, D, H/14, W/14) patch tokens."""

    def __init__(self, spec: ViTSpec) -> None:
        super().__init__()
        self.spec = spec
        d = spec.dim
        self.patch_embed = PatchEmbed(spec.patch, d)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, d))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + spec.train_grid**2, d))
        self.mask_token = nn.Parameter(torch.zeros(1, d))
        self.blocks = nn.ModuleList([Block(d, spec.heads, spec.mlp_ratio) for _ in range(spec.depth)])
        self.norm = nn.LayerNorm(d, eps=1e-6)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def interpolated_pos_embed(self, gh: int, gw: int) -> torch.Tensor:
        """(1, 1 + gh*gw, D): the 37x37 patch position embeddings resized bicubically to gh x gw."""
        g = self.spec.train_grid
        cls_pos, patch_pos = self.pos_embed[:, :1], self.pos_embed[:, 1:]
        if (gh, gw) == (g, g):
            return self.pos_embed
        grid = patch_pos.reshape(1, g, g, -1).permute(0, 3, 1, 2)
        grid = F.interpolate(grid, size=(gh, gw), mode="bicubic", align_corners=False)
        return torch.cat([cls_pos, grid.permute(0, 2, 3, 1).reshape(1, gh * gw, -1)], dim=1)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, _, h, w = images.shape
        p = self.spec.patch
        if h % p or w % p:
            raise ValueError(f"image side {h}x{w} is not a multiple of the patch size {p}")
        x = (images - self.mean) / self.std
        x = self.patch_embed(x)
        x = torch.cat([self.cls_token.expand(b, -1, -1), x], dim=1)
        x = x + self.interpolated_pos_embed(h // p, w // p)
        for blk in self.blocks:
            x = blk(x)
        x = self.norm(x)[:, 1:]
        return x.transpose(1, 2).reshape(b, -1, h // p, w // p)


def load_dinov2(name: str, weights: str | Path | None, spec: ViTSpec | None = None) -> DinoViT:
    """Build `name` (dinov2_vits14 | dinov2_vitb14) and load the local official checkpoint `weights`."""
    spec = spec or SPECS[name]
    if weights is None:
        raise DependencyError(
            f"backbone {name} needs its weights: pass --weights PATH to the official DINOv2 checkpoint "
            f"{spec.checkpoint} (from the DINOv2 release, github.com/facebookresearch/dinov2); "
            "or use --backbone fhog, which needs no file"
        )
    path = Path(weights)
    if not path.is_file():
        raise DependencyError(
            f"{path}: DINOv2 weights not found (expected the official file {spec.checkpoint})"
        )
    sd = read_state_dict(path, f"official {spec.checkpoint}")
    model = DinoViT(spec)
    check_state_dict(model, sd, str(path), "DinoViT in the official DINOv2 format")
    model.load_state_dict(sd, strict=True)
    return model.eval()


class DinoV2Backbone:
    """api.Backbone around DinoViT: (B, 3, S, S) in [0, 1] -> (B, D, S/14, S/14) normalised tokens.

    Frames arrive letterboxed at 448, a multiple of 14, so they go in unchanged (32x32 tokens).
    """

    def __init__(self, cfg: BackboneConfig, model: DinoViT | None = None) -> None:
        self.name = cfg.name
        self.model = model if model is not None else load_dinov2(cfg.name, cfg.weights)
        self.device = torch.device(cfg.device)
        self.model.to(self.device).eval()
        self.stride = self.model.spec.patch
        self.channels = self.model.spec.dim
        self.image_size = int(cfg.image_size)

    @torch.no_grad()
    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        x = images.to(self.device, torch.float32)
        if x.shape[-1] != self.image_size or x.shape[-2] != self.image_size:
            x = F.interpolate(
                x, size=(self.image_size, self.image_size), mode="bilinear", align_corners=False
            )
        return self.model(x).float()
