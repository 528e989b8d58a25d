"""docs/images/ltmu_in_view.png: held-out ltmu_yamaha frames whose box is `nan` (absent) although part of
the motorbike is in view (`eagle_cli.datasets.real_tracking.LTMU_IN_VIEW`).

    python scripts/ltmu_in_view_figure.py [--shared ../shared] [--out docs/images/ltmu_in_view.png]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from eagle_cli.datasets.real_tracking import LTMU, LTMU_IN_VIEW, LTMU_SPLIT  # noqa: E402

SHOWN = (590, 594, 618, 642, 744, 882, 894, 1014)  # held-out positions, all in LTMU_IN_VIEW
TILE = (240, 180)


def tile(frames: Path, lines: list[str], pos: int) -> np.ndarray:
    """One labelled thumbnail; refuses a position that is not an in-view nan frame."""
    if pos not in LTMU_IN_VIEW or not math.isnan(float(lines[pos].split(",")[0])):
        raise SystemExit(f"{LTMU} frame {pos}: not an in-view frame with a nan box")
    img = cv2.resize(cv2.imread(str(frames / f"{pos:05d}.jpg")), TILE, interpolation=cv2.INTER_AREA)
    cv2.rectangle(img, (0, 0), (TILE[0] - 1, 22), (0, 0, 0), -1)
    cv2.putText(img, f"{pos:05d}: nan (absent)", (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 255, 255), 1,
                cv2.LINE_AA)
    return img


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shared", default=str(ROOT.parent / "shared"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "images" / "ltmu_in_view.png"))
    args = ap.parse_args()
    seq = Path(args.shared) / "data" / "real" / LTMU
    lines = (seq / "groundtruth.txt").read_text().splitlines()
    if any(p < LTMU_SPLIT for p in SHOWN):
        raise SystemExit(f"SHOWN must be held-out positions (>= {LTMU_SPLIT})")
    tiles = [tile(seq / "frames", lines, p) for p in SHOWN]
    grid = np.vstack([np.hstack(tiles[:4]), np.hstack(tiles[4:])])
    cv2.imwrite(args.out, grid, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
