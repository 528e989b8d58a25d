"""Per-clip backbone features on disk, shared by every worker process of one `eagle predict` run.

Layout: `ROOT/<clip_uid>/<key>/b<k>.npy`, one file per aligned block k (frames [k*block, (k+1)*block),
`model/features.py`; `b<k>.<output>.npy` for a backbone output other than "main"), (n, C, h, w) exactly as
the features are kept (`backbone.feature_dtype`: float16 by default, or float32 as the backbone returned
them), so a block read back is bit-identical to a recomputed one. `key` hashes what the features depend on:
the clip cache's fingerprint, the backbone section of the config (its feature dtype included, and the
second output's taps when there is one: vq2d/workers.py) and the block size. Each block is written to a
temporary file and renamed, so a reader sees a whole block or none; two workers that compute the same block
at once write identical bytes and the later rename wins. A clip's folder is removed once its last query is
done (`remove_clip`); one left by a crash is reused by the rerun (same key) or ignored (another key).
Disk per frame: channels x (S / stride)^2 x 2 bytes in float16 (MobileNetV2 s4+s8 at 448: 56 x 112 x 112 x 2
= 1.4 MB; twice that in float32).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eagle_cli.preprocess.hashing import bytes_hash


def store_key(fingerprint: str, backbone: dict[str, Any], block: int) -> str:
    """The folder name of one clip's features: a hash of the cache fingerprint, backbone settings, block."""
    text = json.dumps({"fingerprint": fingerprint, "backbone": backbone, "block": int(block)}, sort_keys=True)
    return bytes_hash(text.encode())[:20]


class DiskFeatureStore:
    """Blocks of backbone features under `root`, for sources that carry `clip_uid` and `fingerprint`
    (eagle_cli.preprocess.cache.ClipCache)."""

    def __init__(self, root: str | os.PathLike[str], backbone: dict[str, Any]) -> None:
        self.root = Path(root)
        self.backbone = dict(backbone)
        self.reads = 0  # blocks served from disk (for the timings)
        self.writes = 0

    @staticmethod
    def supports(source: Any) -> bool:
        return isinstance(getattr(source, "clip_uid", None), str) and isinstance(
            getattr(source, "fingerprint", None), str
        )

    def block_path(self, source: Any, block: int, k: int, output: str = "main") -> Path:
        key = store_key(source.fingerprint, self.backbone, block)
        name = f"b{int(k):06d}.npy" if output == "main" else f"b{int(k):06d}.{output}.npy"
        return self.root / source.clip_uid / key / name

    def load(
        self, source: Any, block: int, k: int, dtype: torch.dtype = torch.float32, output: str = "main"
    ) -> torch.Tensor | None:
        """Block k's (n, C, h, w) features of backbone output `output`, of `dtype` (float32 or float16), or
        None when no finished file of that dtype exists (or it is damaged: then the caller recomputes and
        rewrites it)."""
        path = self.block_path(source, block, k, output)
        try:
            arr = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError):
            return None
        if arr.ndim != 4 or arr.dtype != {torch.float32: np.float32, torch.float16: np.float16}[dtype]:
            return None
        self.reads += 1
        return torch.from_numpy(arr)

    def save(self, source: Any, block: int, k: int, feats: torch.Tensor, output: str = "main") -> None:
        """Write block k of `output` atomically (temp file, then rename); a full disk leaves no partial
        block."""
        path = self.block_path(source, block, k, output)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "wb") as fh:
                np.save(fh, feats.detach().cpu().numpy(), allow_pickle=False)  # its own dtype
            os.replace(tmp, path)
        except OSError:
            tmp.unlink(missing_ok=True)  # the store is a speed-up: a failed write only costs a recompute
            return
        self.writes += 1

    def remove_clip(self, clip_uid: str) -> None:
        """Delete one clip's features (every key); then the root too when nothing else is left in it."""
        shutil.rmtree(self.root / clip_uid, ignore_errors=True)
        with contextlib.suppress(OSError):  # other clips' features still there, or already gone
            self.root.rmdir()
