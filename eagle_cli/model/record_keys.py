"""Resume keys of the per-query records of `eagle predict vq2d`.

A record may be reused only if it was computed from the same inputs: the query's own annotation
fields, the identity of its clip's frame cache (the fingerprint `eagle preprocess` stores in
meta.json) and the config hash. The key of those three is stored in the record as `inputs_hash`.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

INPUTS_FIELD = "inputs_hash"


def query_inputs_hash(spec: Any, cache_fingerprint: str, chash: str) -> str:
    """sha256 (16 hex digits) of what a query's record depends on. `spec` is a runner.QuerySpec."""
    data = {
        "video_uid": spec.video_uid,
        "clip_uid": spec.clip_uid,
        "annotation_index": spec.annotation_index,
        "qset_id": spec.qset_id,
        "query_frame": spec.query_frame,
        "visual_crop": spec.visual_crop,
        "cache": cache_fingerprint,
        "config": chash,
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
