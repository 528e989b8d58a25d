"""DINOv2 ViT: official key names, save -> load round trip, clear errors on bad checkpoints."""

from __future__ import annotations

import pytest
import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.backbones import build_backbone
from eagle_cli.model.backbones.dinov2 import SPECS, DinoV2Backbone, DinoViT, ViTSpec, load_dinov2

TINY = ViTSpec(dim=32, depth=2, heads=2, checkpoint="dinov2_vits14_pretrain.pth")


def _official_keys(depth: int) -> set[str]:
    """The key set of the official hub checkpoints, written out from the DINOv2 release layout."""
    keys = {
        "cls_token",
        "pos_embed",
        "mask_token",
        "patch_embed.proj.weight",
        "patch_embed.proj.bias",
        "norm.weight",
        "norm.bias",
    }
    for i in range(depth):
        for k in (
            "norm1.weight",
            "norm1.bias",
            "attn.qkv.weight",
            "attn.qkv.bias",
            "attn.proj.weight",
            "attn.proj.bias",
            "ls1.gamma",
            "norm2.weight",
            "norm2.bias",
            "mlp.fc1.weight",
            "mlp.fc1.bias",
            "mlp.fc2.weight",
            "mlp.fc2.bias",
            "ls2.gamma",
        ):
            keys.add(f"blocks.{i}.{k}")
    return keys


@pytest.mark.parametrize(("name", "dim"), [("dinov2_vits14", 384), ("dinov2_vitb14", 768)])
def test_real_configs_have_official_keys_and_shapes(name, dim):
    sd = DinoViT(SPECS[name]).state_dict()
    assert set(sd) == _official_keys(12)
    assert tuple(sd["pos_embed"].shape) == (1, 1 + 37 * 37, dim)
    assert tuple(sd["cls_token"].shape) == (1, 1, dim)
    assert tuple(sd["mask_token"].shape) == (1, dim)
    assert tuple(sd["patch_embed.proj.weight"].shape) == (dim, 3, 14, 14)
    assert tuple(sd["blocks.0.attn.qkv.weight"].shape) == (3 * dim, dim)
    assert tuple(sd["blocks.11.mlp.fc1.weight"].shape) == (4 * dim, dim)
    assert tuple(sd["blocks.11.ls2.gamma"].shape) == (dim,)


def _randomised(spec: ViTSpec, seed: int = 0) -> DinoViT:
    torch.manual_seed(seed)
    m = DinoViT(spec)
    with torch.no_grad():
        for p in m.parameters():
            p.copy_(torch.randn_like(p) * 0.05)
    return m.eval()


def test_save_load_round_trip_gives_identical_outputs(tmp_path):
    model = _randomised(TINY)
    path = tmp_path / "dinov2_vits14_pretrain.pth"
    torch.save(model.state_dict(), path)
    loaded = load_dinov2("dinov2_vits14", path, spec=TINY)
    x = torch.rand(2, 3, 448, 448)
    with torch.no_grad():
        a, b = model(x), loaded(x)
    assert a.shape == (2, 32, 32, 32)
    assert torch.equal(a, b)
    bb = DinoV2Backbone(BackboneConfig(name="dinov2_vits14"), model=loaded)
    assert (bb.stride, bb.channels) == (14, 32)
    assert torch.equal(bb(x), a)


def test_outputs_are_layer_normed_patch_tokens():
    model = _randomised(TINY, seed=1)
    with torch.no_grad():
        model.norm.weight.fill_(1.0)
        model.norm.bias.zero_()
        out = model(torch.rand(1, 3, 56, 56))  # 4x4 tokens
    assert out.shape == (1, 32, 4, 4)
    tokens = out[0].flatten(1).T  # (16, D)
    torch.testing.assert_close(tokens.mean(1), torch.zeros(16), atol=1e-5, rtol=0)
    torch.testing.assert_close(tokens.var(1, unbiased=False), torch.ones(16), atol=1e-3, rtol=0)


def test_pos_embed_interpolation_identity_at_train_grid_and_constant_preserved():
    model = _randomised(TINY, seed=2)
    assert torch.equal(model.interpolated_pos_embed(37, 37), model.pos_embed)
    with torch.no_grad():
        model.pos_embed[:, 1:] = 0.3
    pe = model.interpolated_pos_embed(32, 32)
    assert pe.shape == (1, 1 + 32 * 32, 32)
    torch.testing.assert_close(pe[:, 1:], torch.full_like(pe[:, 1:], 0.3))


def test_wrapped_state_dict_is_accepted(tmp_path):
    model = _randomised(TINY)
    path = tmp_path / "ckpt.pth"
    torch.save({"model": model.state_dict()}, path)
    loaded = load_dinov2("dinov2_vits14", path, spec=TINY)
    assert torch.equal(loaded.pos_embed, model.pos_embed)


def test_mismatched_checkpoint_names_every_bad_key(tmp_path):
    sd = _randomised(TINY).state_dict()
    del sd["blocks.1.ls1.gamma"]
    sd["head.weight"] = torch.zeros(3, 3)
    sd["pos_embed"] = torch.zeros(1, 1 + 16 * 16, 32)
    path = tmp_path / "bad.pth"
    torch.save(sd, path)
    with pytest.raises(InputError) as ei:
        load_dinov2("dinov2_vits14", path, spec=TINY)
    text = ei.value.render()
    assert "blocks.1.ls1.gamma" in text and "missing" in text
    assert "head.weight" in text and "unexpected" in text
    assert "pos_embed" in text and "(1, 1370, 32)" in text and "(1, 257, 32)" in text
    assert len(ei.value.problems) == 3


def test_missing_or_unreadable_weights(tmp_path):
    with pytest.raises(DependencyError, match="dinov2_vitb14_pretrain.pth"):
        build_backbone(BackboneConfig(name="dinov2_vitb14"))
    with pytest.raises(DependencyError, match="not found"):
        build_backbone(BackboneConfig(name="dinov2_vits14", weights=str(tmp_path / "nope.pth")))
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="cannot read"):
        build_backbone(BackboneConfig(name="dinov2_vits14", weights=str(junk)))
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(InputError, match="state dict"):
        build_backbone(BackboneConfig(name="dinov2_vits14", weights=str(tmp_path / "list.pth")))


def test_real_vits14_checkpoint_loads_through_build_backbone(tmp_path):
    torch.manual_seed(3)
    model = DinoViT(SPECS["dinov2_vits14"]).eval()
    path = tmp_path / "dinov2_vits14_pretrain.pth"
    torch.save(model.state_dict(), path)
    bb = build_backbone(BackboneConfig(name="dinov2_vits14", weights=str(path)))
    x = torch.rand(1, 3, 448, 448)
    out = bb(x)
    assert out.shape == (1, 384, 32, 32)
    with torch.no_grad():
        assert torch.equal(out, model(x))
