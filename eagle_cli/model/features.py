"""Per-clip backbone features: computed once per clip frame and served to every query of that clip.

Ego4D clips hold several query sets over the same frames, and each query scans [0, query_frame). The
frozen backbone's output does not depend on the query, so `ClipFeatures` computes it in blocks of
`block` consecutive frames aligned to the clip timeline (frames [k*block, (k+1)*block) clipped to the
clip) and keeps the blocks in memory, least recently used first out, within `max_bytes`.

Every block is always computed as the same batch of frames, so a block served from memory is bit-identical
to a recomputed one. With a `DiskFeatureStore` attached (`store`, model/feature_store.py) a block missing
from memory is read from disk before it is computed, and a computed block is written there, so the
worker processes of one run share a clip's features and memory stays at `max_bytes` however long the clip.
The in-memory blocks belong to one localizer (one backbone and config) and one frame source at a
time: a new source (the next clip) empties it, so features never outlive the frames they came from.
A backbone with more than one output (`output_names`, e.g. MobileNetV2 with the presence curve's own taps)
is run once per block for all of them; each output is kept and stored as a block of its own, within the
same `max_bytes`, and served by name (`get(..., output=...)`).
Memory per frame: channels x (S / stride)^2 x 2 bytes with `backbone.feature_dtype` float16, the default,
whose blocks are rounded once, when computed (MobileNetV2 s4+s8 at 448: 56 x 112 x 112 x 2 = 1.4 MB); twice
that in float32.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from eagle_cli.model.feature_store import DiskFeatureStore
from eagle_cli.model.interfaces import Backbone, FrameSource
from eagle_cli.utils.lru import TensorLRU


def frames_to_tensor(frames: np.ndarray) -> torch.Tensor:
    """(n, S, S, 3) uint8 RGB -> (n, 3, S, S) float32 in [0, 1]."""
    arr = np.ascontiguousarray(frames if frames.ndim == 4 else frames[None])
    return torch.from_numpy(arr).permute(0, 3, 1, 2).float().div_(255.0)


def aligned_batches(order: Sequence[int], block: int) -> list[list[int]]:
    """Split a scan order (consecutive frames, ascending or descending) into runs that each lie inside one
    aligned block [k*block, (k+1)*block), keeping the order: [9, 8, 7, 6] with block 4 -> [[9, 8], [7, 6]]."""
    out: list[list[int]] = []
    for f in order:
        if out and out[-1][-1] // block == f // block:
            out[-1].append(f)
        else:
            out.append([f])
    return out


class ClipFeatures:
    """Raw backbone features of one frame source, by aligned blocks, LRU within `max_bytes` (0 = keep none:
    every request recomputes, which is how the reuse is checked against recomputation)."""

    def __init__(self, backbone: Backbone, block: int, max_bytes: int, dtype: str = "float32") -> None:
        self.backbone = backbone
        self.block = max(1, int(block))
        # float16 blocks: computed ones are rounded before first use, so a block read back from the
        # disk store is bit-identical to one computed here
        self.dtype = {"float32": torch.float32, "float16": torch.float16}[dtype]
        self._source: FrameSource | None = None
        self._blocks = TensorLRU(max_bytes)
        self.computed_frames = 0  # frames run through the backbone (for the timings)
        self.store: DiskFeatureStore | None = None

    def _reset(self, source: FrameSource) -> None:
        self._source = source  # held, so its identity cannot be reused by another object
        self._blocks.clear()

    @property
    def output_names(self) -> tuple[str, ...]:
        """The backbone's outputs ("main" first; more only for a backbone that declares them)."""
        return tuple(getattr(self.backbone, "output_names", ("main",)))

    def _compute(self, frames: torch.Tensor) -> dict[str, torch.Tensor]:
        if len(self.output_names) == 1:
            return {"main": self.backbone(frames)}
        return self.backbone.outputs(frames)  # type: ignore[attr-defined]

    @torch.no_grad()
    def _block(self, source: FrameSource, k: int, output: str = "main") -> torch.Tensor:
        """(n, C, h, w) features of block k (n = block, fewer at the clip's end) of backbone output
        `output`. A miss computes every output of the block (one backbone pass) and keeps them all."""
        hit = self._blocks.get((k, output))
        if hit is not None:
            return hit
        store = self.store if self.store is not None and DiskFeatureStore.supports(source) else None
        lo, hi = k * self.block, min((k + 1) * self.block, int(source.num_frames))
        feats = None if store is None else store.load(source, self.block, k, self.dtype, output)
        if feats is not None and feats.shape[0] == hi - lo:
            self._blocks.put((k, output), feats)
            return feats
        frames = frames_to_tensor(source.frames(list(range(lo, hi))))
        outs = {name: f.float().cpu().to(self.dtype) for name, f in self._compute(frames).items()}
        self.computed_frames += hi - lo
        for name, f in outs.items():
            if store is not None:
                store.save(source, self.block, k, f, name)
            self._blocks.put((k, name), f)
        return outs[output]

    def blocks_of(self, frames: Sequence[int]) -> list[int]:
        """The aligned blocks that hold `frames`, in order of first appearance."""
        return list(dict.fromkeys(int(f) // self.block for f in frames))

    def ensure(self, source: FrameSource, blocks: Sequence[int]) -> int:
        """Compute and store (disk store only) every block of `blocks` not stored yet, every output; returns
        the frames computed. The precompute step of a run with several workers (eagle_cli/vq2d/workers.py)."""
        if self.store is None or not DiskFeatureStore.supports(source):
            return 0
        if source is not self._source:
            self._reset(source)
        before = self.computed_frames
        for k in blocks:
            missing = [name for name in self.output_names
                       if not self.store.block_path(source, self.block, k, name).is_file()]
            if missing:
                self._block(source, int(k), missing[0])
        return self.computed_frames - before

    def get(self, source: FrameSource, idx: Sequence[int], output: str = "main") -> torch.Tensor:
        """(len(idx), C, h, w) raw features of frames `idx` of `source`, in the order given, of backbone
        output `output`."""
        if source is not self._source:
            self._reset(source)
        if output not in self.output_names:
            raise KeyError(f"backbone output {output!r} not among {self.output_names}")
        n = int(source.num_frames)
        for i in idx:
            if not 0 <= int(i) < n:
                raise IndexError(f"frame {int(i)} out of range 0..{n - 1}")
        rows = []
        for i in idx:
            k, j = divmod(int(i), self.block)
            rows.append(self._block(source, k, output)[j])
        return torch.stack(rows).float()
