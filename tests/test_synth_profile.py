"""`eagle synth --profile ego4d`: long clips, 3-6 query sets each, targets looked at several times."""

from __future__ import annotations

import json

from eagle_cli.cli.main import run_cli
from eagle_cli.synth.generate import PROFILES, SynthOptions, path_params


def test_path_params_scale_the_looks_with_clip_length():
    ego = SynthOptions(profile="ego4d")
    prof = PROFILES["ego4d"]
    # one look per 300 frames, at least three: 600 -> 3, 1500 -> 5, 2400 -> 8
    assert [path_params(ego, n).target_visits for n in (600, 1500, 2400)] == [3, 5, 8]
    assert path_params(ego, 600).target_segment_frames == prof.target_segment_frames
    plain = path_params(SynthOptions(), 2400)
    assert plain.target_visits == 3 and plain.target_segment_frames == (10, 24)  # the default profile
    assert ego.max_queries_per_clip == 6 and SynthOptions(queries_per_clip=2).max_queries_per_clip == 2


def test_ego4d_profile_dataset(tmp_path):
    out = tmp_path / "ego"
    rc = run_cli(["synth", "--out", str(out), "--profile", "ego4d", "--clips", "1", "--frames", "600",
                  "--resolution", "192x108", "--workers", "1", "--seed", "2"])
    assert rc == 0
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["options"]["profile"] == "ego4d"
    assert [c["num_frames"] for c in meta["clips"]] == [600]
    assert 3 <= meta["queries_requested"] <= 6
    for clip in meta["clips"]:
        assert 3 <= len(clip["queries"]) <= meta["queries_requested"]
        for q in clip["queries"]:
            s, e = q["response_track"]
            assert e < q["query_frame"] < clip["num_frames"]


def test_profile_is_checked(tmp_path, capsys):
    assert run_cli(["synth", "--out", str(tmp_path / "x"), "--profile", "ego5d"]) == 2
    assert "--profile 'ego5d'" in capsys.readouterr().err
