"""Shared set-up for the real-imagery tests: preprocess a spliced dataset folder into <folder>/cache."""

from __future__ import annotations

from pathlib import Path

from eagle_cli.cli.main import run_cli


def preprocess_spliced(out: Path, size: int | None = None) -> int:
    """`eagle preprocess` of out/vq_val.json + out/clips into out/cache (one worker); the exit code."""
    argv = ["preprocess", "--annotations", str(out / "vq_val.json"), "--clips", str(out / "clips"),
            "--out", str(out / "cache"), "--workers", "1", "--quiet"]
    if size is not None:
        argv += ["--size", str(size)]
    return run_cli(argv)
