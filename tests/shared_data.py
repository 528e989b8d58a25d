"""The real video frames the real-imagery tests read, and the check `make test` runs first.

They live outside the repository, in the project's shared data folder: `../shared/data/real` beside the
checkout, or `$EAGLE_SHARED/data/real`. A plain clone has no such folder; the tests that need it (the
`shared` fixture, tests/conftest.py) then fail, never skip, and so does `make test`, up front, with one
message naming what is missing and where it goes:

    .venv/bin/python -m tests.shared_data    # exit 0: all there; exit 1: the message

Stdlib only, so that it runs before anything else is imported.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ENV = "EAGLE_SHARED"

DAVIS_SEQUENCES = (
    "blackswan", "bmx-trees", "breakdance", "camel", "car-roundabout", "car-shadow", "cows", "dance-twirl",
    "dog", "drift-chicane", "drift-straight", "goat", "horsejump-high", "kite-surf", "libby",
    "motocross-jump", "paragliding-launch", "parkour", "scooter-black", "soapbox",
)
OTB = "OTB-100 sequence {} (frames/, groundtruth.txt)"
# folder of data/real -> (what it is: its public benchmark, the paths inside it that the tests read)
REAL_FOLDERS: dict[str, tuple[str, tuple[str, ...]]] = {
    "davis2016": ("DAVIS 2016: the 20 validation sequences, <sequence>/frames/*.jpg and masks/*.png",
                  tuple(f"{s}/{sub}" for s in DAVIS_SEQUENCES for sub in ("frames", "masks"))),
    "vot_bag": ("VOT challenge sequence bag (%08d.jpg, groundtruth.txt)",
                ("00000001.jpg", "groundtruth.txt")),
    "ltmu_yamaha": ("VOT-LT 2018 (long-term) sequence yamaha, as the LTMU repository ships it (frames/, "
                    "groundtruth.txt)", ("frames", "groundtruth.txt")),
    **{f"otb_{s}": (OTB.format(name), ("frames", "groundtruth.txt"))
       for s, name in (("coke", "Coke"), ("crossing", "Crossing"), ("deer", "Deer"), ("human3", "Human3"),
                       ("lemming", "Lemming"), ("mountainbike", "MountainBike"))},
}


def shared_dir() -> Path:
    """The shared data folder: $EAGLE_SHARED, else ../shared beside the repository."""
    env = os.environ.get(ENV)
    return Path(env) if env else REPO.parent / "shared"


def real_dir() -> Path:
    return shared_dir() / "data" / "real"


def missing_real_data(real: Path | None = None) -> list[str]:
    """The folders of data/real that are absent or incomplete, each as 'folder/ (what it is)'."""
    real = real_dir() if real is None else real
    out = []
    for name, (what, needed) in REAL_FOLDERS.items():
        gone = [p for p in needed if not (real / name / p).exists()]
        if gone:
            part = "" if len(gone) == len(needed) else f"; {len(gone)} of its {len(needed)} paths missing, " \
                f"e.g. {gone[0]}"
            out.append(f"{name}/ ({what}{part})")
    return out


def missing_message(real: Path | None = None) -> str | None:
    """None when every folder is there, else the one message: what is missing, where it goes."""
    real = real_dir() if real is None else real
    missing = missing_real_data(real)
    if not missing:
        return None
    where = str(real)
    if not os.environ.get(ENV):
        where += f" (../shared/data/real beside the repository, or set {ENV} to the folder with data/real)"
    lines = [f"real test data missing: {len(missing)} of the {len(REAL_FOLDERS)} folders of {where}:"]
    lines += [f"  - {m}" for m in missing]
    lines.append("  The real-imagery tests read these frames and fail (never skip) without them. They come "
                 "from the public benchmarks named above; README.md, 'Real test data', says where they go "
                 "and where to get them.")
    return "\n".join(lines)


def main() -> int:
    msg = missing_message()
    if msg is None:
        return 0
    print(f"error: {msg}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
