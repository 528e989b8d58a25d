"""The MobileNetV2 trunk as fused oneDNN convs: a hand-worked conv + ReLU6, the layers it refuses, and the
whole trunk against the module path (PyTorch's own conv and ReLU6 modules) on random and real frames."""

from __future__ import annotations

import cv2
import pytest
import torch
from torch import nn

from eagle_cli.config import BackboneConfig
from eagle_cli.model.backbones import fused_conv
from eagle_cli.model.backbones import mobilenetv2 as mnv2


def _conv(weight: torch.Tensor, bias: torch.Tensor | None, **kw) -> nn.Conv2d:
    conv = nn.Conv2d(weight.shape[1] * kw.get("groups", 1), weight.shape[0], weight.shape[-1],
                     bias=bias is not None, **kw)
    with torch.no_grad():
        conv.weight.copy_(weight)
        if bias is not None:
            conv.bias.copy_(bias)
    return conv


def test_a_one_by_one_conv_with_relu6_by_hand():
    """out = relu6(2 * a - b + 1): a = [-1, 1, 3], b = [0, 1, 0] -> [-2, 2, 7] -> [0, 2, 6]."""
    conv = _conv(torch.tensor([2.0, -1.0]).view(1, 2, 1, 1), torch.tensor([1.0]))
    convs = fused_conv.fuse_chain([conv, nn.Identity(), nn.ReLU6()], fused_conv.fused_conv_op())
    assert convs is not None and len(convs) == 1 and convs[0].relu6
    x = torch.tensor([[-1.0, 1.0, 3.0], [0.0, 1.0, 0.0]]).view(1, 2, 1, 3)
    out = convs[0](x.contiguous(memory_format=torch.channels_last))
    assert out.flatten().tolist() == [0.0, 2.0, 6.0]


def test_a_strided_depthwise_chain_matches_the_modules():
    torch.manual_seed(3)
    mods = [_conv(torch.randn(8, 4, 1, 1), torch.randn(8)), nn.ReLU6(),
            _conv(torch.randn(8, 1, 3, 3), torch.randn(8), stride=2, padding=1, groups=8), nn.ReLU6(),
            _conv(torch.randn(5, 8, 1, 1), None)]
    convs = fused_conv.fuse_chain(mods, fused_conv.fused_conv_op())
    assert convs is not None and [c.relu6 for c in convs] == [True, True, False]
    x = torch.randn(1, 4, 17, 13).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        ref = nn.Sequential(*mods)(x)
        got = fused_conv.FusedBlock(convs, residual=False)(x)
    assert got.shape == ref.shape == (1, 5, 9, 7)
    torch.testing.assert_close(got, ref, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("odd", [nn.BatchNorm2d(4), nn.ReLU(), nn.Conv2d(4, 4, 3, padding="same"),
                                 nn.Conv2d(4, 4, 3, padding=1, padding_mode="reflect")])
def test_layers_it_cannot_fuse_keep_the_module_path(odd):
    assert fused_conv.fuse_chain([nn.Conv2d(4, 4, 1), odd], fused_conv.fused_conv_op()) is None


def test_without_the_op_the_backbone_keeps_its_modules(monkeypatch):
    monkeypatch.setattr(fused_conv, "fused_conv_op", lambda: None)
    bb = mnv2.MobileNetV2Backbone(BackboneConfig())
    assert bb.fused is None
    assert bb(torch.rand(1, 3, 64, 64)).shape == (1, 56, 16, 16)


def _module_path(bb: mnv2.MobileNetV2Backbone, x: torch.Tensor) -> torch.Tensor:
    saved, bb.fused = bb.fused, None
    try:
        return bb(x)
    finally:
        bb.fused = saved


@pytest.mark.parametrize("taps", ["s4+s8", "s8+s16"])
def test_the_fused_trunk_matches_the_module_path(taps, shared):
    """Random inputs at two sizes and real OTB / ltmu frames: the same features to float rounding (on the
    machine this was written on they are bit-identical; other CPUs may pick other kernels)."""
    bb = mnv2.MobileNetV2Backbone(BackboneConfig(mobilenet_taps=taps))
    assert bb.fused is not None  # the pinned CPU wheel has oneDNN
    torch.manual_seed(0)
    frames = [torch.rand(1, 3, 448, 448), torch.rand(2, 3, 160, 224)]
    real = shared / "data" / "real"
    for seq, i in (("otb_coke", 0), ("otb_deer", 20), ("ltmu_yamaha", 400)):
        img = cv2.cvtColor(cv2.imread(str(real / seq / "frames" / f"{i:05d}.jpg")), cv2.COLOR_BGR2RGB)
        img = cv2.resize(img, (448, 448), interpolation=cv2.INTER_AREA)
        frames.append(torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255)
    for x in frames:
        got, ref = bb(x), _module_path(bb, x)
        assert got.shape == ref.shape
        torch.testing.assert_close(got, ref, atol=1e-5 * float(ref.abs().max()), rtol=0)
