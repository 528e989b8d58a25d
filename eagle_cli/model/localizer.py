"""EAGLE VQL-2D localizer: composes the backbone, the AMM and GLM memories and the fusion.

`EagleLocalizer.localize(query)`:
1. initialize: initial query mask (SAM or GrabCut, `initial_mask.py`), features of the query
   frame and its augmented copies (flip, translate, blur), AMM bank + sigma (N_init iterations),
   GLM static snapshots + DCF c (N_init iterations), calibration levels.
2. track: the search window [0, query_frame) in `cfg.schedule.scan` order (backward default);
   each frame: features (whole letterboxed frame, no motion prior; computed once per clip frame and
   shared by the clip's queries, `model/features.py`) -> A_sigma(F) and the GLM
   score map (scale pyramid) -> fusion -> candidate masks (one per strong local maximum of p,
   `fusion.candidates`) -> box, s_conf, P statistics, and the ranking score the post-processing
   uses (`cfg.fusion.score`: s_conf, the verification v of `verify.py`, or sqrt(s_conf x v), the
   default); the candidate with the best ranking score is the frame's detection. A scan that finds
   no box in any frame is run once more with the lower GLM floor `glm.rescan_floor`.
   With `fusion.presence = "query_match"` each batch's raw backbone features also give a presence curve:
   the visual crop's features matched over the whole frame (`query_match.py`; bit for bit the feature
   template's score), timed as the stage "presence"; EAGLE's boxes and scores do not use it.
3. update_memory (online schedule): on update frames (every processed frame for the first
   `dense_frames`, then every `sparse_every`), a confident (s_conf >= admit_conf), verified
   (v >= admit_verify, when the ranking score computes v), sharp (not blur-flagged) result is
   admitted to both banks and both learners take N_update iterations.
   The global s_conf is the mean s_conf of the last `revert_window` processed frames; when it
   falls below `revert_conf` updates halt and both memories revert to the query-only state; they
   resume once the global s_conf is back at or above `revert_conf`.

Features are centred on the query frame's per-channel mean (`schedule.center_features`; optionally
also divided by its per-channel std), then scaled by one constant per query (1 / RMS cell norm of the
query frame), so filter responses are comparable across frames. Centring keeps the linear AMM / GLM
filters (learned from zero in a few steepest-descent steps, i.e. close to matched filters) from
answering to feature energy (texture, saturated colour) instead of to the target.
Timings are CPU seconds (time.process_time) per stage.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.checkpoint import load_weights, resolve_checkpoint
from eagle_cli.model.features import ClipFeatures, aligned_batches, frames_to_tensor
from eagle_cli.model.fusion import (
    FrameOutput,
    LearnedFusion,
    candidate_peaks,
    mask_from_probability,
    upsample_cells_to_pixels,
    weight_free_fusion,
)
from eagle_cli.model.interfaces import Backbone, LocalizationResult, ProgressFn, QueryInput
from eagle_cli.model.learned import EagleWeights
from eagle_cli.model.memories.amm import AppearanceModel, augment_query
from eagle_cli.model.memories.bank import admits, mask_bbox
from eagle_cli.model.memories.glm import GLMResponse, LocalisationModel, target_size_cells
from eagle_cli.model.memories.label_encoder import WeightFreeWeightEncoder
from eagle_cli.model.query_match import QueryMatcher, pick_confident_frames, self_template_presence
from eagle_cli.model.verify import crop_patch, verify_detection

MaskFn = Callable[[np.ndarray, np.ndarray, object], np.ndarray]
# (frames scanned so far in scan order, their presence values) -> True to end the scan there
StopFn = Callable[[list[int], np.ndarray], bool]


def is_update_frame(k: int, dense_frames: int, sparse_every: int) -> bool:
    """k-th processed frame (0-based): every frame for the first `dense_frames`, then every `sparse_every`
    (the first sparse update comes `sparse_every` frames after the last dense one)."""
    if k < dense_frames:
        return True
    return (k - (dense_frames - 1)) % max(1, sparse_every) == 0


@dataclass
class TrackerState:
    """What changes while scanning one query."""

    amm: AppearanceModel
    glm: LocalisationModel
    feat_scale: float
    feat_mean: torch.Tensor | None  # (C,) subtracted from every frame's features
    feat_std: torch.Tensor | None  # (C,) then divided
    valid_rect: tuple[float, float, float, float]
    window: deque = field(default_factory=deque)
    halted: bool = False
    processed: int = 0
    updates: int = 0
    reverts: int = 0
    query_wh: np.ndarray | None = None  # (2,) query mask box width, height (letterboxed pixels)
    query_patch: np.ndarray | None = None  # (h, w, 3) float32 crop-box pixels of the crop frame


@dataclass
class FrameStep:
    """One frame through both memories and the fusion (`EagleLocalizer.step`), on the native cell grid."""

    amm_out: torch.Tensor  # (B, D, H, W) A_sigma(F); with the weight-free fusion only channel 0, (B, 1, H, W)
    glm: GLMResponse  # the GLM's best-scale response
    logits: torch.Tensor | None  # (B, H, W) the learned decoder's logits; None with the weight-free fusion
    p: torch.Tensor  # (B, H, W) fused foreground probability in [0, 1]


def normalise_features(
    f: torch.Tensor, scale: float, mean: torch.Tensor | None, std: torch.Tensor | None
) -> torch.Tensor:
    """(n, C, h, w) raw features -> ((f - mean) / std) * scale with per-channel (C,) mean and std."""
    if mean is not None:
        f = f - mean[None, :, None, None]
    if std is not None:
        f = f / std[None, :, None, None]
    return f * scale


class EagleLocalizer:
    """interfaces.Localizer for EAGLE. `backbone` defaults to build_backbone(cfg.backbone); `initial_mask_fn`
    (crop_frame (S,S,3), crop_box (4,), cfg.mask) -> (S,S) mask defaults to initial_query_mask (`initialize`
    also takes the mask itself, as training does with the reference frame's ground truth).

    Per frame, inference (`localize` -> `track`) and training (`train.episode`) run the same forward pass:
    `memory_features` (raw backbone features -> what the memories read) then `step` (A_sigma(F), the GLM
    response, the fused logits and p)."""

    def __init__(
        self,
        cfg: EagleConfig,
        backbone: Backbone | None = None,
        *,
        initial_mask_fn: MaskFn | None = None,
    ) -> None:
        self.cfg = cfg
        from eagle_cli.model.backbones import presence_extra_taps

        extra = presence_extra_taps(cfg)
        if backbone is None:
            from eagle_cli.model.backbones import build_backbone

            backbone = build_backbone(cfg.backbone, extra)
        if extra is not None and "extra" not in getattr(backbone, "output_names", ("main",)):
            raise InputError(
                f"fusion.presence_taps={extra!r}: the backbone given has no second output; build it with "
                "build_backbone(cfg.backbone, presence_extra_taps(cfg))"
            )
        self.backbone = backbone
        # the backbone output the presence curve matches, and its pixels per cell
        self.presence_output = "main" if extra is None else "extra"
        self.presence_stride = int(backbone.stride if extra is None else backbone.extra_stride)  # type: ignore[attr-defined]
        self.clip_features = ClipFeatures(
            backbone, cfg.schedule.batch_frames, cfg.runner.feature_cache_mb * 2**20,
            cfg.backbone.feature_dtype,
        )
        if initial_mask_fn is None:
            from eagle_cli.model.initial_mask import initial_query_mask

            initial_mask_fn = initial_query_mask
        self.initial_mask_fn = initial_mask_fn
        self.weights: EagleWeights | None = None
        self.learned_fusion: LearnedFusion | None = None
        self.differentiable = False  # training: memories keep the autograd graph (`attach_weights`)
        ckpt = resolve_checkpoint(cfg.fusion.checkpoint)
        if ckpt is not None:
            self.attach_weights(load_weights(ckpt, cfg))
        self.state: TrackerState | None = None
        self.debug: list[dict] | None = None  # per-frame diagnostics when set to a list
        self.update_times = {"amm": 0.0, "glm": 0.0}

    def attach_weights(self, weights: EagleWeights | None, differentiable: bool = False) -> None:
        """Use the learned P, W, GLM labels, regularisations, kappa and decoder (None: weight-free)."""
        self.weights = weights
        self.learned_fusion = None if weights is None else weights.fusion
        self.differentiable = differentiable

    def _memories(self, stride: int) -> tuple[AppearanceModel, LocalisationModel]:
        cfg, w = self.cfg, self.weights
        if w is None:
            return AppearanceModel(cfg.amm), LocalisationModel(cfg.glm, stride)
        d = cfg.amm.label_dim
        # ablations with the trained model: 'w/o P' = the mask itself on all D channels, 'w/o W' = W = 1
        label_enc = w.label_encoder if cfg.amm.use_modulator else (lambda m: m.expand(-1, d, -1, -1).clone())
        weight_enc = w.weight_encoder if cfg.amm.use_reweighting else WeightFreeWeightEncoder(False)
        amm = AppearanceModel(cfg.amm, label_enc, weight_enc)
        glm = LocalisationModel(cfg.glm, stride, w.glm_label)
        amm.differentiable = glm.differentiable = self.differentiable
        glm.monotone = False
        if self.differentiable:
            amm.reg_delta, glm.reg_lambda = w.reg_delta(), w.reg_lambda()
        else:
            amm.reg_delta, glm.reg_lambda = float(w.reg_delta()), float(w.reg_lambda())
        return amm, glm

    # -- features ----------------------------------------------------------------------------
    @torch.no_grad()
    def features(
        self,
        frames: np.ndarray,
        scale: float = 1.0,
        mean: torch.Tensor | None = None,
        std: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(n, S, S, 3) uint8 -> (n, C, S/stride, S/stride) float32: ((F - mean) / std) * scale."""
        return normalise_features(self.backbone(frames_to_tensor(frames)).float().cpu(), scale, mean, std)

    def adapt_features(self, feats: torch.Tensor) -> torch.Tensor:
        """(n, C, h, w) normalised features -> what both memories read: the learned adapter's output when
        the attached weights have one, else the features themselves."""
        return feats if self.weights is None else self.weights.adapt(feats)

    def memory_features(self, raw: torch.Tensor) -> torch.Tensor:
        """(n, C, h, w) raw backbone features of frames of the current query (`initialize` first) -> what
        both memories read: normalised with the query frame's statistics (`normalise_features`), then
        adapted (`adapt_features`). Differentiable unless called under no_grad."""
        st = self.state
        assert st is not None, "initialize first"
        return self.adapt_features(normalise_features(raw, st.feat_scale, st.feat_mean, st.feat_std))

    # -- initialize --------------------------------------------------------------------------
    def initialize(self, query: QueryInput, initial_mask: np.ndarray | None = None) -> TrackerState:
        """Build both memories from the query: `initial_mask` (S, S) in [0, 1] on the letterboxed crop
        frame, or, when None, the mask `initial_mask_fn` cuts from the crop box. In the autograd graph
        when the attached weights are differentiable (`attach_weights`)."""
        with torch.set_grad_enabled(self.differentiable):
            return self._initialize(query, initial_mask)

    def _initialize(self, query: QueryInput, initial_mask: np.ndarray | None) -> TrackerState:
        cfg = self.cfg
        stride = self.backbone.stride
        if initial_mask is None:
            initial_mask = self.initial_mask_fn(query.crop_frame, query.crop_box, cfg.mask)
        mask = np.asarray(initial_mask, np.float32)
        x1, y1, x2, y2 = query.crop_box
        box_area = max(1.0, (x2 - x1) * (y2 - y1))
        if float((mask > 0.5).sum()) < cfg.amm.min_mask_fraction * box_area:
            # degenerate segmentation (GrabCut on tiny crops): fall back to the crop box itself
            mask = np.zeros(query.crop_frame.shape[:2], np.float32)
            bx1, by1 = int(np.floor(max(0.0, x1))), int(np.floor(max(0.0, y1)))
            bx2, by2 = int(np.ceil(x2)), int(np.ceil(y2))
            mask[by1 : max(by1 + 1, by2), bx1 : max(bx1 + 1, bx2)] = 1.0
        pairs = [(query.crop_frame, mask)]
        if cfg.amm.augment_query and cfg.amm.n_augment > 0:
            pairs += augment_query(query.crop_frame, mask, cfg.amm, np.random.default_rng(cfg.seed))
        feats = self.features(np.stack([p[0] for p in pairs]))
        feat_mean, feat_std = None, None
        if cfg.schedule.center_features:
            # per-channel mean of the query frame's valid area: a linear filter on non-negative features
            # otherwise answers to feature energy (texture, bright colour) rather than to the target
            lb0 = query.frames.letterbox
            ys = slice(int(lb0.pad_y // stride), int(np.ceil((lb0.pad_y + lb0.new_h) / stride)))
            xs = slice(int(lb0.pad_x // stride), int(np.ceil((lb0.pad_x + lb0.new_w) / stride)))
            valid_feats = feats[0, :, ys, xs]
            feat_mean = valid_feats.mean(dim=(-2, -1))
            feats = feats - feat_mean[None, :, None, None]
            if cfg.schedule.standardize_features:
                # equal say for every channel (the 11 colour channels against the 31 HOG ones)
                feat_std = valid_feats.std(dim=(-2, -1)).clamp(min=1e-3)
                feats = feats / feat_std[None, :, None, None]
        feat_scale = float(1.0 / torch.sqrt((feats[0] ** 2).sum(0).mean()).clamp(min=1e-6))
        feats = self.adapt_features(feats * feat_scale)
        lb = query.frames.letterbox
        valid = (float(lb.pad_x), float(lb.pad_y), float(lb.pad_x + lb.new_w), float(lb.pad_y + lb.new_h))
        amm, glm = self._memories(stride)
        amm_samples, glm_samples = [], []
        for f, (_, m) in zip(feats, pairs, strict=True):
            a = amm.make_sample(f, m, stride, valid)
            g = glm.make_sample(f, m, static=True)
            if a is not None and g is not None:
                amm_samples.append(a)
                glm_samples.append(g)
        amm.set_query(amm_samples)
        box = mask_bbox(mask)
        assert box is not None
        glm.set_query(glm_samples, target_size_cells(box, stride))
        window: deque = deque(maxlen=max(1, cfg.schedule.revert_window))
        self.state = TrackerState(amm, glm, feat_scale, feat_mean, feat_std, valid, window)
        self.state.query_wh = np.array([box[2] - box[0], box[3] - box[1]], dtype=np.float64)
        self.state.query_patch = crop_patch(query.crop_frame, query.crop_box)
        return self.state

    @torch.no_grad()
    def presence_matcher(self, query: QueryInput) -> QueryMatcher:
        """The visual crop's template on the presence curve's features (`presence_output`): the crop frame
        through the backbone alone (a batch of one), as `QueryMatcher.from_query` does for the main output."""
        if self.presence_output == "main":
            return QueryMatcher.from_query(self.backbone, query, self.cfg.template)
        f0 = self.backbone.outputs(frames_to_tensor(query.crop_frame[None]))[self.presence_output]  # type: ignore[attr-defined]
        return QueryMatcher.from_features(f0.float().cpu()[0], query.frames.letterbox, query.crop_box,
                                          self.presence_stride, self.cfg.template)

    def self_template_presence(
        self, query: QueryInput, order: list[int], presence: np.ndarray, boxes: np.ndarray
    ) -> np.ndarray:
        """The presence curve (n,) in scan order with templates cut from the query's own frames: the
        `fusion.presence_self_templates` best-matching frames (query_match.pick_confident_frames), each
        frame's features at its matched box (letterboxed pixels, `boxes` (n, 4)) as one more QueryMatcher,
        every frame matched again (features from the clip's feature store) and the curves averaged."""
        fc = self.cfg.fusion
        picks = pick_confident_frames(presence, boxes, fc.presence_self_templates, fc.presence_self_gap)
        if not picks:
            return presence
        out, stride = self.presence_output, self.presence_stride
        lb = query.frames.letterbox
        extra_matchers = [
            QueryMatcher.from_features(self.clip_features.get(query.frames, [order[i]], out)[0].float().cpu(),
                                       lb, boxes[i], stride, self.cfg.template)
            for i in picks
        ]
        curves = np.zeros((len(extra_matchers), len(order)))
        start = 0
        for idx in aligned_batches(order, self.clip_features.block):
            raw = self.clip_features.get(query.frames, idx, out)
            for m, matcher in enumerate(extra_matchers):
                curves[m, start : start + len(idx)] = matcher.match(raw)[0]
            start += len(idx)
        return self_template_presence(presence, list(curves))

    def frame_score(self, frame: np.ndarray, out: FrameOutput) -> tuple[float, float]:
        """(ranking score, verification v) of one frame's output, per `cfg.fusion.score`
        (v is NaN when the score does not use it)."""
        fc = self.cfg.fusion
        if fc.score == "s_conf":
            return out.s_conf, float("nan")
        assert self.state is not None and self.state.query_patch is not None
        v = verify_detection(frame, out.box, self.state.query_patch, fc.verify_scales, fc.verify_search)
        if fc.score == "verify":
            return v, v
        return float(np.sqrt(max(out.s_conf, 0.0) * v)), v

    def _weight_free_p(self, amm: AppearanceModel, amm_out: torch.Tensor, resp: GLMResponse) -> torch.Tensor:
        """p_wf (B, H, W): the weight-free fusion of the AMM foreground and the calibrated GLM map."""
        fc = self.cfg.fusion
        a = amm.foreground(amm_out)
        return weight_free_fusion(a, resp.score, resp.size_cells, fc.mode, fc.glm_weight)

    def fused_logits(
        self, amm: AppearanceModel, glm: LocalisationModel, amm_out: torch.Tensor, resp: GLMResponse
    ) -> torch.Tensor | None:
        """The learned decoder's logits (B, H, W) on the cell grid, or None for the weight-free fusion."""
        if self.learned_fusion is None:
            return None
        base = self._weight_free_p(amm, amm_out, resp) if self.learned_fusion.residual else None
        return self.learned_fusion.logits(amm_out, resp.raw / glm.h_ref, base)

    # -- one frame ---------------------------------------------------------------------------
    def step(
        self,
        feat: torch.Tensor,
        *,
        scales: tuple[float, ...] | None = None,
        timings: dict[str, float] | None = None,
    ) -> FrameStep:
        """The per-frame forward pass, shared by inference (`track`) and training (`train.episode`).

        feat (B, C, H, W): frames' features as the memories read them (`memory_features`) -> FrameStep:
        A_sigma(F), the GLM's response over `scales` (None: cfg.glm.scales, the scale pyramid), the learned
        decoder's logits (None with the weight-free fusion) and p in [0, 1] on the cell grid (sigmoid of
        the logits, or the weight-free fusion). Changes no state; differentiable (the memories' unrolled
        filters, the attached weights) unless called under no_grad. `timings` (CPU seconds) gains 'amm',
        'glm' and 'fusion'."""
        st = self.state
        assert st is not None, "initialize first"
        t0 = time.process_time()
        # the weight-free fusion reads channel 0 alone: the other D - 1 are not computed then
        amm_out = st.amm.apply(feat) if self.learned_fusion is not None else st.amm.apply_readout(feat)
        t1 = time.process_time()
        resp = st.glm.respond(feat, scales)
        t2 = time.process_time()
        logits = self.fused_logits(st.amm, st.glm, amm_out, resp)
        p = torch.sigmoid(logits) if logits is not None else self._weight_free_p(st.amm, amm_out, resp)
        if timings is not None:
            for k, dt in (("amm", t1 - t0), ("glm", t2 - t1), ("fusion", time.process_time() - t2)):
                timings[k] = timings.get(k, 0.0) + dt
        return FrameStep(amm_out, resp, logits, p)

    # -- track one frame ---------------------------------------------------------------------
    @torch.no_grad()
    def track(self, feat: torch.Tensor, timings: dict[str, float]) -> tuple[list[FrameOutput], float]:
        """feat (1, C, H, W) scaled features -> (candidate frame outputs, strongest first; calibrated
        GLM peak). One candidate per distinct mask component around the `fusion.candidates` strongest
        local maxima of p (one output, possibly empty, when there is no maximum)."""
        st = self.state
        assert st is not None
        cfg = self.cfg
        fc = cfg.fusion
        stride = self.backbone.stride
        fs = self.step(feat, timings=timings)
        amm_out, resp = fs.amm_out, fs.glm
        t2 = time.process_time()
        p_cells = fs.p[0]
        size = feat.shape[-1] * stride
        p_np = p_cells.numpy()
        prob = upsample_cells_to_pixels(p_np, stride, size)
        t3 = time.process_time()
        score = resp.score[0]
        iy, ix = divmod(int(torch.argmax(score)), score.shape[-1])
        half = 0.5 * float(resp.size_cells[0]) * stride
        cx, cy = (ix + 0.5) * stride, (iy + 0.5) * stride
        glm_box = np.array([cx - half, cy - half, cx + half, cy + half]) if fc.merge_glm_box else None
        expected = None if st.query_wh is None else st.query_wh / float(resp.scale[0])

        def output(peak_yx: tuple[int, int] | None) -> FrameOutput:
            return mask_from_probability(
                prob,
                fc.mask_threshold,
                cfg.fusion.lam,
                glm_box,
                fc.relative_threshold,
                fc.min_peak,
                expected,
                fc.window_factor,
                fc.spread_factor,
                peak_yx,
            )

        outs: list[FrameOutput] = []
        if fc.candidates > 1:
            last = size - 1
            for r, c in candidate_peaks(p_np, fc.candidates, fc.candidate_nms, fc.min_peak):
                yx = (min(int((r + 0.5) * stride), last), min(int((c + 0.5) * stride), last))
                if any(o.mask[yx] for o in outs):
                    continue  # same component as a stronger candidate
                outs.append(output(yx))
        if not outs:
            outs.append(output(None))
        if self.debug is not None:
            a_dbg = st.amm.foreground(amm_out)[0]
            self.debug.append(
                dict(
                    glm_peak=float(resp.peak[0]),
                    glm_raw=float(resp.raw_peak[0]) / st.glm.h_ref,
                    rho=float(resp.scale[0]),
                    amm_max=float(a_dbg.max()),
                    p_max=float(p_cells.max()),
                    glm_xy=(cx, cy),
                )
            )
        if float(resp.size_cells[0]) < fc.small_box_cells and st.query_wh is not None:
            # tiny target (a cell or two): the upsampled cell map cannot give its extent; use the
            # query box scaled by the GLM's scale estimate, centred on the mask centroid
            w, h = st.query_wh / float(resp.scale[0])
            for out in outs:
                if np.isfinite(out.box).all():
                    mx, my = out.center
                    out.box = np.array([mx - w / 2, my - h / 2, mx + w / 2, my + h / 2])
        t4 = time.process_time()
        for k, dt in (("fusion", t3 - t2), ("mask_box", t4 - t3)):  # step() timed amm, glm and its fusion
            timings[k] = timings.get(k, 0.0) + dt
        return outs, float(resp.peak[0])

    # -- online memory update ----------------------------------------------------------------
    @torch.no_grad()
    def update_memory(
        self, feat: torch.Tensor, out: FrameOutput, frame: int, blurred: bool, verify: float = float("nan")
    ) -> bool:
        """Apply the online schedule after one processed frame; True when the memories were updated.
        `verify`: the frame's verification score (NaN = not computed; then `amm.admit_verify` is ignored)."""
        st = self.state
        assert st is not None
        sch = self.cfg.schedule
        k = st.processed
        st.processed += 1
        st.window.append(out.s_conf)
        global_conf = float(np.mean(st.window))
        if st.halted:
            if global_conf >= sch.revert_conf:
                st.halted = False
        elif len(st.window) == st.window.maxlen and global_conf < sch.revert_conf:
            st.halted = True
            st.reverts += 1
            st.amm.revert()
            st.glm.revert()
            return False
        if st.halted or not is_update_frame(k, sch.dense_frames, sch.sparse_every):
            return False
        if not admits(out.s_conf, blurred, self.cfg.amm.admit_conf) or not np.isfinite(out.box).all():
            return False
        if np.isfinite(verify) and verify < self.cfg.amm.admit_verify:
            return False
        mask = out.mask.astype(np.float32)
        stride = self.backbone.stride
        a = st.amm.make_sample(feat[0], mask, stride, st.valid_rect)
        g = st.glm.make_sample(feat[0], mask, static=False)
        if a is None or g is None:
            return False
        st.amm.admit(a, frame)
        st.glm.admit(g, frame)
        t0 = time.process_time()
        st.amm.update()
        t1 = time.process_time()
        st.glm.update()
        self.update_times["amm"] += t1 - t0
        self.update_times["glm"] += time.process_time() - t1
        st.updates += 1
        return True

    # -- whole query -------------------------------------------------------------------------
    def localize(
        self, query: QueryInput, progress: ProgressFn | None = None, stop: StopFn | None = None
    ) -> LocalizationResult:
        """Scan the search window; a scan with no detection in any frame (the calibrated GLM map
        never cleared `glm.response_floor`) is run once more with `glm.rescan_floor`
        (timings["rescan"] = 1, timings["total"] covers both scans). `stop` (with a presence curve only)
        is asked after each batch whether the scan may end there (`schedule.early_stop`); the result then
        holds the frames scanned (timings["early_stop"] = 1)."""
        res = self._scan(query, progress, stop)
        glm_cfg = self.cfg.glm
        res.timings["rescan"] = 0.0
        found_any = bool(np.isfinite(res.boxes).any())
        if glm_cfg.rescan_floor >= glm_cfg.response_floor or found_any or not res.frames.size:
            return res
        base = self.cfg
        self.cfg = base.model_copy(
            update={"glm": glm_cfg.model_copy(update={"response_floor": glm_cfg.rescan_floor})}
        )
        try:
            again = self._scan(query, None, stop)  # the frames were already counted in the progress
        finally:
            self.cfg = base
        again.timings["rescan"] = 1.0
        again.timings["total"] += res.timings["total"]
        return again

    def _scan(self, query: QueryInput, progress: ProgressFn | None, stop: StopFn | None = None
              ) -> LocalizationResult:
        cfg = self.cfg
        timings: dict[str, float] = {}
        self.update_times = {"amm": 0.0, "glm": 0.0}
        t0 = time.process_time()
        st = self.initialize(query)
        timings["init"] = time.process_time() - t0
        matcher: QueryMatcher | None = None
        if cfg.fusion.presence == "query_match":
            tp = time.process_time()
            matcher = self.presence_matcher(query)
            timings["presence"] = time.process_time() - tp
        order = list(range(query.query_frame))
        if cfg.schedule.scan == "backward":
            order.reverse()
        n = len(order)
        boxes = np.full((n, 4), np.nan)
        centers = np.full((n, 2), np.nan)
        scores, s_conf, verify, p_av, p_lam, p_max = (np.zeros(n) for _ in range(6))
        presence = None if matcher is None else np.zeros(n)
        presence_boxes = np.full((n, 4), np.nan)
        blur = np.asarray(query.frames.blur_flags, bool)
        start = 0
        # batches inside aligned blocks: a block's features are computed once per clip (ClipFeatures)
        for idx in aligned_batches(order, self.clip_features.block):
            t = time.process_time()
            imgs = query.frames.frames(idx)
            t1 = time.process_time()
            raw = self.clip_features.get(query.frames, idx)
            with torch.no_grad():
                feats = self.memory_features(raw)
            t2 = time.process_time()
            timings["read"] = timings.get("read", 0.0) + t1 - t
            timings["backbone"] = timings.get("backbone", 0.0) + t2 - t1
            if matcher is not None and presence is not None:
                # the feature template's score on the same raw features (model/query_match.py)
                sl = slice(start, start + len(idx))
                raw_p = raw if self.presence_output == "main" else self.clip_features.get(
                    query.frames, idx, self.presence_output)
                presence[sl], presence_boxes[sl] = matcher.match(raw_p)
                timings["presence"] += time.process_time() - t2
            for j, fno in enumerate(idx):
                i = start + j
                outs, peak = self.track(feats[j : j + 1], timings)
                st.glm.record(peak)
                tv = time.process_time()
                # the candidate the ranking score likes best is the frame's detection
                scored = [self.frame_score(imgs[j], o) for o in outs]
                best = max(range(len(outs)), key=lambda c: scored[c][0])
                out = outs[best]
                scores[i], verify[i] = scored[best]
                timings["verify"] = timings.get("verify", 0.0) + time.process_time() - tv
                boxes[i], centers[i] = out.box, out.center
                s_conf[i], p_av[i], p_lam[i], p_max[i] = out.s_conf, out.p_av, out.p_lambda, out.p_max
                t3 = time.process_time()
                blurred = bool(blur[fno]) if fno < blur.size else False
                self.update_memory(feats[j : j + 1], out, fno, blurred, float(verify[i]))
                timings["update"] = timings.get("update", 0.0) + time.process_time() - t3
            start += len(idx)
            if progress is not None:
                progress(len(idx))
            if stop is not None and presence is not None and stop(order[:start], presence[:start]):
                break
        timings["early_stop"] = float(start < n)
        if start < n:  # stopped early: keep the frames scanned
            n, order = start, order[:start]
            boxes, centers, presence_boxes = boxes[:n], centers[:n], presence_boxes[:n]
            scores, s_conf, verify, p_av, p_lam, p_max = (a[:n] for a in (scores, s_conf, verify, p_av, p_lam,
                                                                          p_max))
            presence = None if presence is None else presence[:n]
        if matcher is not None and presence is not None and cfg.fusion.presence_self_templates > 0:
            tp = time.process_time()
            presence = self.self_template_presence(query, order, presence, presence_boxes)
            timings["presence"] += time.process_time() - tp
        timings["update_amm"] = self.update_times["amm"]
        timings["update_glm"] = self.update_times["glm"]
        timings["total"] = time.process_time() - t0
        timings["frames"] = float(n)
        timings["updates"] = float(st.updates)
        timings["reverts"] = float(st.reverts)
        sort = np.argsort(np.asarray(order, dtype=np.int64), kind="stable")
        return LocalizationResult(
            frames=np.asarray(order, dtype=np.int64)[sort],
            scores=scores[sort],
            boxes=boxes[sort],
            centers=centers[sort],
            p_av=p_av[sort],
            p_lambda=p_lam[sort],
            p_max=p_max[sort],
            timings=timings,
            s_conf=s_conf[sort],
            verify=verify[sort],
            presence=None if presence is None else presence[sort],
        )
