"""`eagle predict vq2d` (thin: parse arguments, build the config, call eagle_cli.vq2d.run)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from eagle_cli.cli.scale_options import CpusOpt, ExecutorOpt, GpusOpt, RayAddressOpt, ShardOpt, parse_scale


def register(predict_app: typer.Typer) -> None:
    """Add this module's commands to the `predict` group."""
    predict_app.command("vq2d")(predict_vq2d_cmd)


def predict_vq2d_cmd(
    annotations: Annotated[Path, typer.Option("--annotations", help="vq_<split>.json (or test_unannotated)")],
    cache: Annotated[Path, typer.Option("--cache", help="frame cache folder from `eagle preprocess`")],
    out: Annotated[Path, typer.Option("--out", help="challenge prediction file PRED.json")],
    config: Annotated[Path | None, typer.Option("--config", help="YAML/TOML EagleConfig")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="config override, e.g. amm.enabled=false")
    ] = None,
    device: Annotated[str | None, typer.Option(help="cpu or cuda")] = None,
    backbone: Annotated[
        str | None,
        typer.Option(
            help="mobilenetv2 (default) | fhog | resnet18 | resnet50 | dinov2_vits14 | dinov2_vitb14; with "
            "--method template: match on this backbone's features (pixels = RGB NCC, the template default)"
        ),
    ] = None,
    weights: Annotated[
        Path | None, typer.Option(help="local backbone checkpoint (ResNet, DINOv2, or a MobileNetV2 file)")
    ] = None,
    sam_weights: Annotated[Path | None, typer.Option("--sam-weights", help="local SAM checkpoint")] = None,
    checkpoint: Annotated[
        str | None,
        typer.Option(
            "--checkpoint",
            help="EAGLE weights from `eagle train`: a file, default (the shipped model), or none "
            "(weight-free, the default)",
        ),
    ] = None,
    method: Annotated[str | None, typer.Option(help="eagle | template")] = None,
    scan: Annotated[str | None, typer.Option(help="backward | forward over [0, query_frame)")] = None,
    workers: Annotated[int | None, typer.Option(help="processes over queries")] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="replace a finished PRED.json, recompute")
    ] = False,
    limit: Annotated[int | None, typer.Option(help="only the first N valid query sets")] = None,
    strict: Annotated[
        bool, typer.Option("--strict", help="a query set that cannot run is an error, not skipped")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar")] = False,
    shard: ShardOpt = None,
    executor: ExecutorOpt = "local",
    ray_address: RayAddressOpt = None,
    cpus_per_task: CpusOpt = None,
    gpus_per_task: GpusOpt = None,
) -> None:
    """Localize every valid visual query: resumable per-query records + a challenge-format file."""
    from eagle_cli import inputs
    from eagle_cli.config import EagleConfig
    from eagle_cli.vq2d.run import predict_vq2d

    problems = (
        inputs.check_int("--workers", workers, 1)
        + inputs.check_int("--limit", limit, 0)
        + inputs.check_device("--device", device)
        + inputs.check_input_file("--annotations", annotations)
        + inputs.check_input_file("--config", config)
        + inputs.check_output("--out", out, "file")
    )
    shard_, exec_opts, scale_problems = parse_scale(
        shard, executor, ray_address, cpus_per_task, gpus_per_task
    )
    problems += scale_problems
    base, cfg_problems = inputs.config_problems(
        lambda: (EagleConfig.from_file(config) if config else EagleConfig()).with_overrides(list(set_ or []))
    )
    inputs.raise_problems(problems + cfg_problems)
    assert base is not None
    cfg = base
    flags = {
        ("backbone", "device"): device,
        ("backbone", "name"): backbone,
        ("backbone", "weights"): None if weights is None else str(weights),
        ("mask", "sam_weights"): None if sam_weights is None else str(sam_weights),
        ("schedule", "scan"): scan,
        ("runner", "workers"): workers,
        ("fusion", "checkpoint"): checkpoint,
    }
    data = cfg.model_dump()
    for (section, key), value in flags.items():  # typed values: no YAML parsing of paths
        if value is not None:
            data[section][key] = value
    if method is not None:
        data["method"] = method
    if data["method"] == "template" and backbone is not None:
        data["template"]["features"] = "pixels" if backbone == "pixels" else "backbone"
        if backbone == "pixels":
            data["backbone"]["name"] = cfg.backbone.name
    cfg = EagleConfig.from_dict(data, source="command line")
    from eagle_cli.vq2d.provenance import weights_line

    with inputs.second_interrupt_exits():
        s = predict_vq2d(annotations, cache, out, cfg, overwrite=overwrite, limit=limit,
                         show_progress=not quiet, strict=strict, shard=shard_, executor=exec_opts,
                         on_start=lambda: typer.echo(weights_line(cfg), err=True))
    skipped = f", {s.skipped} skipped (see the warnings)" if s.skipped else ""
    if s.shard is not None:
        skipped += f"; shard {s.shard} part file, combine the parts with `eagle merge`"
    typer.echo(
        f"wrote {s.out}: {s.num_queries} queries ({s.computed} computed, {s.reused} reused from "
        f"{s.out}.queries/{skipped}), {s.frames} frames in {s.seconds:.1f} s "
        f"({s.frames_per_second:.1f} frames/s wall, {s.frames_per_cpu_second:.1f} per CPU-second), "
        f"config {s.config_hash}"
    )
