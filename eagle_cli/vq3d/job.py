"""What one VQ3D run reads and writes (`VQ3DJob`), and the checks on its inputs and settings.

The input files must exist (`check_inputs_exist`), the JSON inputs and the merged results are validated
at the boundary with data_schemas (`validate_json`), and `resolve_align` turns `vq3d.align = auto` into
the alignment the geometry provider needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from eagle_cli.config import EagleConfig, VQ3DConfig
from eagle_cli.errors import InputError, Problem


@dataclass
class VQ3DJob:
    annotations: Path
    mapping: Path
    vq2d_pred: Path
    vq2d_annotations: Path
    out: Path
    geometry: str = "given"  # given | colmap | vggt
    geometry_dir: Path | None = None  # sidecars (given) / reference poses + K (others)
    poses_dir: Path | None = None  # reference poses for alignment + GT vectors (default geometry_dir)
    cache: Path | None = None
    clips_dir: Path | None = None
    vggt_weights: Path | None = None
    plots: Path | None = None
    overwrite: bool = False
    cfg: EagleConfig = field(default_factory=EagleConfig)
    progress: bool = True
    shard: Any = None  # eagle_cli.scale.shard.Shard: only its clips, saved as parts; no RESULTS.json
    executor: Any = None  # eagle_cli.scale.executor.ExecutorOptions (ray: one task per clip)
    # the PRED2D whose .queries/ folder holds the 2D records, when not vq2d_pred (`predict all --shard`
    # reads its shard's part file and the records shared by all shards)
    vq2d_records: Path | None = None

    @property
    def records_base(self) -> Path:
        return self.vq2d_records if self.vq2d_records is not None else self.vq2d_pred

    @property
    def ref_dir(self) -> Path | None:
        """The sidecars with the reference poses (alignment, GT vectors): poses_dir, else geometry_dir."""
        return self.poses_dir or self.geometry_dir


def check_inputs_exist(paths: dict[str, Path | None]) -> None:
    """Refuse input files that do not exist (None entries are options not given)."""
    problems = [
        Problem(str(p), "", "an existing file", "nothing")
        for name, p in paths.items()
        if p is not None and not Path(p).exists()
    ]
    if problems:
        raise InputError("input file(s) not found", problems)


def validate_json(obj: Any, kind: str, source: str) -> None:
    """Validate at the boundary with data_schemas (when that package provides `validate`)."""
    try:
        from data_schemas import validate
    except ImportError:
        return
    validate(obj, kind, source)


def resolve_align(cfg: VQ3DConfig, geometry: str) -> str:
    """The alignment to benchmark coordinates: `cfg.align`, or for `auto` none (given) / poses (others)."""
    if cfg.align != "auto":
        return cfg.align
    return "none" if geometry == "given" else "poses"
