"""scripts/train_snapshots.py: copies of a training run's checkpoint at chosen iterations, made while a
(here: stand-in) training process rewrites checkpoint.pt atomically, as `eagle train` does."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]

# writes checkpoint.pt for iterations 50, 100, 150 (temp file, then rename), 2 s apart
WRITER = """
import os, sys, time, torch
run = sys.argv[1]
for k in (50, 100, 150):
    torch.save({"state_dict": {"w": torch.full((2,), float(k))}, "train": {"iteration": k}}, run + "/tmp.pt")
    os.replace(run + "/tmp.pt", run + "/checkpoint.pt")
    time.sleep(2.0)
"""


def run_script(run: Path, *wanted: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(REPO / "scripts" / "train_snapshots.py"), str(run), *wanted, "--",
           sys.executable, "-c", WRITER, str(run)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def test_snapshots_hold_the_checkpoint_of_their_iteration(tmp_path: Path) -> None:
    res = run_script(tmp_path, "50", "150")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.glob("it*.pt")) == ["it150.pt", "it50.pt"]
    for k in (50, 150):
        d = torch.load(tmp_path / f"it{k}.pt", weights_only=True)
        assert d["train"]["iteration"] == k and torch.equal(d["state_dict"]["w"], torch.full((2,), float(k)))


def test_a_snapshot_never_written_fails_the_run(tmp_path: Path) -> None:
    res = run_script(tmp_path, "100", "120")
    assert res.returncode == 1 and "120" in res.stderr
    assert (tmp_path / "it100.pt").is_file() and not (tmp_path / "it120.pt").exists()
