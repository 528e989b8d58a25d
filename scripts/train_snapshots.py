"""Run an `eagle train` command and keep a copy of its checkpoint at chosen iterations (for learning curves).

    python scripts/train_snapshots.py RUN_DIR [K ...] -- eagle train ... --out RUN_DIR ...

`eagle train` rewrites RUN_DIR/checkpoint.pt atomically every `train.checkpoint_every` iterations; this
watches it and writes RUN_DIR/it<K>.pt (the same bytes) when the checkpoint it holds is of iteration K. Each
K must be a multiple of train.checkpoint_every. Exits with the training command's status, and non-zero when
a requested snapshot was never seen (and is not already there from an earlier run).
"""

from __future__ import annotations

import io
import subprocess
import sys
import time
from pathlib import Path


def checkpoint_iteration(data: bytes) -> int:
    """The training iteration recorded in a checkpoint.pt's bytes."""
    import torch

    return int(torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)["train"]["iteration"])


def main(argv: list[str]) -> int:
    if "--" not in argv or argv.index("--") < 1:
        print(__doc__, file=sys.stderr)
        return 2
    cut = argv.index("--")
    run, wanted, cmd = Path(argv[0]), {int(k) for k in argv[1:cut]}, argv[cut + 1 :]
    ckpt = run / "checkpoint.pt"
    todo = {k for k in wanted if not (run / f"it{k}.pt").is_file()}
    import torch  # noqa: F401 - imported before the run starts, so that the first poll is not seconds late

    proc = subprocess.Popen(cmd)
    seen = None
    while True:
        done = proc.poll() is not None
        try:
            stamp = ckpt.stat().st_mtime_ns
        except FileNotFoundError:
            stamp = None
        if stamp is not None and stamp != seen:
            seen = stamp
            data = ckpt.read_bytes()  # one read: a rename meanwhile cannot mix two checkpoints
            k = checkpoint_iteration(data)
            if k in todo:
                tmp = run / f".it{k}.pt.tmp"
                tmp.write_bytes(data)
                tmp.replace(run / f"it{k}.pt")
                todo.discard(k)
        if done:
            break
        time.sleep(0.5)
    if proc.returncode == 0 and todo:
        print(f"snapshots never seen (not multiples of train.checkpoint_every?): {sorted(todo)}",
              file=sys.stderr)
        return 1
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
