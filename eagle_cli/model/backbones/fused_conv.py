"""A BN-folded conv trunk run as oneDNN convolutions with their ReLU6 fused in (CPU inference only).

At batch 1 on one thread PyTorch sends each 1x1 convolution to its reference kernel and runs every
ReLU6 as a separate pass over memory. Calling oneDNN's fused conv + activation
(`torch.ops.mkldnn._convolution_pointwise`, the kernel PyTorch's own CPU compiler emits) on the same
channels-last tensors is 1.3-1.5x faster for the MobileNetV2 trunk up to s8 at 448 x 448, with
outputs bit-identical to the module path on this machine (bench/bench_long.py, tests/
test_model_backbones_fused_conv.py). The op is internal to PyTorch: where the build lacks it,
`fuse_trunk` returns None and the caller keeps the module path.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn


def fused_conv_op() -> Callable | None:
    """oneDNN's fused convolution + pointwise op, or None where this PyTorch build has none."""
    try:
        if not torch.backends.mkldnn.is_available():
            return None
        return torch.ops.mkldnn._convolution_pointwise.default
    except (AttributeError, RuntimeError):
        return None


@dataclass(frozen=True)
class FusedConv:
    """One Conv2d (BN folded into its bias) and, if `relu6`, the ReLU6 after it:
    (B, I, H, W) channels-last float32 -> (B, O, H', W')."""

    op: Callable
    weight: torch.Tensor  # (O, I / groups, k, k), channels-last
    bias: torch.Tensor | None
    padding: tuple[int, int]
    stride: tuple[int, int]
    dilation: tuple[int, int]
    groups: int
    relu6: bool

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        attr, scalars = ("hardtanh", (0.0, 6.0)) if self.relu6 else ("none", ())
        return self.op(x, self.weight, self.bias, self.padding, self.stride, self.dilation, self.groups, attr,
                       scalars, "")


@dataclass(frozen=True)
class FusedBlock:
    """A chain of fused convs, with the block's input added to its output when `residual`."""

    convs: tuple[FusedConv, ...]
    residual: bool

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        y = x
        for conv in self.convs:
            y = conv(y)
        return x + y if self.residual else y


def fuse_chain(modules: list[nn.Module], op: Callable) -> tuple[FusedConv, ...] | None:
    """[Conv2d, (Identity), (ReLU6), Conv2d, ...] -> fused convs; None for any other layer kind."""
    mods = [m for m in modules if not isinstance(m, nn.Identity)]
    out: list[FusedConv] = []
    i = 0
    while i < len(mods):
        conv = mods[i]
        if not isinstance(conv, nn.Conv2d) or conv.padding_mode != "zeros" or isinstance(conv.padding, str):
            return None
        relu6 = i + 1 < len(mods) and isinstance(mods[i + 1], nn.ReLU6)
        weight = conv.weight.detach().contiguous(memory_format=torch.channels_last)
        bias = None if conv.bias is None else conv.bias.detach().contiguous()
        out.append(FusedConv(op, weight, bias, tuple(conv.padding), tuple(conv.stride), tuple(conv.dilation),
                             conv.groups, relu6))
        i += 2 if relu6 else 1
    return tuple(out)


def fuse_trunk(trunk: nn.Sequential) -> list[FusedBlock] | None:
    """The trunk's layers (each a Sequential of conv / Identity / ReLU6, or a block with a `conv` Sequential
    and a `residual` flag) as fused blocks, one per layer; None when the op is missing or a layer is of
    another kind."""
    op = fused_conv_op()
    if op is None:
        return None
    blocks: list[FusedBlock] = []
    for layer in trunk.children():
        seq, residual = (layer, False) if isinstance(layer, nn.Sequential) else (
            getattr(layer, "conv", None), bool(getattr(layer, "residual", False)))
        if not isinstance(seq, nn.Sequential):
            return None
        convs = fuse_chain(list(seq.children()), op)
        if convs is None:
            return None
        blocks.append(FusedBlock(convs, residual))
    return blocks
