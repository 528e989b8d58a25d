"""`eagle predict all`: VQ2D into PRED2D, then VQ3D from it into RESULTS, as one job.

With a shard (`--shard I/N`) both steps take only shard I's clips (the one partition of the VQ2D
annotations, eagle_cli/scale/shard.py) and write no final file:
- VQ2D: the 2D records go under PRED2D.queries/, shared by all shards, and the shard's part file to
  PRED2D's name with `.shard-I-of-N` before the suffix (an `eagle merge` input as well);
- VQ3D: reads that part file and the shared records, saves the shard's clips under RESULTS.parts/.
One more run without the shard (same options) then reuses every record and clip part and writes
PRED2D and RESULTS, the same bytes as a run that was never sharded. The records and the clip parts are
keyed by their own inputs only, never by which run or shard wrote them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from eagle_cli.utils.io import refuse_overwrite
from eagle_cli.vq3d.job import VQ3DJob, check_inputs_exist
from eagle_cli.vq3d.predict import run_vq3d


@dataclass
class AllSummary:
    vq2d: Any  # eagle_cli.vq2d.run.PredictSummary
    vq3d: dict[str, Any]  # run_vq3d's summary
    shard: Any = None


def part_file(pred2d: Path, shard: Any) -> Path:
    """A shard's VQ2D part file beside PRED2D: pred.json -> pred.shard-I-of-N.json."""
    return pred2d.with_name(shard.file_name(pred2d.name))


@contextmanager
def _one_cluster(executor: Any) -> Iterator[None]:
    """Both steps on one Ray cluster: joined (or started) once, not once per step."""
    if executor is None or not executor.is_ray:
        yield
        return
    from eagle_cli.scale.executor import ray_session

    with ray_session(executor):
        yield


def predict_all(
    vq2d_annotations: str | os.PathLike[str],
    cache: str | os.PathLike[str],
    pred2d: str | os.PathLike[str],
    job: VQ3DJob,
    *,
    on_start: Callable[[], None] | None = None,
    on_vq2d_done: Callable[[Any], None] | None = None,
) -> AllSummary:
    """VQ2D over `vq2d_annotations` into `pred2d`, then `job` (its vq2d_pred / vq2d_annotations are
    set here). `job`'s cfg, overwrite, progress, shard and executor serve both steps."""
    from eagle_cli.vq2d.run import predict_vq2d

    pred2d = Path(pred2d)
    check_inputs_exist({"annotations": Path(vq2d_annotations), "vq3d_annotations": job.annotations,
                        "mapping": job.mapping})
    refuse_overwrite(job.out, job.overwrite)  # before the (long) 2D step
    part = part_file(pred2d, job.shard) if job.shard is not None else None
    with _one_cluster(job.executor):
        s2 = predict_vq2d(vq2d_annotations, cache, pred2d, job.cfg, overwrite=job.overwrite,
                          show_progress=job.progress, shard=job.shard, executor=job.executor,
                          part_out=part, on_start=on_start)
        if on_vq2d_done is not None:
            on_vq2d_done(s2)
        job3d = replace(job, vq2d_pred=part or pred2d, vq2d_records=pred2d,
                        vq2d_annotations=Path(vq2d_annotations))
        s3 = run_vq3d(job3d)
    return AllSummary(s2, s3, job.shard)
