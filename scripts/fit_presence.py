"""`make calibrate-presence`: fit the P(present) calibration of `postprocess.rule = presence` on the
development sets and write it to eagle_cli/vq2d/presence_calibration.json (slope, offset and what they
were fitted on). The config's defaults (`postprocess.presence_slope` / `presence_offset`) are these
values; tests/test_vq2d_presence.py checks that they agree.

    python scripts/fit_presence.py --set DATASET_DIR PRED.json [--set ...] [--curve presence] [--out F]
        [--leave-out-in-view]

Each DATASET_DIR holds vq_val.json and frame_truth.json; PRED.json is a finished `eagle predict vq2d`
run on it whose records carry the curve. Every searched frame counts with its `present` label, frames the
frame truth marks `in_view` (annotated absent, part of the target visible: data_schemas/frame_truth.py)
as absent; `--leave-out-in-view` leaves those out of the fit instead (measured, not shipped:
docs/accuracy.md).
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from data_schemas.frame_truth import read_frame_truth  # noqa: E402
from eagle_cli.config import EagleConfig  # noqa: E402
from eagle_cli.utils.io import atomic_write_json  # noqa: E402
from eagle_cli.vq2d.calibration import fit_presence_calibration, log_loss, presence_units  # noqa: E402
from eagle_cli.vq2d.queries import iter_query_specs  # noqa: E402
from eagle_cli.vq2d.records import record_path  # noqa: E402

OUT = ROOT / "eagle_cli" / "vq2d" / "presence_calibration.json"


def collect(ds: Path, pred: Path, curve: str, leave_out_in_view: bool = False
            ) -> tuple[np.ndarray, np.ndarray, dict]:
    """One dev set -> (u, labels, provenance) over the searched frames of its queries (without the in-view
    frames when `leave_out_in_view`)."""
    cfg = EagleConfig().postprocess
    ann_path = ds / "vq_val.json"
    ann = json.loads(ann_path.read_text())
    truth = read_frame_truth(ds / "frame_truth.json")["queries"]
    us, ys, n_q, n_view = [], [], 0, 0
    for spec in iter_query_specs(ann):
        rec = json.loads(record_path(pred, spec).read_text())
        if curve not in rec:
            raise SystemExit(f"{record_path(pred, spec)}: no {curve!r} curve "
                             "(predict with --set fusion.presence=query_match)")
        frames, u = presence_units(rec, spec, curve, cfg)
        entry = truth[spec.key]
        present = np.asarray(entry["present"], dtype=np.float64)
        in_view = np.asarray(entry.get("in_view") or [0] * present.size, dtype=bool)[frames]
        keep = ~in_view if leave_out_in_view else np.ones(frames.size, dtype=bool)
        us.append(u[keep])
        ys.append(present[frames][keep])
        n_q += 1
        n_view += int((~keep).sum())
    sha = hashlib.sha256(ann_path.read_bytes()).hexdigest()[:16]
    meta = json.loads((ds / "dataset.json").read_text()) if (ds / "dataset.json").is_file() else {}
    name = meta.get("plan_set") or meta.get("name") or ds.name
    return np.concatenate(us), np.concatenate(ys), {"dataset": str(name), "annotations_sha256": sha,
                                                     "queries": n_q, "frames": int(sum(len(u) for u in us)),
                                                     "in_view_frames_left_out": n_view}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", nargs=2, action="append", metavar=("DATASET_DIR", "PRED"), required=True)
    ap.add_argument("--name", action="append", default=None, help="a name per --set, for the metadata")
    ap.add_argument("--curve", default="presence")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--leave-out-in-view", action="store_true",
                    help="leave the frames the frame truth marks in_view out of the fit")
    args = ap.parse_args()
    us, ys, sets = [], [], []
    for k, (ds, pred) in enumerate(args.set):
        u, y, prov = collect(Path(ds), Path(pred), args.curve, args.leave_out_in_view)
        if args.name and k < len(args.name):
            prov["dataset"] = args.name[k]
        us.append(u)
        ys.append(y)
        sets.append(prov)
    u, y = np.concatenate(us), np.concatenate(ys)
    slope, offset = fit_presence_calibration(u, y)
    left_out = ", leaving out the frames their frame truth marks in_view" if args.leave_out_in_view else ""
    out = {
        "about": "P(present) = sigmoid(slope x u + offset), u = a frame's median-filtered score on its "
                 "query's own two-class scale (eagle_cli/vq2d/postprocess.py curve_units); fitted by "
                 f"scripts/fit_presence.py (make calibrate-presence) on the dev sets below only{left_out}",
        "curve": args.curve,
        "slope": round(slope, 4),
        "offset": round(offset, 4),
        "log_loss": round(log_loss(u, y, slope, offset), 4),
        "frames": int(u.size),
        "present_share": round(float(y.mean()), 4),
        "fitted_on": sets,
        "written": datetime.date.today().isoformat(),
    }
    atomic_write_json(Path(args.out), out, indent=2)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
