"""Copy a finished `eagle train` run's model into the package as the default model, with its summary.

    python scripts/ship_checkpoint.py RUN_DIR [--seconds S] [--rerun RUN_DIR2]

Writes eagle_cli/model/weights/eagle_default.pt (the run's model.pt) and eagle_default.json: the run's
summary.json plus the wall time of the whole make target and the machine it ran on. With --rerun, a second
run of the same training: how many of the model's tensors it reproduced exactly (the rerun tolerance).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def write_results(info: dict) -> None:
    """bench/results/train_default.json: the numbers the docs quote about the shipped run."""
    import datetime

    values = {
        "iterations": (info["iterations"], ""),
        "train_seconds_min": (info["seconds_total"] / 60, "min"),
        "make_target_seconds_min": (info.get("make_target_seconds", float("nan")) / 60, "min"),
        "first_loss": (info["first_mean_of_100"]["loss"], ""),
        "final_loss": (info["final_mean_of_last_100"]["loss"], ""),
        "checkpoint_bytes": (info["bytes"], "B"),
    }
    if "rerun" in info:
        values["rerun_tensors"] = (info["rerun"]["tensors"], "")
        values["rerun_identical_tensors"] = (info["rerun"]["identical"], "")
    rows = [
        {"bench": "train_default", "metric": k, "value": float(v), "unit": u} for k, (v, u) in values.items()
    ]
    out = REPO / "bench" / "results" / "train_default.json"
    data = {
        "bench": "train_default",
        "date": datetime.date.today().isoformat(),
        "machine": info["machine"],
        "rows": rows,
    }
    out.write_text(json.dumps(data, indent=2) + "\n")


def main() -> int:
    from eagle_cli.model.checkpoint import DEFAULT_CHECKPOINT, file_digest, read_checkpoint

    ap = argparse.ArgumentParser()
    ap.add_argument("run", type=Path)
    ap.add_argument("--seconds", type=float, default=None, help="wall time of the whole training target")
    ap.add_argument("--rerun", type=Path, default=None, help="a second run of the same training, compared")
    a = ap.parse_args()
    model, summary = a.run / "model.pt", a.run / "summary.json"
    if not model.is_file() or not summary.is_file():
        print(f"error: {a.run}: no finished run (model.pt and summary.json)", file=sys.stderr)
        return 2
    read_checkpoint(model)
    DEFAULT_CHECKPOINT.parent.mkdir(parents=True, exist_ok=True)
    tmp = DEFAULT_CHECKPOINT.with_name(DEFAULT_CHECKPOINT.name + ".tmp")
    shutil.copyfile(model, tmp)
    tmp.replace(DEFAULT_CHECKPOINT)
    info = json.loads(summary.read_text())
    info["sha256_16"] = file_digest(DEFAULT_CHECKPOINT)
    info["bytes"] = DEFAULT_CHECKPOINT.stat().st_size
    if a.seconds is not None:
        info["make_target_seconds"] = round(a.seconds, 1)
    if a.rerun is not None:
        import torch

        mine = read_checkpoint(model)["state_dict"]
        other = read_checkpoint(a.rerun / "model.pt")["state_dict"]
        same = sum(k in other and torch.equal(v, other[k]) for k, v in mine.items())
        info["rerun"] = {"run": str(a.rerun), "tensors": len(mine), "identical": int(same)}
    info["machine"] = {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
    }
    out = DEFAULT_CHECKPOINT.with_suffix(".json")
    out.write_text(json.dumps(info, indent=1) + "\n")
    write_results(info)
    print(f"shipped {DEFAULT_CHECKPOINT} ({info['bytes']} bytes, sha256 {info['sha256_16']}) and {out.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
