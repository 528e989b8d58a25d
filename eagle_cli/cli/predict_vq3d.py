"""`eagle predict vq3d` and `eagle predict all` (thin: parse arguments, call the library)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from eagle_cli.cli.scale_options import CpusOpt, ExecutorOpt, GpusOpt, RayAddressOpt, ShardOpt, parse_scale
from eagle_cli.config import VQ3DConfig

if TYPE_CHECKING:
    from eagle_cli.vq2d.run import PredictSummary


def _choices(key: str) -> str:
    """The values VQ3DConfig accepts for `key` and its default, `a | b | c (default a)`: help text that
    cannot drift from the config."""
    from typing import get_args

    field = VQ3DConfig.model_fields[key]
    return f"{' | '.join(get_args(field.annotation))} (default {field.default})"


WEIGHTINGS = _choices("weighting")


def register(predict_app: typer.Typer) -> None:
    """Add this module's commands to the `predict` group."""
    predict_app.command("vq3d")(predict_vq3d)
    predict_app.command("all")(predict_all)


def _config(config: Path | None, overrides: list[str]):
    from eagle_cli.config import EagleConfig

    cfg = EagleConfig.from_file(config) if config else EagleConfig()
    return cfg.with_overrides(overrides) if overrides else cfg


def predict_vq3d(
    annotations: Annotated[Path, typer.Option("--annotations", help="VQ3D annotations vq3d_<split>.json")],
    mapping: Annotated[
        Path, typer.Option("--mapping", help="mapping_vq2d_to_vq3d_queries_annotations_<split>.json")
    ],
    vq2d_pred: Annotated[Path, typer.Option("--vq2d-pred", help="VQ2D prediction file (challenge format)")],
    vq2d_annotations: Annotated[
        Path, typer.Option("--vq2d-annotations", help="VQ2D annotations vq_<split>.json")
    ],
    out: Annotated[
        Path, typer.Option("--out", help="merged results file for `eagle evaluate vq3d --results`")
    ],
    geometry: Annotated[str, typer.Option("--geometry", help="given | colmap | vggt")] = "given",
    geometry_dir: Annotated[
        Path | None,
        typer.Option(
            "--geometry-dir",
            help="folder of <clip_uid>.npz sidecars (given: poses+K+depth; colmap/vggt: known "
            "poses and K used for alignment and GT vectors)",
        ),
    ] = None,
    poses_dir: Annotated[
        Path | None,
        typer.Option(
            "--poses-dir", help="sidecars with benchmark poses for alignment/GT, if not --geometry-dir"
        ),
    ] = None,
    cache: Annotated[
        Path | None, typer.Option("--cache", help="frame cache (eagle preprocess), for colmap/vggt")
    ] = None,
    clips: Annotated[
        Path | None, typer.Option("--clips", help="folder of <clip_uid>.mp4 if not in --cache")
    ] = None,
    align: Annotated[
        str | None,
        typer.Option(
            "--align",
            help=f"{_choices('align')}; auto = none for given, poses otherwise",
        ),
    ] = None,
    weighting: Annotated[str | None, typer.Option("--weighting", help=WEIGHTINGS)] = None,
    depth_mode: Annotated[str | None, typer.Option("--depth-mode", help=_choices("depth_mode"))] = None,
    vggt_weights: Annotated[
        Path | None, typer.Option("--vggt-weights", help="local VGGT-1B checkpoint")
    ] = None,
    plots: Annotated[Path | None, typer.Option("--plots", help="write <clip_uid>.ply and .png here")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace an existing --out")] = False,
    config: Annotated[Path | None, typer.Option("--config", help="YAML/TOML EagleConfig")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override, e.g. vq3d.zeta=2")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar")] = False,
    shard: ShardOpt = None,
    executor: ExecutorOpt = "local",
    ray_address: RayAddressOpt = None,
    cpus_per_task: CpusOpt = None,
    gpus_per_task: GpusOpt = None,
) -> int:
    """Lift 2D response tracks to 3D: pred_3d_vec_world / pred_3d_vec in the official results layout."""
    from rich.console import Console

    from eagle_cli.errors import InputError
    from eagle_cli.inputs import raise_problems
    from eagle_cli.vq3d.job import VQ3DJob, check_inputs_exist
    from eagle_cli.vq3d.predict import run_vq3d

    shard_, exec_opts, scale_problems = parse_scale(
        shard, executor, ray_address, cpus_per_task, gpus_per_task
    )
    raise_problems(scale_problems)
    overrides = list(set_ or [])
    if align is not None:
        overrides.append(f"vq3d.align={align}")
    if weighting is not None:
        overrides.append(f"vq3d.weighting={weighting}")
    if depth_mode is not None:
        overrides.append(f"vq3d.depth_mode={depth_mode}")
    cfg = _config(config, overrides)
    if geometry not in ("given", "colmap", "vggt"):
        raise InputError(f"--geometry {geometry!r}: expected given, colmap or vggt")
    check_inputs_exist(
        {
            "annotations": annotations,
            "mapping": mapping,
            "vq2d_pred": vq2d_pred,
            "vq2d_annotations": vq2d_annotations,
        }
    )
    job = VQ3DJob(
        annotations=annotations,
        mapping=mapping,
        vq2d_pred=vq2d_pred,
        vq2d_annotations=vq2d_annotations,
        out=out,
        geometry=geometry,
        geometry_dir=geometry_dir,
        poses_dir=poses_dir,
        cache=cache,
        clips_dir=clips,
        vggt_weights=vggt_weights,
        plots=plots,
        overwrite=overwrite,
        cfg=cfg,
        progress=not quiet,
        shard=shard_,
        executor=exec_opts,
    )
    from eagle_cli.inputs import second_interrupt_exits
    from eagle_cli.vq3d.provenance import geometry_line

    typer.echo(geometry_line(geometry, vggt_weights), err=True)
    with second_interrupt_exits():
        summary = run_vq3d(job)
    if shard_ is not None:
        Console(stderr=True).print(
            f"VQ3D shard {shard_}: {summary['queries']} queries saved under {summary['out']}/; run once "
            "more without --shard (same options) to assemble the results file from the saved clips"
        )
        return 0
    Console(stderr=True).print(
        f"VQ3D: {summary['queries']} queries, {summary['with_pred_3d_vec_world']} with pred_3d_vec_world, "
        f"{summary['with_pred_3d_vec']} with pred_3d_vec, {summary['seconds']:.1f} s -> {summary['out']}"
    )
    return 0


