"""scripts/fit_presence.py (`make calibrate-presence`): every searched frame is in the fit with its present
label (in-view frames as absent, the shipped fit); `--leave-out-in-view` leaves the in-view ones out."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

from data_schemas.frame_truth import write_frame_truth
from eagle_cli.config import EagleConfig
from eagle_cli.vq2d.calibration import presence_units
from eagle_cli.vq2d.queries import iter_query_specs
from eagle_cli.vq2d.records import record_path

ROOT = Path(__file__).resolve().parents[1]
BOX = [10.0, 20.0, 50.0, 50.0]


def _script():
    spec = importlib.util.spec_from_file_location("fit_presence", ROOT / "scripts" / "fit_presence.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def _gt(frame: int) -> dict:
    return {"frame_number": frame, "x": 10, "y": 20, "width": 40, "height": 30, "original_width": 200,
            "original_height": 100}


def _dataset(root: Path, in_view: list[int] | None) -> tuple[Path, Path, dict]:
    qs = {"is_valid": True, "query_frame": 6, "visual_crop": _gt(7), "response_track": [_gt(3), _gt(4)]}
    clip = {"clip_uid": "c", "annotations": [{"query_sets": {"1": qs}}]}
    ann = {"videos": [{"video_uid": "v", "clips": [clip]}]}
    (root / "vq_val.json").write_text(json.dumps(ann))
    present = [0, 0, 0, 1, 1, 0, 0, 1, 0]
    entry = {"present": present, "boxes": [BOX if p else None for p in present]}
    if in_view is not None:
        entry["in_view"] = in_view
    write_frame_truth(root / "frame_truth.json", {"c/0_1": entry})
    pred = root / "pred.json"
    rec = {"frames": [0, 1, 2, 3, 4, 5], "presence": [0.1, 0.7, 0.2, 0.9, 0.8, 0.3]}
    path = record_path(pred, next(iter_query_specs(ann)))
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(rec))
    return root, pred, rec


def test_in_view_frames_are_left_out_of_the_fit(tmp_path):
    fit = _script()
    plain = tmp_path / "plain"
    plain.mkdir()
    ds, pred, rec = _dataset(plain, None)
    u_all, y_all, prov = fit.collect(ds, pred, "presence")
    spec = next(iter_query_specs(json.loads((ds / "vq_val.json").read_text())))
    _, u_ref = presence_units(rec, spec, "presence", EagleConfig().postprocess)
    assert u_all.tolist() == u_ref.tolist() and y_all.tolist() == [0, 0, 0, 1, 1, 0]
    assert prov["frames"] == 6 and prov["in_view_frames_left_out"] == 0
    marked = tmp_path / "marked"
    marked.mkdir()
    ds, pred, _ = _dataset(marked, [0, 1, 0, 0, 0, 1, 0, 0, 0])  # frames 1 and 5: absent, partly in view
    u, y, prov = fit.collect(ds, pred, "presence")
    assert u.tolist() == u_all.tolist() and y.tolist() == y_all.tolist()  # the default: in view = absent
    assert prov["in_view_frames_left_out"] == 0
    u, y, prov = fit.collect(ds, pred, "presence", leave_out_in_view=True)
    keep = np.array([1, 0, 1, 1, 1, 0], bool)
    assert u.tolist() == u_all[keep].tolist() and y.tolist() == [0, 0, 1, 1]
    assert prov["frames"] == 4 and prov["in_view_frames_left_out"] == 2
