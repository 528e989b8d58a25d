"""Query workers of `eagle predict vq2d`: build the localizer, localize queries, write their records.

A `QueryWorker` runs in the calling process (`--workers 1`), in each process of a local pool
(`init_pool_worker`, then `run_query_in_pool_worker` per query and `features_in_pool_worker` per chunk of
a clip's feature blocks; with `runner.feature_store` "memory", `run_clip_in_pool_worker` per clip, so its
queries share the in-memory features) or in a Ray task (`run_clip_task`).

With the disk feature store (model/feature_store.py, `PRED.json.features/`) the pool first computes each
clip's backbone features in chunks spread over all workers (`feature_tasks`), then runs that clip's
queries one per worker, reading them: every core is busy on one long clip, and a block is computed once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from eagle_cli.config import EagleConfig
from eagle_cli.model.feature_store import DiskFeatureStore
from eagle_cli.model.interfaces import Localizer
from eagle_cli.preprocess.cache import ClipCache
from eagle_cli.scale.executor import fault_point
from eagle_cli.utils.io import atomic_write_json
from eagle_cli.utils.pools import ignore_sigint
from eagle_cli.vq2d.postprocess import early_stop_fn
from eagle_cli.vq2d.queries import QuerySpec, build_query
from eagle_cli.vq2d.records import INPUTS_FIELD, load_record, make_record, query_inputs_hash, record_path


def make_localizer(cfg: EagleConfig) -> Localizer:
    """EAGLE or the template baseline (imported lazily: the template needs no torch model)."""
    if cfg.method == "template" and cfg.template.features == "backbone":
        from eagle_cli.baselines.feature_template import FeatureTemplateLocalizer

        return FeatureTemplateLocalizer(cfg)
    if cfg.method == "template":
        from eagle_cli.baselines.template import TemplateLocalizer

        return TemplateLocalizer(cfg)
    from eagle_cli.model.backbones import build_backbone, presence_extra_taps
    from eagle_cli.model.localizer import EagleLocalizer

    return EagleLocalizer(cfg, build_backbone(cfg.backbone, presence_extra_taps(cfg)))


def feature_store_root(out: Path) -> Path:
    """Where a run's disk feature store lives: next to its records, `PRED.json.features/`."""
    return Path(f"{out}.features")


def feature_store_for(cfg: EagleConfig, out: Path) -> DiskFeatureStore | None:
    """The run's disk feature store (None with `runner.feature_store` "memory")."""
    if cfg.runner.feature_store != "disk":
        return None
    from eagle_cli.model.backbones import presence_extra_taps

    key = cfg.backbone.model_dump(mode="json")
    extra = presence_extra_taps(cfg)
    if extra is not None:  # the key names all a block depends on: here also the second output's taps
        key["extra_taps"] = extra
    return DiskFeatureStore(feature_store_root(out), key)


class QueryWorker:
    """Runs queries one by one: opens clip caches (one kept open), localizes, writes the record."""

    def __init__(self, cfg: EagleConfig, cache_dir: Path, out: Path, chash: str, source: str) -> None:
        self.cfg, self.cache_dir, self.out, self.chash, self.source = cfg, cache_dir, out, chash, source
        self.localizer = make_localizer(cfg)
        self.store = feature_store_for(cfg, out)
        clip_features = getattr(self.localizer, "clip_features", None)
        if clip_features is not None and self.store is not None:
            clip_features.store = self.store
        self._cache: tuple[str, Any] | None = None

    def _open(self, clip_uid: str) -> Any:
        if self._cache is None or self._cache[0] != clip_uid:

            if self._cache is not None and hasattr(self._cache[1], "close"):
                self._cache[1].close()
            self._cache = (clip_uid, ClipCache.open(self.cache_dir, clip_uid))
        return self._cache[1]

    def features(self, clip_uid: str, blocks: list[int]) -> int:
        """Compute and store the clip's feature blocks `blocks` (disk store only); returns frames computed."""
        clip_features = getattr(self.localizer, "clip_features", None)
        if clip_features is None or self.store is None:
            return 0
        return int(clip_features.ensure(self._open(clip_uid), blocks))

    def run(self, spec: QuerySpec, progress: Callable[[int], None] | None = None) -> tuple[str, int, float]:
        """Localize one query and write its record; returns (key, processed frames, wall seconds)."""
        w0, c0 = time.perf_counter(), time.process_time()
        cache = self._open(spec.clip_uid)
        query = build_query(spec, cache, self.source)
        t_setup = time.process_time() - c0
        stop = early_stop_fn(self.cfg.postprocess, self.cfg.schedule, spec)
        if stop is None:
            res = self.localizer.localize(query, progress)
        else:  # config checks admit early_stop with EAGLE's backward scan only (vq2d/checks.py)
            res = self.localizer.localize(query, progress, stop=stop)  # type: ignore[call-arg]
        rec = make_record(
            spec,
            res,
            cache.letterbox,
            self.cfg,
            self.chash,
            {
                "query_setup": t_setup,
                "total_cpu": time.process_time() - c0,
                "total_wall": time.perf_counter() - w0,
            },
        )
        rec[INPUTS_FIELD] = query_inputs_hash(spec, cache.fingerprint, self.chash)
        atomic_write_json(record_path(self.out, spec), rec)
        return spec.key, len(rec["frames"]), time.perf_counter() - w0


