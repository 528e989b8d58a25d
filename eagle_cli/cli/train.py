"""`eagle train` (thin: parse arguments, build the config and the sequences, call eagle_cli.train)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    app.command("train")(train_cmd)


def train_cmd(
    out: Annotated[
        Path, typer.Option("--out", help="run folder: checkpoint.pt, model.pt, log.jsonl, loss.png")
    ],
    annotations: Annotated[
        Path | None,
        typer.Option("--annotations", help="VQ2D annotations to train on (e.g. eagle synth --split train)"),
    ] = None,
    cache: Annotated[
        Path | None, typer.Option("--cache", help="frame cache of those clips (eagle preprocess)")
    ] = None,
    real: Annotated[
        Path | None,
        typer.Option("--real", help="real-data folder with davis2016/ (held-out sequences left out)"),
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", help="YAML/TOML EagleConfig")] = None,
    set_: Annotated[
        list[str] | None, typer.Option("--set", help="config override, e.g. train.lr=1e-3")
    ] = None,
    device: Annotated[str | None, typer.Option(help="cpu or cuda (the backbone's device)")] = None,
    iterations: Annotated[int | None, typer.Option(help="optimiser steps (train.iterations)")] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="continue the run in --out from its checkpoint")
    ] = False,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="discard the run in --out and start over")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="no progress bar")] = False,
) -> None:
    """Train EAGLE's learned parts (P, W, GLM labels, regularisations, kappa, decoder) on episodes."""
    from eagle_cli import inputs
    from eagle_cli.config import EagleConfig
    from eagle_cli.errors import InputError

    problems = (
        inputs.check_int("--iterations", iterations, 1)
        + inputs.check_device("--device", device)
        + inputs.check_input_file("--config", config)
        + (inputs.check_input_file("--annotations", annotations) if annotations else [])
        + (inputs.check_input_folder("--cache", cache) if cache else [])
        + (inputs.check_input_folder("--real", real) if real else [])
        + inputs.check_output("--out", out, "folder")
        + _out_is_no_input(out, {"--cache": cache, "--real": real})
    )
    cfg, cfg_problems = inputs.config_problems(
        lambda: (EagleConfig.from_file(config) if config else EagleConfig()).with_overrides(list(set_ or []))
    )
    inputs.raise_problems(problems + cfg_problems)
    assert cfg is not None
    if (annotations is None) != (cache is None):
        raise InputError("--annotations and --cache go together (the clips' frames come from the cache)")
    if annotations is None and real is None:
        raise InputError("nothing to train on: give --annotations with --cache, and/or --real")
    if resume and overwrite:
        raise InputError("--resume and --overwrite exclude each other")
    data = cfg.model_dump()
    if device is not None:
        data["backbone"]["device"] = device
    if iterations is not None:
        data["train"]["iterations"] = iterations
    cfg = EagleConfig.from_dict(data, source="command line")
    from eagle_cli.model.backbones import check_backbone_files
    from eagle_cli.train.data import (
        annotation_sequences,
        annotations_fingerprint,
        cache_fingerprint,
        davis_sequences,
        real_fingerprint,
    )
    from eagle_cli.train.trainer import train

    check_backbone_files(cfg.backbone)
    size = cfg.preprocess.size
    synth = annotation_sequences(annotations, cache, cfg.mask) if annotations and cache else []
    realseq = davis_sequences(real, cfg.train, size) if real else []
    fingerprints = {
        "annotations": annotations_fingerprint(annotations) if annotations else None,
        "cache": cache_fingerprint(synth),
        "real": real_fingerprint(realseq),
    }
    hint = _resume_command(out, annotations, cache, real, config, set_, device, iterations, quiet)
    typer.echo(
        f"training on {len(synth)} annotated sequences and {len(realseq)} real ones "
        f"(held out: {', '.join(cfg.train.heldout_sequences)})"
    )
    with inputs.second_interrupt_exits():
        s = train(cfg, synth, realseq, out, resume=resume, overwrite=overwrite, show_progress=not quiet,
                  data_fingerprints=fingerprints, resume_hint=hint)
    typer.echo(
        f"wrote {out}: {s.iterations} iterations, {s.seconds:.0f} s this run; "
        f"mean of the last 100: loss {s.final.get('loss', float('nan')):.3f} "
        f"(seg {s.final.get('seg', float('nan')):.3f}, tck {s.final.get('tck', float('nan')):.3f})"
    )


def _out_is_no_input(out: Path, folders: dict[str, Path | None]) -> list:
    """--out (the run folder) must not be, or lie inside, an input folder."""
    import os

    from eagle_cli.errors import Problem

    here = Path(os.path.abspath(out))
    return [
        Problem("command line", "--out", f"a run folder outside the {option} folder",
                f"{out} is {'inside ' if here != Path(os.path.abspath(p)) else ''}{option} {p}")
        for option, p in folders.items()
        if p is not None and here.is_relative_to(Path(os.path.abspath(p)))
    ]


def _resume_command(out: Path, annotations: Path | None, cache: Path | None, real: Path | None,
                    config: Path | None, set_: list[str] | None, device: str | None, iterations: int | None,
                    quiet: bool) -> str:
    """The `eagle train` command that continues this run (for the Ctrl-C message)."""
    import shlex

    argv = ["eagle", "train"]
    for option, value in (("--annotations", annotations), ("--cache", cache), ("--real", real),
                          ("--config", config), ("--device", device), ("--iterations", iterations)):
        if value is not None:
            argv += [option, str(value)]
    for item in set_ or []:
        argv += ["--set", item]
    argv += ["--out", str(out), "--resume"] + (["--quiet"] if quiet else [])
    return shlex.join(argv)
