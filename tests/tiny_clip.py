"""A tiny real dataset for tests: `eagle synth` clips (320 x 180, easy) and their frame cache at 224, both
made through the CLI, as a user would."""

from __future__ import annotations

from pathlib import Path

from eagle_cli.cli.main import run_cli


def make_tiny_dataset(ds: Path, *, clips: int, queries: int, frames: int, seed: int) -> Path:
    """Write ds/vq_val.json, ds/clips/ and ds/cache/ (preprocessed at --size 224); returns ds."""
    synth = ["synth", "--out", str(ds), "--clips", str(clips), "--queries-per-clip", str(queries),
             "--frames", str(frames), "--resolution", "320x180", "--workers", "1", "--difficulty", "easy",
             "--seed", str(seed)]
    assert run_cli(synth) == 0
    assert run_cli(["preprocess", "--annotations", str(ds / "vq_val.json"), "--clips", str(ds / "clips"),
                    "--out", str(ds / "cache"), "--workers", "1", "--quiet", "--size", "224"]) == 0
    return ds
