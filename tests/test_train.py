"""`eagle train`: losses against brute force, gradients through the unrolled iterations against finite
differences, learning on a tiny episode, bit-for-bit resume, the checkpoint format and its errors."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.checkpoint import (
    DEFAULT_CHECKPOINT,
    FORMAT_VERSION,
    checkpoint_payload,
    load_weights,
    read_checkpoint,
    save_checkpoint,
)
from eagle_cli.model.learned import DistanceLabelEncoder, EagleWeights
from eagle_cli.model.learners.filters import apply_filter
from eagle_cli.model.learners.residuals import AMMResidual, GLMResidual
from eagle_cli.model.learners.steepest_descent import steepest_descent, steepest_descent_unrolled
from eagle_cli.model.memories.label_encoder import LearnedMaskEncoder
from eagle_cli.train.data import TrainSequence, sample_episode
from eagle_cli.train.losses import hinge_tracking_loss, lovasz_hinge
from tests.model_sequence import make_sequence

# -- losses ------------------------------------------------------------------------------------


def jaccard_loss_of_set(errors_set: set[int], positives: set[int]) -> float:
    """Delta_J(M) = 1 - |P n ~M| / |P u M|, the Jaccard loss when the pixels in M are wrong."""
    if not errors_set:
        return 0.0
    union = positives | errors_set
    inter = positives - errors_set
    return 1.0 - len(inter) / len(union)


def lovasz_brute_force(logits: np.ndarray, labels: np.ndarray) -> float:
    """Lovasz extension as a Choquet integral: integral over t > 0 of Delta_J({i : m_i > t}) dt with
    m = max(0, 1 - s y), evaluated exactly on the intervals between the sorted distinct values of m."""
    s = logits.ravel().astype(np.float64)
    y = labels.ravel().astype(bool)
    m = np.maximum(0.0, 1.0 - s * np.where(y, 1.0, -1.0))
    positives = set(np.flatnonzero(y).tolist())
    levels = np.unique(np.concatenate([[0.0], m]))
    total = 0.0
    for lo, hi in itertools.pairwise(levels):
        above = set(np.flatnonzero(m > lo).tolist())  # constant on (lo, hi]
        total += (hi - lo) * jaccard_loss_of_set(above, positives)
    return total


@pytest.mark.parametrize("seed", range(6))
def test_lovasz_hinge_matches_the_brute_force_choquet_integral(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = (3, 4) if seed % 2 else (2, 5)
    logits = rng.normal(0, 1.5, size=(h, w))
    labels = rng.random((h, w)) < 0.4
    if seed == 4:
        labels[:] = False  # target absent: the loss is the largest error
    got = float(lovasz_hinge(torch.from_numpy(logits), torch.from_numpy(labels)))
    assert got == pytest.approx(lovasz_brute_force(logits, labels), rel=1e-10, abs=1e-12)
    if seed == 4:
        assert got == pytest.approx(max(0.0, float((1 + logits).max())))


def test_lovasz_hinge_hand_worked() -> None:
    # two pixels, one positive: logits (2, -1) -> errors (1 - 2, 1 - 1) = (-1, 0): perfect, loss 0
    assert float(lovasz_hinge(torch.tensor([2.0, -1.0]), torch.tensor([1, 0]))) == 0.0
    # all logits 0: every error is 1 and the Jaccard loss of "all wrong" is 1
    assert float(lovasz_hinge(torch.zeros(5), torch.tensor([1, 0, 1, 0, 0]))) == pytest.approx(1.0)


def test_box_extent_loss_hand_worked() -> None:
    """A 6x8 frame, the target box rows 1..2 x columns 2..4. Logits +2 on the box and -2 elsewhere meet
    every margin: loss 0. One stray pixel at logit 0.5 in row 2, column 6 adds one false column (error
    1 + 0.5) and no false row: the columns' Lovasz hinge is 1.5 x J({col 6}) = 1.5 x 1 / (3 + 1)."""
    from eagle_cli.train.episode import box_extent_loss

    mask = torch.zeros(6, 8, dtype=torch.bool)
    mask[1:3, 2:5] = True
    logits = torch.where(mask, 2.0, -2.0)
    assert float(box_extent_loss(logits, mask)) == 0.0
    logits[2, 6] = 0.5
    logits.requires_grad_(True)
    loss = box_extent_loss(logits, mask)
    assert float(loss.detach()) == pytest.approx(1.5 / 4, abs=1e-7)
    loss.backward()
    assert logits.grad is not None and float(logits.grad[2, 6]) > 0  # pushes the stray pixel down


