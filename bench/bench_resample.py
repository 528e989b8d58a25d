"""The GLM's antialiased shrinking of a frame's features: PyTorch's kernel against the banded products.

One frame's s4+s8 MobileNetV2 features (56 channels, 112 x 112 cells) shrunk to the sizes the GLM's scale
pyramid asks for (factor = the query's factor x 0.75 / 1 / 1.33). One torch thread, as each worker runs;
CPU milliseconds per call, the median of interleaved repeats (the machine is shared). Rows per factor:
`F.interpolate(..., antialias=True)`, `resample_bilinear` (channels first, as `resample_features` returns)
and `resample_bilinear_hwc` (channels last, what the GLM's response reads), and the largest difference
from PyTorch's values relative to their largest magnitude.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eagle_cli.model.resample import resample_bilinear, resample_bilinear_hwc  # noqa: E402

FACTORS = (0.375, 0.5, 0.665, 0.75, 0.9)
CHANNELS, SIDE = 56, 112


def _row(metric: str, value: float, unit: str, **extra: object) -> dict:
    return {"bench": "resample", "metric": metric, "value": float(value), "unit": unit, **extra}


def run(quick: bool) -> list[dict]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        x = torch.randn(1, CHANNELS, SIDE, SIDE, generator=torch.Generator().manual_seed(0)).relu()
        repeats = 10 if quick else 60
        rows = []
        for f in FACTORS:
            size = (round(SIDE * f), round(SIDE * f))
            calls = {
                "torch": lambda s=size: F.interpolate(x, size=s, mode="bilinear", align_corners=False,
                                                      antialias=True),
                "banded": lambda s=size: resample_bilinear(x, s, True),
                "banded_hwc": lambda s=size: resample_bilinear_hwc(x, s, True),
            }
            times: dict[str, list[float]] = {k: [] for k in calls}
            for fn in calls.values():
                fn()  # warm-up (and the band cache)
            for _ in range(repeats):
                for k, fn in calls.items():
                    t0 = time.process_time()
                    fn()
                    times[k].append(time.process_time() - t0)
            ref = calls["torch"]()
            err = float((calls["banded"]() - ref).abs().max() / ref.abs().max())
            extra = {"factor": f, "size": f"{SIDE}->{size[0]}"}
            for k, ts in times.items():
                rows.append(_row(f"{k}_ms.f{f}", 1000 * float(np.median(ts)), "ms (CPU)", **extra))
            rows.append(_row(f"speedup_hwc.f{f}", np.median(times["torch"]) / np.median(times["banded_hwc"]),
                             "x", **extra))
            rows.append(_row(f"max_rel_diff.f{f}", err, "", **extra))
        return rows
    finally:
        torch.set_num_threads(threads)


if __name__ == "__main__":
    for row in run("--quick" in sys.argv):
        print(f"{row['metric']:28s} {row['value']:10.4g} {row['unit']}")
