"""`--method template --backbone NAME`: the template baseline on the same backbone features as EAGLE.

What EAGLE adds (memories, fusion, verification) is measured against this: the visual crop's features,
matched by cosine correlation against every processed frame's features, multi-scale, with no memory.
The matching itself is `eagle_cli.model.query_match.QueryMatcher` (the template, its scales, the cosine
map, score and box; also EAGLE's presence curve, `fusion.presence = "query_match"`); this localizer runs it
over frames [0, query_frame) and reports its scores as the presence curve too. Features come from the
per-clip store, so queries of one clip share them. Boxes are xyxy letterboxed pixels; timings are CPU
seconds.
"""

from __future__ import annotations

import time

import numpy as np

from eagle_cli.baselines.template import box_only_result
from eagle_cli.config import EagleConfig
from eagle_cli.model.features import ClipFeatures, aligned_batches
from eagle_cli.model.interfaces import Backbone, LocalizationResult, ProgressFn, QueryInput
from eagle_cli.model.query_match import QueryMatcher


class FeatureTemplateLocalizer:
    """api.Localizer: multi-scale cosine template matching on backbone features."""

    def __init__(self, cfg: EagleConfig, backbone: Backbone | None = None) -> None:
        self.cfg = cfg
        if backbone is None:
            from eagle_cli.model.backbones import build_backbone

            backbone = build_backbone(cfg.backbone)
        self.backbone = backbone
        mb = cfg.runner.feature_cache_mb
        self.clip_features = ClipFeatures(
            backbone, cfg.schedule.batch_frames, mb * 2**20, cfg.backbone.feature_dtype
        )

    def matcher(self, query: QueryInput) -> QueryMatcher:
        """The query's templates (QueryMatcher.from_query with `cfg.template`)."""
        return QueryMatcher.from_query(self.backbone, query, self.cfg.template)

    def localize(self, query: QueryInput, progress: ProgressFn | None = None) -> LocalizationResult:
        t0 = time.process_time()
        matcher = self.matcher(query)
        n = max(0, min(int(query.query_frame), int(query.frames.num_frames)))
        scores = np.zeros(n)
        boxes = np.full((n, 4), np.nan)
        timings = {"template_init": time.process_time() - t0, "backbone": 0.0, "match": 0.0}
        for idx in aligned_batches(list(range(n)), self.clip_features.block):
            t1 = time.process_time()
            feats, st = matcher.resample(self.clip_features.get(query.frames, idx))
            timings["backbone"] += time.process_time() - t1
            t1 = time.process_time()
            scores[idx], boxes[idx] = matcher.match_resampled(feats, st)
            timings["match"] += time.process_time() - t1
            if progress is not None:
                progress(len(idx))
        return box_only_result(scores, boxes, timings, presence=scores.copy())
