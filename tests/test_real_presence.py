"""Real frames, held-out tracking plans: the presence curve separates present from absent frames.

The curve is the visual crop's backbone features matched over each whole frame: the feature template's
score, which EAGLE's `fusion.presence=query_match` starts from (exactly, with
`fusion.presence_self_templates=0`: tests/test_model_query_match.py), so the template method measures
it at a third of EAGLE's cost. Three held-out splices (small objects,
0.5-2 % of the frame: a pedestrian twice, a deer's head), nothing tuned on them.

The threshold was measured once (2026-12-24, this CPU): mean presence AUC over the three queries
0.986 (per query 1.000, 0.959, 1.000); the test asks for 0.986 - 0.05, a drop of one query from 1.0 to 0.85.
Below that, the curve has lost the frame-level separation the presence rule relies on.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from data_schemas.frame_truth import read_frame_truth
from eagle_cli.cli.main import run_cli
from eagle_cli.datasets.real_tracking import build_tracking_dataset
from eagle_cli.vq2d.diagnose import diagnose_record
from eagle_cli.vq2d.queries import iter_query_specs
from eagle_cli.vq2d.records import record_path
from tests.real_fixtures import preprocess_spliced

PLANS = ["otb_human3__otb_deer_10", "otb_crossing__otb_deer_12", "otb_deer__otb_human3_8"]
MEASURED = 0.986  # per query 1.000, 0.959, 1.000
MARGIN = 0.05


@pytest.mark.slow
def test_presence_auc_on_held_out_real_frames(tmp_path: Path, shared: Path) -> None:
    out = tmp_path / "set"
    build_tracking_dataset(shared / "data" / "real", out, plan_set="heldout", seed=0, clips=PLANS)
    assert preprocess_spliced(out) == 0
    pred = tmp_path / "pred.json"
    rc = run_cli(["predict", "vq2d", "--annotations", str(out / "vq_val.json"), "--cache", str(out / "cache"),
                  "--out", str(pred), "--method", "template", "--backbone", "mobilenetv2", "--quiet"])
    assert rc == 0
    ann = json.loads((out / "vq_val.json").read_text())
    truth = read_frame_truth(out / "frame_truth.json")["queries"]
    aucs = []
    for video in ann["videos"]:
        for clip in video["clips"]:
            for ai, a in enumerate(clip["annotations"]):
                for qid, qs in a["query_sets"].items():
                    spec = next(s for s in iter_query_specs(ann) if s.key == f"{clip['clip_uid']}/{ai}_{qid}")
                    rec = json.loads(record_path(pred, spec).read_text())
                    assert rec["presence"] == rec["scores"]
                    aucs.append(diagnose_record(rec, qs, truth[spec.key]["present"]).presence_auc)
    print("presence AUC per query:", [round(a, 4) for a in aucs], "mean", round(float(np.mean(aucs)), 4))
    assert len(aucs) == len(PLANS)
    assert float(np.mean(aucs)) >= MEASURED - MARGIN
