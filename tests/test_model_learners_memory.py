"""Memory-bank rules: capacity, permanence, FIFO, admission, and the crop fallback."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.config import AMMConfig, GLMConfig
from eagle_cli.model.memories.amm import AppearanceModel
from eagle_cli.model.memories.bank import MemoryBank, admits, choose_sample_crop, mask_bbox, mask_centroid
from eagle_cli.model.memories.glm import LocalisationModel

FULL = (0.0, 0.0, 448.0, 448.0)


def test_capacity_permanence_and_fifo() -> None:
    bank: MemoryBank[str] = MemoryBank(capacity=50)
    for i in range(5):
        bank.add(f"q{i}", -1, permanent=True)
    evicted = []
    for i in range(60):
        e = bank.add(f"s{i}", i)
        if e is not None:
            evicted.append(e.sample)
    assert len(bank) == 50
    assert bank.samples[:5] == [f"q{i}" for i in range(5)]  # permanent ones kept
    assert bank.samples[5:] == [f"s{i}" for i in range(15, 60)]  # the newest 45, in order
    assert evicted == [f"s{i}" for i in range(15)]  # oldest first
    bank.reset_to_permanent()
    assert bank.samples == [f"q{i}" for i in range(5)]


def test_query_replaceable_ablation_evicts_query_first() -> None:
    bank: MemoryBank[str] = MemoryBank(capacity=3)
    bank.add("q", -1, permanent=False)
    bank.add("a", 1)
    bank.add("b", 2)
    assert bank.add("c", 3).sample == "q"
    assert bank.samples == ["a", "b", "c"]


def test_bank_of_permanent_entries_refuses_new_samples() -> None:
    bank: MemoryBank[str] = MemoryBank(capacity=2)
    bank.add("q0", -1, permanent=True)
    bank.add("q1", -1, permanent=True)
    refused = bank.add("x", 5)
    assert refused is not None and refused.sample == "x"
    assert bank.samples == ["q0", "q1"]


def test_admission_rule() -> None:
    assert admits(0.6, blurred=False, threshold=0.6)
    assert admits(0.95, blurred=False, threshold=0.6)
    assert not admits(0.5999, blurred=False, threshold=0.6)
    assert not admits(0.99, blurred=True, threshold=0.6)  # blur-flagged frames never enter
    assert not admits(float("nan"), blurred=False, threshold=0.6)


def _l_mask(square: int, length: int, thickness: int) -> np.ndarray:
    """A filled square in the top-left corner with a thin bar along the top edge."""
    m = np.zeros((448, 448), np.float32)
    m[:square, :square] = 1
    m[:thickness, square:length] = 1
    return m


def test_crop_keeps_2_25_away_from_the_border() -> None:
    m = np.zeros((448, 448), np.float32)
    m[200:260, 100:140] = 1  # 40 x 60 box, centroid (120, 230): square side 1.5 * 60 = 90 inside
    c = choose_sample_crop(mask_centroid(m), mask_bbox(m), FULL)
    assert c.area_ratio == 2.25
    assert c.pad_fraction == 0.0
    assert c.square == pytest.approx((75.0, 185.0, 165.0, 275.0))


def test_crop_falls_back_to_1_44() -> None:
    # square 60x60 (3600 px, centroid (30, 30)) + bar y in [0, 2), x in [60, 100) (80 px, centroid (80, 1)):
    # centroid x = (3600*30 + 80*80) / 3680 = 31.0870, y = (3600*30 + 80*1) / 3680 = 29.3696; box side 100.
    # 2.25: half 75 -> inside (31.0870 + 75) * (29.3696 + 75) / 150^2 = 0.49211 -> pad 0.50789 > 0.5
    # 1.44: half 60 -> inside (91.0870 * 89.3696) / 120^2 = 0.56532 -> pad 0.43468 <= 0.5 -> chosen
    m = _l_mask(60, 100, 2)
    centre = mask_centroid(m)
    assert centre == pytest.approx((31.0870, 29.3696), abs=1e-4)
    c = choose_sample_crop(centre, mask_bbox(m), FULL, (2.25, 1.44, 1.0), 0.5)
    assert c.area_ratio == 1.44
    assert c.pad_fraction == pytest.approx(0.43468, abs=1e-4)
    c225 = choose_sample_crop(centre, mask_bbox(m), FULL, (2.25,), 0.5)
    assert c225.pad_fraction == pytest.approx(0.50789, abs=1e-4)


def test_crop_falls_back_to_1_0() -> None:
    # square 20x20 (400 px, centroid (10, 10)) + bar y in [0, 2), x in [20, 200) (360 px, centroid (110, 1)):
    # centroid x = (4000 + 39600) / 760 = 57.3684, y = (4000 + 360) / 760 = 5.7368; box side 200.
    # 2.25: half 150 -> pad 1 - 207.3684 * 155.7368 / 300^2 = 0.64117
    # 1.44: half 120 -> pad 1 - 177.3684 * 125.7368 / 240^2 = 0.61281
    # 1.0 : half 100 -> pad 1 - 157.3684 * 105.7368 / 200^2 = 0.58401 (last ratio: used regardless)
    m = _l_mask(20, 200, 2)
    c = choose_sample_crop(mask_centroid(m), mask_bbox(m), FULL)
    assert c.area_ratio == 1.0
    assert c.pad_fraction == pytest.approx(0.58401, abs=1e-4)
    for ratios, pad in (((2.25,), 0.64117), ((1.44,), 0.61281)):
        assert choose_sample_crop(mask_centroid(m), mask_bbox(m), FULL, ratios).pad_fraction == pytest.approx(
            pad, abs=1e-4
        )


def test_crop_padding_counts_the_letterbox_bars() -> None:
    # 16:9 content in a 448 letterbox: valid rows [98, 350). A 40x40 mask touching the top bar:
    # rows [98, 138), cols [200, 240); centroid (220, 118); 2.25 square side 60: rows [88, 148) ->
    # 10 of 60 rows in the bar -> pad 1/6.
    m = np.zeros((448, 448), np.float32)
    m[98:138, 200:240] = 1
    c = choose_sample_crop(mask_centroid(m), mask_bbox(m), (0.0, 98.0, 448.0, 350.0))
    assert c.area_ratio == 2.25
    assert c.pad_fraction == pytest.approx(1 / 6)


def _feat_map(seed: int = 0, c: int = 6, n: int = 56) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).normal(size=(c, n, n)).astype(np.float32))


def _square_mask(x: int, y: int, side: int) -> np.ndarray:
    m = np.zeros((448, 448), np.float32)
    m[y : y + side, x : x + side] = 1
    return m


def test_amm_bank_rules_through_the_model() -> None:
    cfg = AMMConfig(capacity=6, n_init=2, n_update=1)
    amm = AppearanceModel(cfg)
    feat = _feat_map()
    q = [amm.make_sample(feat, _square_mask(100 + 8 * i, 100, 64), 8, FULL) for i in range(2)]
    amm.set_query(q)
    for f in range(10):
        amm.admit(amm.make_sample(feat, _square_mask(200, 200, 48), 8, FULL), f)
    assert len(amm.bank) == 6
    assert amm.bank.frames == [-1, -1, 6, 7, 8, 9]
    sigma_q = amm._query_sigma.clone()
    amm.update()
    assert not torch.equal(amm.sigma, sigma_q)
    amm.revert()
    assert amm.bank.frames == [-1, -1] and torch.equal(amm.sigma, sigma_q)
    # 'no AMM memory' ablation: nothing is admitted
    off = AppearanceModel(AMMConfig(enabled=False, n_init=1))
    off.set_query(q)
    off.admit(q[0], 3)
    assert off.bank.frames == [-1, -1]


def test_amm_read_out_channel_is_channel_zero_of_the_full_filter_output() -> None:
    # the weight-free fusion computes only channel 0 (a one-filter correlation by taps); against the
    # D-channel convolution of the same learned sigma, and the calibrated foreground read from either
    amm = AppearanceModel(AMMConfig(n_init=3))
    feat = _feat_map()
    amm.set_query([amm.make_sample(feat, _square_mask(100, 100, 64), 8, FULL)])
    noise = torch.randn(2, *feat.shape, generator=torch.Generator().manual_seed(4))
    frames = feat[None] + 0.1 * noise
    full, one = amm.apply(frames), amm.apply_readout(frames)
    assert full.shape[1] == amm.sigma.shape[0] > 1 and one.shape == (2, 1, *full.shape[-2:])
    assert torch.allclose(one[:, 0], full[:, 0], rtol=1e-5, atol=1e-5 * float(full[:, 0].abs().max()))
    assert torch.allclose(amm.foreground(one), amm.foreground(full), atol=1e-5)


def test_amm_sample_crop_is_on_the_cell_grid_with_zero_padding() -> None:
    amm = AppearanceModel(AMMConfig())
    feat = _feat_map()
    s = amm.make_sample(feat, _square_mask(0, 0, 64), 8, FULL)  # corner: 2.25 square [-16, 80)
    assert s is not None and s.area_ratio == 2.25
    assert s.cell_box == (-2, -2, 12)
    assert torch.all(s.feat[:, :2, :] == 0) and torch.all(s.feat[:, :, :2] == 0)
    assert torch.equal(s.feat[:, 2:, 2:], feat[:, :10, :10])
    assert s.mask_cells[0, 2:10, 2:10].min() == 1.0 and s.mask_cells[0, 10:, :].max() == 0.0


def test_glm_static_snapshot_is_permanent_and_dynamic_fifo() -> None:
    cfg = GLMConfig(capacity=4, n_init=2, n_update=1, scales=(1.0,))
    glm = LocalisationModel(cfg, stride=8)
    feat = _feat_map(1)
    static = glm.make_sample(feat, _square_mask(160, 160, 64), static=True)
    glm.set_query([static], query_size_cells=8.0)
    for f in range(6):
        glm.admit(glm.make_sample(feat, _square_mask(100 + 10 * f, 160, 64), static=False), f)
    assert glm.bank.frames == [-1, 3, 4, 5]
    assert [s.static for s in glm.bank.samples] == [True, False, False, False]


def test_glm_sixty_percent_history_rule() -> None:
    cfg = GLMConfig(n_init=2, n_update=1, scales=(1.0,), high_response=0.5, history_fail_ratio=0.6)
    glm = LocalisationModel(cfg, stride=8)
    feat = _feat_map(2)
    glm.set_query([glm.make_sample(feat, _square_mask(160, 160, 64), static=True)], 8.0)
    glm.admit(glm.make_sample(feat, _square_mask(120, 120, 64), static=False), 1)
    for peak in (0.9, 0.1, 0.1, 0.9, 0.9):  # 2 of 5 failed = 40% -> dynamic update
        glm.record(peak)
    glm.update()
    assert glm.fail_ratio() == pytest.approx(0.4) and not glm.used_static_only
    for peak in (0.1, 0.1, 0.1, 0.1):  # 6 of 9 failed = 66.7% > 60% -> static re-learning
        glm.record(peak)
    glm.update()
    assert glm.fail_ratio() == pytest.approx(6 / 9) and glm.used_static_only
