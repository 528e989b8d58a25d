"""`eagle synth` through the CLI: a tiny dataset with previews."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.cli.synth import parse_frames, parse_resolution
from eagle_cli.errors import InputError


def test_cli_writes_dataset_and_previews(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    argv = [
        "synth",
        "--out",
        str(out),
        "--clips",
        "1",
        "--queries-per-clip",
        "2",
        "--frames",
        "36",
        "--resolution",
        "128x72",
        "--split",
        "test1",
        "--difficulty",
        "easy",
        "--preview",
        "--seed",
        "3",
    ]
    assert run_cli(argv) == 0
    assert "wrote" in capsys.readouterr().out
    vq = json.loads((out / "vq_test1.json").read_text())
    assert vq["videos"][0]["split"] == "test1"
    assert (out / "vq3d_test1.json").exists()
    assert (out / "mapping_vq2d_to_vq3d_queries_annotations_test1.json").exists()
    pngs = sorted((out / "preview").glob("*.png"))
    assert pngs
    img = cv2.imread(str(pngs[0]))
    assert img.shape == (72, 128, 3)
    # a second run refuses, --overwrite replaces
    assert run_cli(argv) == 2
    assert run_cli([*argv, "--overwrite"]) == 0


def test_option_parsers() -> None:
    assert parse_resolution("960x540") == (960, 540)
    assert parse_frames("100-600") == (100, 600)
    assert parse_frames("60") == (60, 60)
    with pytest.raises(InputError):
        parse_resolution("960*540")
    with pytest.raises(InputError):
        parse_frames("a-b")
