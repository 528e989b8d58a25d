"""`eagle synth` commands (thin: parse arguments, call the library)."""

from __future__ import annotations

from pathlib import Path

import typer

from eagle_cli.errors import InputError


def parse_resolution(text: str) -> tuple[int, int]:
    """'960x540' -> (960, 540)."""
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise InputError(f"--resolution {text!r}: expected WxH, e.g. 960x540")
    return int(parts[0]), int(parts[1])


def parse_frames(text: str) -> tuple[int, int]:
    """'150-250' -> (150, 250); '200' -> (200, 200)."""
    try:
        if "-" in text:
            lo, hi = (int(p) for p in text.split("-", 1))
        else:
            lo = hi = int(text)
    except ValueError:
        raise InputError(f"--frames {text!r}: expected N or MIN-MAX, e.g. 150-250") from None
    return lo, hi


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""

    @app.command("synth")
    def synth(
        out: Path = typer.Option(..., "--out", help="output dataset folder"),
        clips: int = typer.Option(4, "--clips", help="number of clips"),
        queries_per_clip: int = typer.Option(3, "--queries-per-clip", help="query sets per clip"),
        difficulty: str = typer.Option("medium", "--difficulty", help="easy | medium | hard"),
        seed: int = typer.Option(0, "--seed"),
        resolution: str = typer.Option("960x540", "--resolution", help="WxH, both even"),
        split: str = typer.Option("val", "--split"),
        frames: str | None = typer.Option(
            None,
            "--frames",
            help="frames per clip (5 fps): N or MIN-MAX (default 150-250; 600-2400 with --profile ego4d)",
            show_default=False,
        ),
        profile: str = typer.Option(
            "default", "--profile",
            help="default | ego4d: long clips (600-2400 frames), 3-6 query sets each, small objects seen "
            "several times (docs/synth.md)",
        ),
        clips_per_video: int = typer.Option(2, "--clips-per-video", help="clips sharing one room / scan"),
        workers: int = typer.Option(0, "--workers", help="render processes (0 = one per CPU core, max 4)"),
        preview: bool = typer.Option(
            False, "--preview", help="also write PNG frames with GT boxes to OUT/preview"
        ),
        masks: bool = typer.Option(
            False, "--masks", help="also write OUT/masks/<clip>.npz, per-pixel object ids (for `eagle train`)"
        ),
        overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing synth dataset"),
    ) -> None:
        """Generate a synthetic egocentric VQ2D/VQ3D benchmark with exact 2D and 3D ground truth."""
        from eagle_cli.synth.generate import PROFILES, SynthOptions, generate_dataset
        from eagle_cli.synth.progress import rich_progress

        opts = SynthOptions(
            clips=clips,
            queries_per_clip=queries_per_clip,
            difficulty=difficulty,  # type: ignore[arg-type]
            seed=seed,
            resolution=parse_resolution(resolution),
            split=split,
            num_frames=parse_frames(frames) if frames is not None
            else PROFILES[profile].num_frames if profile in PROFILES else (150, 250),
            profile=profile,  # type: ignore[arg-type]
            clips_per_video=clips_per_video,
            overwrite=overwrite,
            preview=preview,
            workers=workers,
            masks=masks,
        )
        with rich_progress() as progress:
            summary = generate_dataset(out, opts, progress=progress)
        cpu = summary["cpu_seconds"]
        fps = summary["num_frames"] / max(1e-9, sum(cpu.values()))
        typer.echo(
            f"wrote {out}: {summary['num_clips']} clips, {summary['num_frames']} frames, "
            f"{summary['num_queries']} queries (of {summary['queries_requested']} requested); "
            f"{fps:.1f} frames per CPU-second"
        )
        if preview:
            typer.echo(f"previews in {out / 'preview'}")