def test_hinge_tracking_loss_hand_worked() -> None:
    scores = torch.tensor([[0.5, -0.3], [0.2, 0.9]])
    label = torch.tensor([[0.0, 0.0], [0.01, 1.0]])
    # background (label < 0.05): relu(0.5)^2, relu(-0.3)^2 = 0, relu(0.2)^2; target: (0.9 - 1)^2
    want = (0.25 + 0.0 + 0.04 + 0.01) / 4
    assert float(hinge_tracking_loss(scores, label, 0.05)) == pytest.approx(want)


# -- gradients through the unrolled steepest descent ---------------------------------------------


def _fd_check(params: list[torch.Tensor], loss_fn, eps: float = 1e-6, seed: int = 0) -> tuple[float, float]:
    """Directional derivative along a random direction: autograd vs central differences."""
    g = torch.Generator().manual_seed(seed)
    dirs = [torch.randn(p.shape, generator=g, dtype=p.dtype) for p in params]
    loss = loss_fn()
    grads = torch.autograd.grad(loss, params)
    analytic = sum(float((gr * d).sum()) for gr, d in zip(grads, dirs, strict=True))
    with torch.no_grad():
        for p, d in zip(params, dirs, strict=True):
            p.add_(eps * d)
        up = float(loss_fn())
        for p, d in zip(params, dirs, strict=True):
            p.sub_(2 * eps * d)
        down = float(loss_fn())
        for p, d in zip(params, dirs, strict=True):
            p.add_(eps * d)
    return analytic, (up - down) / (2 * eps)


def test_gradients_reach_p_w_and_delta_through_the_amm_iterations() -> None:
    torch.manual_seed(0)
    dt = torch.float64
    feats = torch.randn(3, 4, 7, 7, dtype=dt)
    mask = (torch.rand(3, 1, 7, 7) > 0.6).to(dt)
    test = torch.randn(1, 4, 9, 9, dtype=dt)
    probe = torch.randn(1, 6, 9, 9, dtype=dt)
    p_enc = LearnedMaskEncoder(6, role="label").to(dt)
    w_enc = LearnedMaskEncoder(6, role="weight").to(dt)
    with torch.no_grad():  # move W off its constant start so that all of it is in play
        w_enc.net[-1].weight.normal_(0, 0.1)
    log_delta = torch.tensor(np.log(0.05), dtype=dt, requires_grad=True)
    params = [*p_enc.parameters(), *w_enc.parameters(), log_delta]

    def loss() -> torch.Tensor:
        module = AMMResidual(feats, p_enc(mask), w_enc(mask), log_delta.exp(), 3)
        sigma = steepest_descent_unrolled(module, torch.zeros(6, 4, 3, 3, dtype=dt), 4)[-1]
        return (apply_filter(test, sigma, 1) * probe).sum()

    analytic, numeric = _fd_check(params, loss)
    assert analytic == pytest.approx(numeric, rel=1e-5)
    assert all(g.abs().sum() > 0 for g in torch.autograd.grad(loss(), params))