def predict_all(
    annotations: Annotated[Path, typer.Option("--annotations", help="VQ2D annotations vq_<split>.json")],
    vq3d_annotations: Annotated[
        Path, typer.Option("--vq3d-annotations", help="VQ3D annotations vq3d_<split>.json")
    ],
    mapping: Annotated[
        Path, typer.Option("--mapping", help="mapping_vq2d_to_vq3d_queries_annotations_<split>.json")
    ],
    cache: Annotated[Path, typer.Option("--cache", help="frame cache folder from `eagle preprocess`")],
    pred2d: Annotated[
        Path, typer.Option("--pred2d", help="where to write the VQ2D prediction file PRED.json")
    ],
    out: Annotated[Path, typer.Option("--out", help="merged VQ3D results file")],
    geometry: Annotated[str, typer.Option("--geometry", help="given | colmap | vggt")] = "given",
    geometry_dir: Annotated[
        Path | None, typer.Option("--geometry-dir", help="<clip_uid>.npz sidecars")
    ] = None,
    poses_dir: Annotated[
        Path | None, typer.Option("--poses-dir", help="sidecars with benchmark poses")
    ] = None,
    vggt_weights: Annotated[
        Path | None, typer.Option("--vggt-weights", help="local VGGT-1B checkpoint")
    ] = None,
    plots: Annotated[Path | None, typer.Option("--plots", help="write <clip_uid>.ply and .png here")] = None,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace existing outputs")] = False,
    config: Annotated[Path | None, typer.Option("--config", help="YAML/TOML EagleConfig")] = None,
    set_: Annotated[list[str] | None, typer.Option("--set", help="config override, e.g. vq3d.zeta=2")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar")] = False,
    shard: ShardOpt = None,
    executor: ExecutorOpt = "local",
    ray_address: RayAddressOpt = None,
    cpus_per_task: CpusOpt = None,
    gpus_per_task: GpusOpt = None,
) -> int:
    """VQ2D then VQ3D in one go: `eagle predict vq2d` into --pred2d, then `eagle predict vq3d` into --out."""
    from rich.console import Console

    from eagle_cli.inputs import raise_problems, second_interrupt_exits
    from eagle_cli.scale.shard import shard_file_name
    from eagle_cli.vq2d.provenance import weights_line
    from eagle_cli.vq3d.job import VQ3DJob
    from eagle_cli.vq3d.predict_all import predict_all as run_all
    from eagle_cli.vq3d.provenance import geometry_source

    shard_, exec_opts, scale_problems = parse_scale(
        shard, executor, ray_address, cpus_per_task, gpus_per_task
    )
    raise_problems(scale_problems)
    cfg = _config(config, list(set_ or []))
    job = VQ3DJob(
        annotations=vq3d_annotations,
        mapping=mapping,
        vq2d_pred=pred2d,
        vq2d_annotations=annotations,
        out=out,
        geometry=geometry,
        geometry_dir=geometry_dir,
        poses_dir=poses_dir,
        cache=cache,
        vggt_weights=vggt_weights,
        plots=plots,
        overwrite=overwrite,
        cfg=cfg,
        progress=not quiet,
        shard=shard_,
        executor=exec_opts,
    )
    console = Console(stderr=True)
    line = f"{weights_line(cfg)}; {geometry_source(geometry, vggt_weights)}"

    def vq2d_done(s2: PredictSummary) -> None:
        console.print(f"VQ2D: {s2.num_queries} queries ({s2.computed} computed, {s2.reused} reused) -> "
                      f"{s2.out}")

    with second_interrupt_exits():
        s = run_all(annotations, cache, pred2d, job, on_start=lambda: typer.echo(line, err=True),
                    on_vq2d_done=vq2d_done)
    s3 = s.vq3d
    if shard_ is not None:
        parts = shard_file_name(pred2d.name, "*", shard_.count)
        console.print(
            f"VQ3D shard {shard_}: {s3['queries']} queries saved under {s3['out']}/. When every shard is "
            f"done, run once more without --shard (same options) to write {pred2d} and {out} from the saved "
            f"records and clips (for the VQ2D file alone: `eagle merge` the {parts} files)"
        )
        return 0
    console.print(
        f"VQ3D: {s3['queries']} queries, {s3['with_pred_3d_vec_world']} with pred_3d_vec_world, "
        f"{s3['with_pred_3d_vec']} with pred_3d_vec -> {s3['out']}"
    )
    return 0
