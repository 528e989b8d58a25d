"""ResNet-18 / 50 in torchvision's state-dict layout, from a local file: keys, parameter counts, shapes."""

from __future__ import annotations

import pytest
import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.backbones import build_backbone
from eagle_cli.model.backbones.resnet import ResNet, load_resnet

# published parameter counts of torchvision's resnet18 / resnet50 (with the 1000-way classifier)
PARAMS = {"resnet18": 11_689_512, "resnet50": 25_557_032}
# a few keys and shapes of torchvision's layout
KEYS = {
    "resnet18": {"layer1.0.conv1.weight": (64, 64, 3, 3), "layer2.0.downsample.0.weight": (128, 64, 1, 1),
                 "layer4.1.bn2.running_var": (512,), "fc.weight": (1000, 512)},
    "resnet50": {"layer1.0.conv3.weight": (256, 64, 1, 1), "layer1.0.downsample.0.weight": (256, 64, 1, 1),
                 "layer3.5.conv2.weight": (256, 256, 3, 3), "fc.weight": (1000, 2048)},
}


@pytest.mark.parametrize("name", ["resnet18", "resnet50"])
def test_torchvision_layout(name):
    net = ResNet(name)
    assert sum(p.numel() for p in net.parameters()) == PARAMS[name]
    sd = net.state_dict()
    for key, shape in KEYS[name].items():
        assert tuple(sd[key].shape) == shape


@pytest.mark.parametrize(
    ("name", "taps", "channels", "grid"),
    [("resnet18", "s8", 128, 28), ("resnet18", "s8+s16", 384, 28), ("resnet50", "s16", 1024, 14)],
)
def test_local_file_shapes_and_strides(tmp_path, name, taps, channels, grid):
    torch.manual_seed(0)
    net = ResNet(name).eval()
    path = tmp_path / f"{name}.pth"
    torch.save(net.state_dict(), path)
    bb = build_backbone(BackboneConfig(name=name, weights=str(path), resnet_taps=taps))
    assert (bb.channels, bb.stride) == (channels, 224 // grid)
    x = torch.rand(1, 3, 224, 224)
    out = bb(x)
    assert out.shape == (1, channels, grid, grid)
    # the folded shortcuts give what the plain network gives, layer by layer
    ref_net = load_resnet(name, path)
    mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    with torch.no_grad():
        h = ref_net.stem((x - mean) / std)
        h = ref_net.layer2(ref_net.layer1(h))
        if taps == "s16":
            h = ref_net.layer3(h)
        assert torch.allclose(out[:, : h.shape[1]], h, atol=1e-4, rtol=1e-4)


def test_resnet_needs_a_file(tmp_path):
    with pytest.raises(DependencyError, match="--weights"):
        build_backbone(BackboneConfig(name="resnet18"))
    bad = tmp_path / "r.pth"
    torch.save({"features.0.0.weight": torch.zeros(32, 3, 3, 3)}, bad)
    with pytest.raises(InputError, match="not a torchvision resnet18"):
        build_backbone(BackboneConfig(name="resnet18", weights=str(bad)))
