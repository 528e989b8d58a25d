"""`--shard I/N`: a deterministic partition of an annotation file's clips into N shards.

One partition serves every stage (`eagle preprocess`, `eagle predict vq2d`, `eagle predict vq3d`), so a
Slurm array task that preprocesses shard I and then predicts shard I finds every clip it needs.

- The unit is the clip (its queries share the clip's frame cache and backbone features).
- The weight of a clip is its frame count on the annotation timeline: the frames that `eagle preprocess`
  decodes and the longest search window of its queries, max over its valid query sets of
  (query_frame, response-track frames + 1, visual-crop frame + 1); at least 1.
- Greedy longest-processing-time-first: clips in order of (weight descending, clip_uid), each to the
  shard with the least weight so far (ties: the lower shard index). The result depends only on the
  set of (clip_uid, weight) pairs, never on the order of videos or clips in the file, so reordering the
  annotation file changes nothing.
- Shards are numbered 0..N-1 (Slurm: `--shard $SLURM_ARRAY_TASK_ID/N` with `--array=0-(N-1)`).
"""

from __future__ import annotations

import heapq
import re
from dataclasses import dataclass
from typing import Any

from eagle_cli.errors import InputError

_SHARD = re.compile(r"^\s*([0-9]+)\s*/\s*([0-9]+)\s*$")
# the partition keeps one heap entry per shard: a bound keeps a typo (0/200000000) from eating the memory
MAX_SHARDS = 100_000


@dataclass(frozen=True)
class Shard:
    index: int  # 0-based
    count: int

    def __str__(self) -> str:
        return f"{self.index}/{self.count}"

    def to_dict(self) -> dict[str, int]:
        return {"index": self.index, "count": self.count}

    def file_name(self, name: str) -> str:
        """`pred.json` -> `pred.shard-I-of-N.json`: a shard's own file beside a shared one."""
        return shard_file_name(name, self.index, self.count)


def shard_file_name(name: str, index: int | str, count: int) -> str:
    """`pred.json` -> `pred.shard-<index>-of-<count>.json` (index "*": the glob of all the shards)."""
    stem, dot, ext = name.rpartition(".")
    tag = f"shard-{index}-of-{count}"
    return f"{stem}.{tag}.{ext}" if dot and stem else f"{name}.{tag}"


def parse_shard(text: str | None, option: str = "--shard") -> Shard | None:
    """'I/N' -> Shard(I, N) with 0 <= I < N <= MAX_SHARDS; None -> None."""
    if text is None:
        return None
    m = _SHARD.match(str(text)) if len(str(text)) <= 40 else None
    if not m:
        raise InputError(f"{option} {str(text)[:40]!r}: expected I/N, e.g. 0/8 (shards are numbered 0..N-1)")
    i, n = int(m.group(1)), int(m.group(2))
    if n < 1 or not 0 <= i < n:
        raise InputError(f"{option} {text!r}: expected 0 <= I < N and N >= 1, found I={i}, N={n}")
    if n > MAX_SHARDS:
        raise InputError(f"{option} {text!r}: expected at most N = {MAX_SHARDS} shards, found N={n}")
    return Shard(i, n)


def clip_weights(annotations: dict[str, Any]) -> dict[str, int]:
    """clip_uid -> frame count of the clip's valid query sets (see the module docstring)."""
    out: dict[str, int] = {}
    for video in annotations.get("videos") or []:
        for clip in (video or {}).get("clips") or []:
            uid = (clip or {}).get("clip_uid")
            if uid is None:
                continue
            w = 1
            for ann in clip.get("annotations") or []:
                for qs in ((ann or {}).get("query_sets") or {}).values():
                    if not isinstance(qs, dict) or not qs.get("is_valid", False):
                        continue
                    w = max(w, _int(qs.get("query_frame")))
                    w = max(w, _int((qs.get("visual_crop") or {}).get("frame_number")) + 1)
                    for b in qs.get("response_track") or []:
                        w = max(w, _int((b or {}).get("frame_number")) + 1)
            out[str(uid)] = max(out.get(str(uid), 1), w)
    return out


def _int(v: Any) -> int:
    return int(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else 0


def partition(weights: dict[str, int], count: int) -> list[list[str]]:
    """N lists of clip_uids (each sorted), balanced by total weight (greedy LPT, deterministic)."""
    if count < 1:
        raise InputError(f"shard count {count}: expected at least 1")
    heap = [(0, k) for k in range(count)]
    shards: list[list[str]] = [[] for _ in range(count)]
    for uid, w in sorted(weights.items(), key=lambda kv: (-kv[1], kv[0])):
        load, k = heapq.heappop(heap)
        shards[k].append(uid)
        heapq.heappush(heap, (load + w, k))
    return [sorted(s) for s in shards]


def shard_clips(annotations: dict[str, Any], shard: Shard) -> set[str]:
    """The clip_uids of `shard` for this annotation file."""
    return set(partition(clip_weights(annotations), shard.count)[shard.index])


def shard_of_clips(annotations: dict[str, Any], count: int) -> dict[str, int]:
    """clip_uid -> shard index, for all clips of the file."""
    return {u: k for k, uids in enumerate(partition(clip_weights(annotations), count)) for u in uids}