def test_gradients_reach_the_glm_labels_and_lambda_through_the_hinge_iterations() -> None:
    torch.manual_seed(1)
    dt = torch.float64
    feats = torch.randn(2, 5, 10, 10, dtype=dt)
    yy, xx = torch.meshgrid(torch.arange(11, dtype=dt), torch.arange(11, dtype=dt), indexing="ij")
    dist = torch.sqrt((yy - 5.3) ** 2 + (xx - 4.6) ** 2)[None, None].expand(2, 1, 11, 11)
    masks = (dist < 2.5).to(dt)
    enc = DistanceLabelEncoder(12, 0.5, 1.0, 3.0, 3.0).to(dt)
    log_lam = torch.tensor(np.log(0.1), dtype=dt, requires_grad=True)
    test = torch.randn(1, 5, 12, 12, dtype=dt)
    params = [*enc.parameters(), log_lam]

    def loss() -> torch.Tensor:
        y, sw = enc(dist)
        module = GLMResidual(feats, y, masks, sw, log_lam.exp(), 4)
        its = steepest_descent_unrolled(module, torch.zeros(1, 5, 4, 4, dtype=dt), 3)
        return torch.stack([(apply_filter(test, c, 2) ** 2).mean() for c in its]).mean()

    analytic, numeric = _fd_check(params, loss)
    assert analytic == pytest.approx(numeric, rel=1e-5)


def test_unrolled_iterations_equal_the_inference_engine_on_the_linear_amm() -> None:
    torch.manual_seed(2)
    feats = torch.randn(2, 3, 6, 6, dtype=torch.float64)
    labels = torch.rand(2, 2, 6, 6, dtype=torch.float64)
    module = AMMResidual(feats, labels, torch.ones(2, 1, 6, 6, dtype=torch.float64), 0.1, 3)
    x0 = torch.zeros(2, 3, 3, 3, dtype=torch.float64)
    a = steepest_descent_unrolled(module, x0, 5)[-1]
    b = steepest_descent(module, x0, 5).x
    assert torch.allclose(a, b, rtol=1e-12, atol=1e-14)


# -- a tiny training problem --------------------------------------------------------------------


class _ArraySequence(TrainSequence):
    """tests/model_sequence.py's synthetic sequence as a training sequence (exact masks)."""

    def __init__(self, seed: int, num_frames: int = 12) -> None:
        super().__init__()
        self.src = make_sequence(seed=seed, num_frames=num_frames, present=((0, 8), (10, 12)))
        self.name = f"array/{seed}"
        self.num_frames = num_frames
        self.letterbox = self.src.letterbox
        self.blur_flags = self.src.blur_flags
        self.present = np.array([m is not None for m in self.src.gt_masks])

    def _frame(self, i: int) -> np.ndarray:
        return self.src.images[i]

    def _mask(self, i: int) -> np.ndarray:
        m = self.src.gt_masks[i]
        return np.zeros(self.src.images.shape[1:3], np.float32) if m is None else m.astype(np.float32)


def _tiny_cfg(**extra: object) -> EagleConfig:
    sets = [
        "train.frames_per_episode=3",
        "train.max_span=6",
        "train.checkpoint_every=2",
        "train.lr=2e-3",
        "amm.n_init=4",
        "glm.n_init=4",
        "amm.n_update=2",
        "backbone.mobilenet_taps=s8",
        "train.feature_cache_mb=200",
    ]
    sets += [f"{k}={v}" for k, v in extra.items()]
    return EagleConfig().with_overrides(sets)


def test_episodes_are_a_function_of_seed_and_iteration() -> None:
    seqs = [_ArraySequence(0), _ArraySequence(1)]
    cfg = _tiny_cfg()
    a = sample_episode(seqs, [], cfg.train, 7)
    b = sample_episode(seqs, [], cfg.train, 7)
    assert (a.sequence.name, a.reference, [(s.name, f) for s, f in a.later]) == (
        b.sequence.name,
        b.reference,
        [(s.name, f) for s, f in b.later],
    )
    assert a.sequence.present[a.reference]
    assert len(a.later) == cfg.train.frames_per_episode - 1
    dists = [abs(f - a.reference) for s, f in a.later if s is a.sequence]
    assert dists == sorted(dists) and all(0 < d <= cfg.train.max_span for d in dists)


