"""The early stop of a backward scan: the rule on hand-worked presence curves, the config check, and a
real scan that ends early and keeps only the frames it scanned."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.vq2d.postprocess import early_stop_reached, select_presence_window
from eagle_cli.vq2d.queries import iter_query_specs
from eagle_cli.vq2d.records import record_path
from tests.tiny_clip import make_tiny_dataset

CFG = EagleConfig().with_overrides(["fusion.presence=query_match", "postprocess.rule=presence",
                                   "schedule.early_stop=true"])
POST, SCH = CFG.postprocess, CFG.schedule


def _curve(window: tuple[int, int], qf: int = 200) -> np.ndarray:
    s = np.zeros(qf)
    s[window[0] : window[1] + 1] = 1.0
    return s


def test_stop_once_enough_absence_lies_before_a_confident_window():
    # a two-level curve: the split puts the levels at u = -1/2 and +1/2, so with the shipped calibration
    # the window's P = sigmoid(slope / 2 + offset) >= 0.9 and the rest's P < presence_extend (0.3)
    assert (SCH.early_stop_presence, SCH.early_stop_absent, SCH.early_stop_min_frames) == (0.9, 50, 150)
    p_hi = 1 / (1 + np.exp(-(POST.presence_slope / 2 + POST.presence_offset)))
    p_lo = 1 / (1 + np.exp(-(-POST.presence_slope / 2 + POST.presence_offset)))
    assert p_hi >= SCH.early_stop_presence and p_lo < POST.presence_extend
    s = _curve((180, 189))
    for f0, expect in ((50, True), (51, False)):  # 150 frames scanned, then 149 (< early_stop_min_frames)
        fr = np.arange(f0, 200)
        assert early_stop_reached(fr, s[f0:], POST, SCH, 200) is expect
    # the window at 60-69, scanned from 40: 160 frames, but only 20 before the window (< 50)
    s2 = _curve((60, 69))
    assert not early_stop_reached(np.arange(40, 200), s2[40:], POST, SCH, 200)
    assert early_stop_reached(np.arange(10, 200), s2[10:], POST, SCH, 200)  # 50 absent frames before it


def test_no_stop_when_the_stretch_before_the_window_is_not_all_absent():
    s = _curve((180, 189))
    s[120:123] = 1.0  # an earlier occurrence, ending 57 frames before the window: outside its 50 (130-179)
    assert early_stop_reached(np.arange(20, 200), s[20:], POST, SCH, 200)
    s[140:143] = 1.0  # now one lies inside the 50 frames before the window (130-179)
    assert not early_stop_reached(np.arange(20, 200), s[20:], POST, SCH, 200)
    assert not early_stop_reached(np.arange(0, 200), np.zeros(200), POST, SCH, 200)  # nothing present


def test_the_window_the_stop_relies_on_is_the_one_the_rule_picks():
    s = _curve((180, 189))
    s[60:70] = 1.0
    fr = np.arange(20, 200)
    assert early_stop_reached(fr, s[20:], POST, SCH, 200)
    lo, hi, *_ = select_presence_window(fr, s[20:], POST, 200)
    assert (fr[lo], fr[hi]) == (180, 189)  # on the partial curve: the most recent occurrence
    lo_full, hi_full, *_ = select_presence_window(np.arange(200), s, POST, 200)
    assert (lo_full, hi_full) == (180, 189)  # and on the whole curve the same


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("early") / "ds"
    make_tiny_dataset(ds, clips=1, queries=2, frames=80, seed=4)
    return ds


PRESENCE = ["--set", "backbone.image_size=224", "--set", "fusion.presence=query_match",
            "--set", "postprocess.rule=presence", "--set", "fusion.presence_self_templates=0"]


def _records(ds: Path, out: Path, *extra: str) -> dict[str, dict]:
    rc = run_cli(["predict", "vq2d", "--annotations", str(ds / "vq_val.json"), "--cache", str(ds / "cache"),
                  "--out", str(out), "--quiet", *PRESENCE, *extra])
    assert rc == 0
    specs = list(iter_query_specs(json.loads((ds / "vq_val.json").read_text())))
    return {s.key: (s, json.loads(record_path(out, s).read_text())) for s in specs}


def test_a_scan_stops_early_and_keeps_the_frames_it_scanned(tiny, tmp_path):
    full = _records(tiny, tmp_path / "full.json")
    never = _records(tiny, tmp_path / "never.json", "--set", "schedule.early_stop=true",
                     "--set", "schedule.early_stop_min_frames=100000")
    eager = _records(tiny, tmp_path / "eager.json", "--set", "schedule.early_stop=true",
                     "--set", "schedule.early_stop_min_frames=8", "--set", "schedule.early_stop_absent=1",
                     "--set", "schedule.early_stop_presence=0.5")
    for key, (spec, rec) in full.items():
        assert rec["frames"] == list(range(spec.query_frame))
        _, rec_never = never[key]
        assert rec_never["frames"] == rec["frames"] and rec_never["scores"] == rec["scores"]
        assert rec_never["timings"]["early_stop"] == 0
    stopped = [(spec, rec) for spec, rec in (v for v in eager.values()) if rec["timings"]["early_stop"] == 1]
    assert stopped, "no query stopped early with the eager settings"
    for spec, rec in stopped:
        n = len(rec["frames"])
        assert 8 <= n < spec.query_frame
        assert rec["frames"] == list(range(spec.query_frame - n, spec.query_frame))  # the newest frames
        # the frames it did scan got the same per-frame results as the full scan's
        full_rec = full[spec.key][1]
        assert rec["scores"] == full_rec["scores"][-n:]


def test_early_stop_needs_the_presence_rule(tiny, tmp_path, capsys):
    rc = run_cli(["predict", "vq2d", "--annotations", str(tiny / "vq_val.json"), "--cache",
                  str(tiny / "cache"), "--out", str(tmp_path / "p.json"), "--quiet",
                  "--set", "schedule.early_stop=true"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "fusion.presence" in err and "postprocess.rule" in err and "query_match" in err
    assert not (tmp_path / "p.json").exists()
