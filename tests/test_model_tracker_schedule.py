"""The tracker's online schedule: update frames, admission, blur, halt/revert, ablations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.config import EagleConfig
from eagle_cli.model.fusion import FrameOutput
from eagle_cli.model.localizer import EagleLocalizer, is_update_frame
from tests.model_sequence import make_query, make_sequence


class RandomBackbone:
    """Stand-in backbone for schedule tests only: a fixed random projection of 8x8 pixel blocks."""

    name = "random"
    stride = 8
    channels = 6

    def __init__(self) -> None:
        self.proj = torch.from_numpy(np.random.default_rng(0).normal(size=(6, 3, 8, 8)).astype(np.float32))

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.conv2d(images, self.proj, stride=8)


def _square_mask_fn(frame, box, cfg):
    m = np.zeros(frame.shape[:2], np.float32)
    x1, y1, x2, y2 = np.round(box).astype(int)
    m[y1:y2, x1:x2] = 1
    return m


def test_update_frames_dense_then_every_25() -> None:
    got = [k for k in range(200) if is_update_frame(k, 100, 25)]
    assert got == list(range(100)) + [124, 149, 174, 199]
    assert [k for k in range(12) if is_update_frame(k, 3, 4)] == [0, 1, 2, 6, 10]


def _output(s_conf: float, box=(100.0, 100.0, 164.0, 164.0)) -> FrameOutput:
    mask = np.zeros((448, 448), bool)
    x1, y1, x2, y2 = (int(v) for v in box)
    mask[y1:y2, x1:x2] = True
    return FrameOutput(mask, np.array(box), np.array([132.0, 132.0]), s_conf, s_conf, s_conf, s_conf)


def _localizer(**overrides) -> tuple[EagleLocalizer, torch.Tensor]:
    cfg = EagleConfig().with_overrides([f"{k}={v}" for k, v in overrides.items()])
    loc = EagleLocalizer(cfg, RandomBackbone(), initial_mask_fn=_square_mask_fn)
    seq = make_sequence(seed=0, num_frames=12)
    loc.initialize(make_query(seq, 5, 12))
    feat = loc.features(seq.images[:1], loc.state.feat_scale)
    return loc, feat


def test_admission_blur_and_sparse_schedule() -> None:
    loc, feat = _localizer(**{"schedule.dense_frames": 2, "schedule.sparse_every": 3, "amm.n_augment": 0})
    st = loc.state
    base = len(st.amm.bank)
    assert not loc.update_memory(feat, _output(0.59), 0, blurred=False)  # k=0: below admission
    assert not loc.update_memory(feat, _output(0.9), 1, blurred=True)  # k=1: blur-flagged
    assert len(st.amm.bank) == base and len(st.glm.bank) == base
    assert not loc.update_memory(feat, _output(0.9), 2, blurred=False)  # k=2: not an update frame
    assert not loc.update_memory(feat, _output(0.9), 3, blurred=False)  # k=3
    assert loc.update_memory(feat, _output(0.9), 4, blurred=False)  # k=4 = 1 + 3: update frame
    assert st.amm.bank.frames[-1] == 4 and st.glm.bank.frames[-1] == 4
    assert not loc.update_memory(feat, _output(0.9, (0.0, 0.0, 0.0, 0.0)), 5, blurred=False)


def test_verification_gate_on_admission() -> None:
    """Default amm.admit_verify = 0.7: a confident frame enters both banks only with v >= 0.7;
    v = NaN (a score that computes no v) leaves the gate out; 0 switches it off."""
    assert EagleConfig().amm.admit_verify == 0.7
    loc, feat = _localizer(**{"amm.n_augment": 0})
    st = loc.state
    assert not loc.update_memory(feat, _output(0.9), 0, blurred=False, verify=0.69)
    assert st.amm.bank.frames == [-1] and st.glm.bank.frames == [-1]
    assert loc.update_memory(feat, _output(0.9), 1, blurred=False, verify=0.7)
    assert st.amm.bank.frames == [-1, 1] and st.glm.bank.frames == [-1, 1]
    assert loc.update_memory(feat, _output(0.9), 2, blurred=False)  # verify NaN
    assert st.amm.bank.frames == [-1, 1, 2]
    off, feat = _localizer(**{"amm.n_augment": 0, "amm.admit_verify": 0})
    assert off.update_memory(feat, _output(0.9), 0, blurred=False, verify=0.0)


def test_low_global_confidence_halts_and_reverts_to_query_state() -> None:
    loc, feat = _localizer(**{"schedule.revert_window": 3, "amm.n_augment": 0})
    st = loc.state
    sigma_q = st.amm.sigma.clone()
    c_q = st.glm.c.clone()
    assert loc.update_memory(feat, _output(0.9), 0, blurred=False)
    assert len(st.amm.bank) == 2 and not torch.equal(st.amm.sigma, sigma_q)
    # window [0.9, 0.1, 0.1] mean 0.367 < 0.4 on the third frame -> halt + revert
    loc.update_memory(feat, _output(0.1), 1, blurred=False)
    loc.update_memory(feat, _output(0.1), 2, blurred=False)
    assert st.halted and st.reverts == 1
    assert st.amm.bank.frames == [-1] and st.glm.bank.frames == [-1]
    assert torch.equal(st.amm.sigma, sigma_q) and torch.equal(st.glm.c, c_q)
    # while halted nothing is admitted, even a confident frame (window mean still < 0.4)
    assert not loc.update_memory(feat, _output(0.9), 3, blurred=False)  # [0.1, 0.1, 0.9] = 0.367
    assert st.halted
    assert loc.update_memory(feat, _output(0.9), 4, blurred=False)  # [0.1, 0.9, 0.9] -> resume
    assert not st.halted and st.amm.bank.frames == [-1, 4]


def test_memory_ablations_keep_banks_query_only() -> None:
    loc, feat = _localizer(**{"amm.enabled": "false", "glm.enabled": "false", "amm.n_augment": 0})
    sigma_q = loc.state.amm.sigma.clone()
    loc.update_memory(feat, _output(0.9), 0, blurred=False)
    assert loc.state.amm.bank.frames == [-1] and loc.state.glm.bank.frames == [-1]
    assert torch.equal(loc.state.amm.sigma, sigma_q)


def test_query_augmentation_fills_the_permanent_part() -> None:
    loc, _ = _localizer(**{"amm.n_augment": 4})
    assert loc.state.amm.bank.frames == [-1] * 5
    assert all(e.permanent for e in loc.state.amm.bank.entries)
    loc2, _ = _localizer(**{"amm.query_permanent": "false", "glm.static_permanent": "false"})
    assert not any(e.permanent for e in loc2.state.amm.bank.entries)
    assert not any(e.permanent for e in loc2.state.glm.bank.entries)


def test_a_trained_checkpoint_drives_the_localizer_and_none_is_weight_free(tmp_path) -> None:
    from eagle_cli.errors import InputError
    from eagle_cli.model.checkpoint import checkpoint_payload, save_checkpoint
    from eagle_cli.model.learned import EagleWeights

    d = 16
    base = EagleConfig().with_overrides(["amm.n_augment=0"])
    torch.manual_seed(3)
    weights = EagleWeights(base)
    path = tmp_path / "parts.pt"
    save_checkpoint(path, checkpoint_payload(weights, base))
    cfg = base.with_overrides([f"fusion.checkpoint={path}"])
    loc = EagleLocalizer(cfg, RandomBackbone(), initial_mask_fn=_square_mask_fn)
    assert loc.learned_fusion is not None
    ref = weights.fusion.state_dict()
    for k, v in loc.learned_fusion.state_dict().items():
        assert torch.equal(v, ref[k])
    seq = make_sequence(seed=0, num_frames=6)
    r = loc.localize(make_query(seq, 5, 6))
    assert r.frames.tolist() == list(range(6))
    assert loc.state.amm.sigma.shape[0] == d  # D channels from the learned P
    assert loc.state.amm.reg_delta == pytest.approx(float(weights.reg_delta().detach()))
    assert np.all((r.scores >= 0) & (r.scores <= 1))
    free = EagleLocalizer(base.with_overrides(["fusion.checkpoint=none"]), RandomBackbone(),
                          initial_mask_fn=_square_mask_fn)
    assert free.learned_fusion is None and free.weights is None
    free.localize(make_query(seq, 5, 6))
    assert free.state.amm.sigma.shape[0] == 3  # the weight-free [mask, interior, centre-ness] label
    with pytest.raises(InputError, match="label_dim=8"):
        bad = cfg.with_overrides(["amm.label_dim=8"])
        EagleLocalizer(bad, RandomBackbone(), initial_mask_fn=_square_mask_fn)


def test_degenerate_initial_mask_falls_back_to_the_crop_box() -> None:
    def one_pixel(frame, box, cfg):
        m = np.zeros(frame.shape[:2], np.float32)
        m[int(box[1]), int(box[0])] = 1
        return m

    cfg = EagleConfig().with_overrides(["amm.n_augment=0"])
    loc = EagleLocalizer(cfg, RandomBackbone(), initial_mask_fn=one_pixel)
    seq = make_sequence(seed=0, num_frames=8)
    q = make_query(seq, 5, 8)
    st = loc.initialize(q)
    x1, y1, x2, y2 = q.crop_box
    assert st.query_wh.tolist() == [np.ceil(x2) - np.floor(x1), np.ceil(y2) - np.floor(y1)]