def test_a_few_iterations_on_one_episode_lower_its_loss_and_every_part_gets_gradient() -> None:
    from eagle_cli.model.localizer import EagleLocalizer
    from eagle_cli.train.episode import FeatureStore, episode_loss
    from eagle_cli.train.trainer import config_for_training

    cfg = _tiny_cfg(**{"fusion.checkpoint": "none"})
    tcfg = config_for_training(cfg)
    seq = _ArraySequence(3)
    ep = sample_episode([seq], [], cfg.train, 0)
    torch.manual_seed(0)
    weights = EagleWeights(cfg)
    loc = EagleLocalizer(tcfg)
    loc.attach_weights(weights, differentiable=True)
    store = FeatureStore(loc, 2**28)
    opt = torch.optim.AdamW(weights.parameters(), lr=5e-3, weight_decay=0.0)
    losses = []
    reached: set[str] = set()
    parts = ("label_encoder", "weight_encoder", "fusion.kappa", "fusion.decoder", "glm_label")
    for step in range(8):
        out = episode_loss(loc, ep, tcfg.train, store.get)
        opt.zero_grad()
        out["loss"].backward()
        if step == 0:
            assert weights.log_reg_delta.grad is not None and float(weights.log_reg_delta.grad) != 0
            assert weights.log_reg_lambda.grad is not None and float(weights.log_reg_lambda.grad) != 0
            # the residual decoder's output conv starts at 0, so kappa's gradient is exactly 0 at step 0
            # and appears once that conv has moved
            kappa = [p.grad for n, p in weights.named_parameters() if n.startswith("fusion.kappa")]
            assert all(g is None or float(g.abs().sum()) == 0 for g in kappa)
        for part in parts:
            grads = [p.grad for n, p in weights.named_parameters() if n.startswith(part)]
            if any(g is not None and float(g.abs().sum()) > 0 for g in grads):
                reached.add(part)
        if step == 1:
            assert reached == set(parts)
        opt.step()
        losses.append(float(out["loss"].detach()))
    assert losses[-1] < 0.9 * losses[0], losses


def test_a_step_of_b_episodes_has_the_mean_gradient_of_its_episodes() -> None:
    from eagle_cli.model.localizer import EagleLocalizer
    from eagle_cli.train.episode import FeatureStore, episode_loss
    from eagle_cli.train.trainer import config_for_training, step_losses

    cfg = _tiny_cfg(**{"fusion.checkpoint": "none", "train.episodes_per_step": 2})
    tcfg = config_for_training(cfg)
    seqs = [_ArraySequence(4), _ArraySequence(5)]
    torch.manual_seed(0)
    weights = EagleWeights(cfg)
    loc = EagleLocalizer(tcfg)
    loc.attach_weights(weights, differentiable=True)
    store = FeatureStore(loc, 2**28)

    def grads() -> dict[str, torch.Tensor]:
        return {n: p.grad.clone() for n, p in weights.named_parameters() if p.grad is not None}

    # step 1 of B = 2 runs episodes 2 and 3: each alone, then the step
    single, single_loss = [], []
    for e in (2, 3):
        weights.zero_grad(set_to_none=True)
        out = episode_loss(loc, sample_episode(seqs, [], tcfg.train, e), tcfg.train, store.get)
        out["loss"].backward()
        single.append(grads())
        single_loss.append(float(out["loss"].detach()))
    weights.zero_grad(set_to_none=True)
    got = step_losses(loc, seqs, [], tcfg, store, 1)
    step = grads()
    assert got["loss"] == pytest.approx(sum(single_loss) / 2, rel=1e-12)
    assert step.keys() == single[0].keys() | single[1].keys() and step
    zero = torch.zeros(())
    for n, g in step.items():
        mean = (single[0].get(n, zero) + single[1].get(n, zero)) / 2
        torch.testing.assert_close(g, mean.expand_as(g), rtol=1e-5, atol=1e-8)