_POOL_WORKER: QueryWorker | None = None


def init_pool_worker(cfg_json: str, cache_dir: str, out: str, chash: str, source: str) -> None:
    import torch

    global _POOL_WORKER
    ignore_sigint()
    torch.set_num_threads(1)
    _POOL_WORKER = QueryWorker(
        EagleConfig.model_validate_json(cfg_json), Path(cache_dir), Path(out), chash, source
    )


def run_clip_in_pool_worker(specs: list[QuerySpec]) -> list[tuple[str, int, float]]:
    """All queries of one clip in one worker, so they share its in-memory features (model/features.py)."""
    assert _POOL_WORKER is not None
    return [_POOL_WORKER.run(spec) for spec in specs]


def run_query_in_pool_worker(spec: QuerySpec) -> list[tuple[str, int, float]]:
    """One query (disk feature store: its clip's features are shared through the store)."""
    assert _POOL_WORKER is not None
    return [_POOL_WORKER.run(spec)]


def features_in_pool_worker(clip_uid: str, blocks: list[int]) -> tuple[int, float]:
    """(frames computed, CPU seconds) of one chunk of a clip's feature blocks."""
    assert _POOL_WORKER is not None
    c0 = time.process_time()
    n = _POOL_WORKER.features(clip_uid, blocks)
    return n, time.process_time() - c0


def feature_tasks(specs: list[QuerySpec], block: int, chunk: int) -> list[tuple[str, list[int]]]:
    """(clip_uid, blocks) chunks of `chunk` aligned blocks covering every frame any of `specs` scans
    ([0, max query_frame) of each clip), newest frames first, as the backward scans read them."""
    top: dict[str, int] = {}
    for s in specs:
        top[s.clip_uid] = max(top.get(s.clip_uid, 0), max(0, int(s.query_frame)))
    out = []
    for uid, n in top.items():
        blocks = list(range((n + block - 1) // block))[::-1]
        out += [(uid, blocks[i : i + chunk]) for i in range(0, len(blocks), max(1, chunk))]
    return out


_TASK_WORKER: tuple[tuple[str, str, str], QueryWorker] | None = None


def run_clip_task(
    cfg_json: str,
    cache_dir: str,
    out: str,
    chash: str,
    source: str,
    specs: list[QuerySpec],
    inputs_hashes: list[str],
    threads: int,
) -> list[tuple[str, int, float]]:
    """One clip as a remote task (`--executor ray`): its queries that have no matching record yet.

    The localizer is built once per worker process and reused by the next clips of the same run. A
    retried task (its worker died) finds the records its first try wrote and does only the rest.
    """
    import torch


    global _TASK_WORKER
    key = (cfg_json, cache_dir, out)
    if _TASK_WORKER is None or _TASK_WORKER[0] != key:
        torch.set_num_threads(max(1, threads))
        _TASK_WORKER = (key, QueryWorker(EagleConfig.model_validate_json(cfg_json), Path(cache_dir),
                                         Path(out), chash, source))
    worker = _TASK_WORKER[1]
    done = []
    for spec, ih in zip(specs, inputs_hashes, strict=True):
        if load_record(record_path(worker.out, spec), chash, ih) is not None:
            continue
        done.append(worker.run(spec))
        fault_point("predict_after_query")
    if worker.store is not None and specs:
        worker.store.remove_clip(specs[0].clip_uid)  # the task holds every query of its clip
    return done


def group_by_clip(specs: list[QuerySpec]) -> list[list[QuerySpec]]:
    """Queries grouped by clip (each group in annotation order), largest total search window first, so
    that a pool of workers finishes at about the same time (longest-processing-time-first)."""
    groups: dict[str, list[QuerySpec]] = {}
    for s in specs:
        groups.setdefault(s.clip_uid, []).append(s)
    return sorted(groups.values(), key=lambda g: -sum(max(0, s.query_frame) for s in g))


def longest_first(group: list[QuerySpec]) -> list[QuerySpec]:
    """One clip's queries, longest search window first (ties in annotation order)."""
    return sorted(group, key=lambda s: -max(0, int(s.query_frame)))
