"""bench/bench_long.py --merge: a rerun of some parts replaces exactly their sets' rows."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_long import merge_rows  # noqa: E402


def test_merge_replaces_the_rerun_sets_and_keeps_the_others_with_their_dates():
    old = {"date": "2026-12-01", "wall_s": 100.0, "rows": [
        {"set": "ego4d", "metric": "fps", "value": 50.0},
        {"set": "ego4d_early", "metric": "fps", "value": 6.0},
        {"set": "ego4d_early", "metric": "stale_only", "value": 1.0},
    ]}
    fresh = [{"set": "ego4d_early", "metric": "fps", "value": 31.0}]
    new = {"date": "2026-12-24", "wall_s": 7.0, "rows": fresh}
    got = merge_rows(old, new)
    assert got["rows"] == [{"set": "ego4d", "metric": "fps", "value": 50.0},
                           {"set": "ego4d_early", "metric": "fps", "value": 31.0}]
    assert got["set_dates"] == {"ego4d": "2026-12-01", "ego4d_early": "2026-12-24"}
    assert got["date"] == "2026-12-24" and got["wall_s"] == 7.0
    # a second merge keeps the first one's per-set dates
    again = merge_rows(got, {"date": "2026-12-25", "wall_s": 1.0, "rows": [{"set": "len600", "metric": "fps",
                                                                           "value": 40.0}]})
    assert again["set_dates"] == {"ego4d": "2026-12-01", "ego4d_early": "2026-12-24", "len600": "2026-12-25"}
    assert len(again["rows"]) == 3