def test_resume_continues_bit_for_bit(tmp_path: Path) -> None:
    from eagle_cli.train.trainer import CHECKPOINT, LOG, MODEL, train

    seqs = [_ArraySequence(4), _ArraySequence(5)]
    cfg = _tiny_cfg(**{"train.iterations": 4})
    whole = train(cfg, seqs, [], tmp_path / "whole", show_progress=False)
    assert whole.iterations == 4
    part = train(cfg, seqs, [], tmp_path / "part", show_progress=False, stop_after=2)
    assert part.iterations == 2 and not (tmp_path / "part" / MODEL).exists()
    with pytest.raises(InputError, match="--resume"):
        train(cfg, seqs, [], tmp_path / "part", show_progress=False)
    train(cfg, seqs, [], tmp_path / "part", show_progress=False, resume=True)
    a = read_checkpoint(tmp_path / "whole" / MODEL)["state_dict"]
    b = read_checkpoint(tmp_path / "part" / MODEL)["state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    la = [json.loads(x) for x in (tmp_path / "whole" / LOG).read_text().splitlines()]
    lb = [json.loads(x) for x in (tmp_path / "part" / LOG).read_text().splitlines()]
    strip = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    assert strip(la) == strip(lb) and [r["iteration"] for r in la] == [0, 1, 2, 3]
    assert (tmp_path / "whole" / "loss.png").stat().st_size > 0
    ck = read_checkpoint(tmp_path / "whole" / CHECKPOINT)
    assert ck["train"]["iteration"] == 4
    with pytest.raises(InputError, match="different config"):
        train(
            _tiny_cfg(**{"train.iterations": 4, "train.lr": 1e-3}),
            seqs,
            [],
            tmp_path / "part",
            show_progress=False,
            resume=True,
        )


def test_the_feature_adapter_starts_at_the_identity_learns_and_round_trips(tmp_path: Path) -> None:
    from eagle_cli.model.learned import FeatureAdapter
    from eagle_cli.train.trainer import MODEL, train

    f = torch.randn(2, 5, 3, 4)
    assert torch.equal(FeatureAdapter(5)(f), f)
    assert torch.equal(FeatureAdapter(5, hidden=3)(f), f)  # the output layer starts at zero
    # a model without the adapter is the same draw as before: the adapter takes no random numbers
    torch.manual_seed(3)
    plain = EagleWeights(EagleConfig())
    torch.manual_seed(3)
    with_adapter = EagleWeights(EagleConfig(), adapter_channels=5)
    assert all(torch.equal(v, with_adapter.state_dict()[k]) for k, v in plain.state_dict().items())
    cfg = _tiny_cfg(**{"train.iterations": 3, "train.feature_adapter": "true"})
    train(cfg, [_ArraySequence(4)], [], tmp_path / "run", show_progress=False)
    back = load_weights(tmp_path / "run" / MODEL, cfg)
    assert back.adapter is not None
    w = back.adapter.weight.detach()
    assert w.shape == (32, 32) and float(w.abs().sum()) > 0  # s8: 32 channels; it moved off the identity
    saved = read_checkpoint(tmp_path / "run" / MODEL)["state_dict"]
    assert torch.equal(saved["adapter.weight"], w)
    # the loaded adapter is what the localizer applies to the features
    from eagle_cli.model.localizer import EagleLocalizer

    loc = EagleLocalizer(cfg.with_overrides(["fusion.checkpoint=none"]))
    loc.attach_weights(back)
    g = torch.randn(1, 32, 4, 4)
    want = g + torch.einsum("dc,nchw->ndhw", w, g) + back.adapter.bias.detach()[None, :, None, None]
    torch.testing.assert_close(loc.adapt_features(g), want)


def test_with_learned_weights_the_glm_at_inference_is_the_unrolled_filter_it_was_trained_with() -> None:
    """The hinge residual's Gauss-Newton step can raise the loss (the weight-free GLM then halves it or
    stops); training never backtracks, so inference with learned weights must take the same steps."""
    from eagle_cli.model.localizer import EagleLocalizer
    from eagle_cli.train.episode import query_of

    cfg = _tiny_cfg(**{"fusion.checkpoint": "none", "train.feature_adapter": "true"})
    seq = _ArraySequence(6)
    query, mask0 = query_of(seq, 0)
    torch.manual_seed(1)
    weights = EagleWeights(cfg, adapter_channels=32)
    with torch.no_grad():  # an adapter with a bias: every cell gains a common part (what broke inference)
        weights.adapter.bias.normal_(0.0, 0.5)
    filters = {}
    for differentiable in (True, False):
        loc = EagleLocalizer(cfg, initial_mask_fn=lambda *_: mask0)
        loc.attach_weights(weights, differentiable=differentiable)
        filters[differentiable] = loc.initialize(query).glm.c.detach()
    assert float(filters[False].abs().sum()) > 0
    torch.testing.assert_close(filters[False], filters[True], rtol=1e-5, atol=1e-7)
    # the weight-free GLM keeps the monotone guard: its loss history never rises
    loc = EagleLocalizer(cfg, initial_mask_fn=lambda *_: mask0)
    losses = loc.initialize(query).glm.last_result.losses
    assert all(b <= a for a, b in zip(losses, losses[1:], strict=False))


def test_training_and_inference_share_the_localizers_step() -> None:
    """The episode runs the localizer's own per-frame pass: `initialize` with an explicit mask equals the
    mask cut by `initial_mask_fn`, `step` under no_grad is what `track` reads, and with differentiable
    weights it carries the gradient and the GLM hands out its unrolled iterates' scores."""
    from eagle_cli.model.localizer import EagleLocalizer
    from eagle_cli.train.episode import query_of

    cfg = _tiny_cfg(**{"fusion.checkpoint": "none"})
    seq = _ArraySequence(6)
    query, mask0 = query_of(seq, 0)
    torch.manual_seed(1)
    weights = EagleWeights(cfg)
    by_fn = EagleLocalizer(cfg, initial_mask_fn=lambda *_: mask0)
    by_fn.attach_weights(weights)
    loc = EagleLocalizer(cfg)
    loc.attach_weights(weights)
    assert torch.equal(by_fn.initialize(query).glm.c, loc.initialize(query, initial_mask=mask0).glm.c)
    raw = loc.features(seq.frames([3]))
    with torch.no_grad():
        feat = loc.memory_features(raw)
        fs = loc.step(feat)
    assert fs.logits is not None and torch.equal(fs.p, torch.sigmoid(fs.logits))
    loc.debug = []
    loc.track(feat, {})
    assert loc.debug[0]["p_max"] == float(fs.p[0].max())
    assert list(loc.state.glm.iterate_scores(feat)) == []  # not differentiable: no iterates kept
    loc.attach_weights(weights, differentiable=True)
    st = loc.initialize(query, initial_mask=mask0)
    feat = loc.memory_features(raw)
    fs = loc.step(feat, scales=(1.0,))
    assert fs.p.requires_grad
    scores = list(st.glm.iterate_scores(feat))
    assert len(scores) == cfg.glm.n_init and all(s.requires_grad for s in scores)
    (fs.logits.sum() + scores[-1].sum()).backward()
    assert float(weights.log_reg_lambda.grad.abs()) > 0


# -- checkpoint format ---------------------------------------------------------------------------


def test_the_untrained_residual_model_is_the_weight_free_fusion_and_class_balance() -> None:
    from eagle_cli.model.fusion import RESIDUAL_EPS, weight_free_fusion
    from eagle_cli.model.memories.label_encoder import WeightFreeWeightEncoder

    cfg = EagleConfig()
    torch.manual_seed(5)
    w = EagleWeights(cfg)
    assert w.residual and w.fusion.residual and w.weight_encoder.residual
    gen = torch.Generator().manual_seed(1)
    amm_out = torch.randn(2, cfg.amm.label_dim, 9, 11, generator=gen)
    a = torch.rand(2, 9, 11, generator=gen)
    a[0, :3] = 0.0  # exact zeros: clamped to eps, far below any threshold
    score = torch.rand(2, 9, 11, generator=gen)
    p_wf = weight_free_fusion(a, score, torch.tensor([3.0, 1.0]))
    with torch.no_grad():
        p = w.fusion(amm_out, torch.rand(2, 9, 11, generator=gen), p_wf)
    # sigmoid(logit(q)) = q up to float32 rounding, for q = clamp(p_wf, eps, 1 - eps)
    torch.testing.assert_close(p, p_wf.clamp(RESIDUAL_EPS, 1 - RESIDUAL_EPS), rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="weight-free p"):
        w.fusion.logits(amm_out, score)
    mask = (torch.rand(3, 1, 9, 11, generator=gen) > 0.7).float()
    valid = torch.ones_like(mask)
    valid[:, :, :, :2] = 0
    with torch.no_grad():
        got = w.weight_encoder(mask, valid)
    want = WeightFreeWeightEncoder(True)(mask, valid)
    assert got.shape == (3, cfg.amm.label_dim, 9, 11)
    assert torch.equal(got, want.expand_as(got))  # x exp(0) = x, exactly


def test_pixel_logits_are_the_inference_upsampling_of_p() -> None:
    from eagle_cli.model.fusion import upsample_cells_to_pixels
    from eagle_cli.train.episode import pixel_logits

    logits = torch.randn(7, 6, generator=torch.Generator().manual_seed(2), dtype=torch.float64) * 3
    for stride, size in ((8, 56), (8, 50), (4, 30)):  # exact fit, map larger than the frame, smaller
        got = torch.sigmoid(pixel_logits(logits, stride, size)).numpy()
        want = upsample_cells_to_pixels(torch.sigmoid(logits).numpy(), stride, size)
        assert got.shape == want.shape == (size, size)
        np.testing.assert_allclose(got, want, atol=2e-5)  # cv2 computes in float32


def test_a_format_1_checkpoint_still_loads_as_the_direct_form(tmp_path: Path) -> None:
    cfg = EagleConfig()
    direct = EagleWeights(cfg, residual=False)
    payload = checkpoint_payload(direct, cfg)
    assert payload["format_version"] == 1
    save_checkpoint(tmp_path / "v1.pt", payload)
    back = load_weights(tmp_path / "v1.pt", cfg)
    assert not back.residual and not back.fusion.residual
    assert all(torch.equal(v, direct.state_dict()[k]) for k, v in back.state_dict().items())
    assert checkpoint_payload(EagleWeights(cfg), cfg)["format_version"] == 2
    with_adapter = checkpoint_payload(EagleWeights(cfg, adapter_channels=56), cfg)
    assert with_adapter["format_version"] == FORMAT_VERSION == 3


def test_checkpoint_errors_name_the_file(tmp_path: Path) -> None:
    cfg = EagleConfig()
    with pytest.raises(InputError, match="not found"):
        read_checkpoint(tmp_path / "missing.pt")
    torch.save({"kappa.0.weight": torch.zeros(1)}, tmp_path / "plain.pt")
    with pytest.raises(InputError, match="not an eagle-vq checkpoint"):
        read_checkpoint(tmp_path / "plain.pt")
    payload = checkpoint_payload(EagleWeights(cfg), cfg)
    payload["format_version"] = FORMAT_VERSION + 1
    save_checkpoint(tmp_path / "newer.pt", payload)
    with pytest.raises(InputError, match="newer"):
        read_checkpoint(tmp_path / "newer.pt")
    saved = EagleWeights(cfg)
    save_checkpoint(tmp_path / "ok.pt", checkpoint_payload(saved, cfg))
    other = cfg.with_overrides(["backbone.name=fhog"])
    with pytest.raises(InputError, match="backbone"):
        load_weights(tmp_path / "ok.pt", other)
    with pytest.raises(InputError, match="label_dim=8"):
        load_weights(tmp_path / "ok.pt", cfg.with_overrides(["amm.label_dim=8"]))
    w = load_weights(tmp_path / "ok.pt", cfg)
    ref = saved.state_dict()
    assert all(torch.equal(v, ref[k]) for k, v in w.state_dict().items())


def test_the_shipped_checkpoint_loads_and_its_config_matches_the_code() -> None:
    data = read_checkpoint(DEFAULT_CHECKPOINT)
    recorded = EagleConfig.from_dict(data["config"], source=str(DEFAULT_CHECKPOINT))
    now = EagleConfig()
    for section in ("backbone", "amm", "glm", "schedule", "preprocess"):
        assert getattr(recorded, section) == getattr(now, section), section
    fusion_now = now.fusion.model_dump()
    fusion_rec = recorded.fusion.model_dump()
    fusion_now.pop("checkpoint")
    fusion_rec.pop("checkpoint")
    assert fusion_rec == fusion_now
    load_weights(DEFAULT_CHECKPOINT, now)
    assert DEFAULT_CHECKPOINT.stat().st_size <= 20 * 2**20
    summary = json.loads(DEFAULT_CHECKPOINT.with_suffix(".json").read_text())
    assert summary["iterations"] == recorded.train.iterations
    assert set(summary["heldout_sequences"]) == set(now.train.heldout_sequences)


# -- training data from `eagle synth --masks` ------------------------------------------------------


def test_synth_masks_agree_with_the_annotated_boxes_and_feed_the_sequences(tmp_path: Path) -> None:
    """Annotations and id buffers both come from the renderer, so this checks the mask files and the
    object-id bookkeeping (each query's object pixels lie inside its response-track boxes), and that the
    training sequences letterbox the masks like the frames."""
    from eagle_cli.config import PreprocessConfig
    from eagle_cli.geometry.letterbox import boxes_original_to_letterbox
    from eagle_cli.preprocess.batch import preprocess_annotations
    from eagle_cli.train.data import SynthMaskSequence, annotation_sequences
    from tests.synth_fixtures import make_tiny

    ds = make_tiny(tmp_path, "m", masks=True, split="train")
    ann = json.loads((ds / "vq_train.json").read_text())
    info = json.loads((ds / "dataset.json").read_text())
    checked = 0
    for clip in info["clips"]:
        ids = np.load(ds / "masks" / f"{clip['clip_uid']}.npz")["ids"]
        assert ids.shape[0] == clip["num_frames"] and ids.dtype == np.uint8
        annotated = next(c for v in ann["videos"] for c in v["clips"] if c["clip_uid"] == clip["clip_uid"])
        for q in clip["queries"]:
            qs = annotated["annotations"][q["annotation_index"]]["query_sets"][q["qset_id"]]
            for b in qs["response_track"]:
                ys, xs = np.nonzero(ids[b["frame_number"]] == q["object_id"])
                assert xs.size > 0
                # a box may be cut by an occluder's edge but never extends past the object's pixels
                assert xs.min() >= b["x"] - 1 and xs.max() + 1 <= b["x"] + b["width"] + 1
                assert ys.min() >= b["y"] - 1 and ys.max() + 1 <= b["y"] + b["height"] + 1
                checked += 1
    assert checked > 10
    cache = tmp_path / "cache"
    preprocess_annotations(
        ds / "vq_train.json", ds / "clips", cache, PreprocessConfig(), workers=1, show_progress=False
    )
    seqs = annotation_sequences(ds / "vq_train.json", cache, EagleConfig().mask)
    assert seqs and all(isinstance(s, SynthMaskSequence) for s in seqs)
    s = seqs[0]
    f = int(np.flatnonzero(s.present)[0])
    m = s.mask(f)
    assert m.shape == (s.letterbox.size,) * 2 and m.max() > 0.5 and s.frame(f).shape == (*m.shape, 3)
    # the letterboxed mask lies where the letterboxed annotation box says
    clip_uid, rest = s.name.split("/")
    ai, qid = rest.split("_")
    qs = next(c for v in ann["videos"] for c in v["clips"] if c["clip_uid"] == clip_uid)["annotations"][
        int(ai)
    ]["query_sets"][qid]
    for b in qs["response_track"]:
        box = np.array([b["x"], b["y"], b["x"] + b["width"], b["y"] + b["height"]], float)
        x1, y1, x2, y2 = boxes_original_to_letterbox(box, s.letterbox)
        mm = s.mask(b["frame_number"]) > 0.5
        ys, xs = np.nonzero(mm)
        if xs.size:
            assert xs.min() >= x1 - 2 and xs.max() <= x2 + 2 and ys.min() >= y1 - 2 and ys.max() <= y2 + 2
