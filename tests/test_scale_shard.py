"""`--shard I/N` and `eagle merge` (local executor): the partition, sharded runs, merge errors."""

from __future__ import annotations

import copy
import json
import random
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from eagle_cli.cli.main import run_cli
from eagle_cli.errors import InputError
from eagle_cli.scale.shard import Shard, clip_weights, parse_shard, partition, shard_of_clips
from tests.scale_fixtures import (
    cache_files,
    predict,
    predict_all,
    predict_vq3d,
    preprocess,
    scale_set,  # noqa: F401 - the session fixture `ds`
)


def test_parse_shard():
    assert parse_shard("0/1") == Shard(0, 1) and parse_shard(" 3 / 8 ") == Shard(3, 8)
    assert parse_shard(None) is None
    for bad in ("8/8", "1/0", "-1/4", "a/b", "2", "1/2/3"):
        with pytest.raises(InputError, match="--shard"):
            parse_shard(bad)


@given(st.dictionaries(st.text("abcdef0123", min_size=1, max_size=6), st.integers(1, 5000), max_size=60),
       st.integers(1, 9), st.randoms(use_true_random=False))
def test_partition_is_a_balanced_partition_independent_of_order(weights, n, rnd):
    shards = partition(weights, n)
    assert len(shards) == n
    assert sorted(u for s in shards for u in s) == sorted(weights)  # every clip in exactly one shard
    items = list(weights.items())
    rnd.shuffle(items)
    assert partition(dict(items), n) == shards  # the file's order does not matter
    loads = [sum(weights[u] for u in s) for s in shards]
    if weights:  # greedy LPT: no shard exceeds the mean by more than one clip
        assert max(loads) <= sum(loads) / n + max(weights.values())


def test_shards_are_stable_when_the_annotation_file_is_reordered(ds):
    ann = json.loads((ds / "vq_val.json").read_text())
    shuffled = copy.deepcopy(ann)
    random.Random(1).shuffle(shuffled["videos"])
    for v in shuffled["videos"]:
        random.Random(2).shuffle(v["clips"])
    assert list(clip_weights(shuffled)) != list(clip_weights(ann)) or len(ann["videos"]) == 1
    for n in (1, 2, 3, 5):
        assert shard_of_clips(shuffled, n) == shard_of_clips(ann, n)
    w = clip_weights(ann)
    assert sorted(w.values()) == [1, 49, 49, 49]  # longest search windows [0, 49); 1 for the empty clip


def test_sharded_preprocess_covers_the_clips_once(ds, tmp_path):
    cache = tmp_path / "cache"
    owner = shard_of_clips(json.loads((ds / "vq_val.json").read_text()), 3)
    for i in range(3):
        assert preprocess(ds, cache, "--shard", f"{i}/3") == 0
        summary = json.loads((cache / f"preprocess_summary.shard-{i}-of-3.json").read_text())
        mine = sorted(u for u, k in owner.items() if k == i)
        assert sorted(c["clip_uid"] for c in summary["clips"]) == mine
    assert cache_files(cache) == cache_files(ds / "cache")


def test_merging_shards_equals_the_unsharded_run(ds, tmp_path):
    parts = []
    for i in range(3):
        part = tmp_path / f"part{i}.json"
        assert predict(ds, ds / "cache", part, "--shard", f"{i}/3") == 0
        assert json.loads(part.read_text())["shard"]["index"] == i
        parts.append(str(part))
    out = tmp_path / "merged.json"
    args = ["--annotations", str(ds / "vq_val.json"), "--out", str(out)]
    assert run_cli(["merge", *reversed(parts), *args]) == 0  # any order of the parts
    assert out.read_bytes() == (ds / "full.json").read_bytes()


def test_merge_takes_a_glob_of_the_parts_and_refuses_parts_of_different_configs(ds, tmp_path, capsys):
    """`eagle merge part*.json` as a shell expands it also names each part's saved run config
    (part0.json.config.json): those are skipped, and the merged file gets the run config an unsharded
    run saves, byte for byte. A part predicted with another config is refused, naming both hashes."""
    for i in range(3):
        assert predict(ds, ds / "cache", tmp_path / f"part{i}.json", "--shard", f"{i}/3") == 0
    given = sorted(str(p) for p in tmp_path.glob("part*.json"))
    assert sum(p.endswith(".config.json") for p in given) == 3 and len(given) == 6
    out = tmp_path / "merged.json"
    args = ["--annotations", str(ds / "vq_val.json"), "--out", str(out)]
    capsys.readouterr()
    assert run_cli(["merge", *given, *args]) == 0
    io = capsys.readouterr()
    assert "skipped 3 run config file(s)" in io.err and "from 3 part file(s)" in io.out
    assert out.read_bytes() == (ds / "full.json").read_bytes()
    assert Path(f"{out}.config.json").read_bytes() == Path(f"{ds / 'full.json'}.config.json").read_bytes()
    hashes = {json.loads((tmp_path / f"part{i}.json").read_text())["shard"]["config_hash"] for i in range(3)}
    assert hashes == {json.loads(Path(f"{ds / 'full.json'}.config.json").read_text())["config_hash"]}
    # shard 1 again, with another config
    other = tmp_path / "other" / "part1.json"
    assert predict(ds, ds / "cache", other, "--shard", "1/3", "--scan", "forward") == 0
    (other_hash,) = {json.loads(other.read_text())["shard"]["config_hash"]} - hashes
    out2 = tmp_path / "merged2.json"
    capsys.readouterr()
    parts = [str(tmp_path / "part0.json"), str(other), str(tmp_path / "part2.json")]
    assert run_cli(["merge", *parts, "--annotations", str(ds / "vq_val.json"), "--out", str(out2)]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert f"{other}: shard.config_hash: expected {next(iter(hashes))}, the config of" in err
    assert f"found {other_hash} (a run with another config)" in err and not out2.exists()
    # a run config alone is not a part file
    assert run_cli(["merge", f"{tmp_path / 'part0.json'}.config.json", *args, "--overwrite"]) == 2
    assert "every file given is a run config" in capsys.readouterr().err


def test_merge_names_a_missing_shard_and_fills_with_allow_missing(ds, tmp_path, capsys):
    ann = json.loads((ds / "vq_val.json").read_text())
    owner = shard_of_clips(ann, 3)
    lost = owner[max((u for u in owner), key=lambda u: clip_weights(ann)[u])]  # a shard with queries
    parts = []
    for i in range(3):
        if i != lost:
            part = tmp_path / f"part{i}.json"
            assert predict(ds, ds / "cache", part, "--shard", f"{i}/3") == 0
            parts.append(str(part))
    out = tmp_path / "merged.json"
    args = ["--annotations", str(ds / "vq_val.json"), "--out", str(out)]
    capsys.readouterr()
    assert run_cli(["merge", *parts, *args]) == 2
    err = capsys.readouterr().err
    assert f"missing shard(s): {lost}/3" in err and 'query_sets["1"]: expected a prediction' in err
    assert not out.exists()
    assert run_cli(["merge", *parts, *args, "--allow-missing"]) == 0
    merged, full = json.loads(out.read_text()), json.loads((ds / "full.json").read_text())
    for mv, fv in zip(merged["results"]["videos"], full["results"]["videos"], strict=True):
        for mc, fc in zip(mv["clips"], fv["clips"], strict=True):
            for mp, fp in zip(mc["predictions"], fc["predictions"], strict=True):
                for qid, track in fp["query_sets"].items():
                    want = {"bboxes": [], "score": 0.0} if owner[fc["clip_uid"]] == lost else track
                    assert mp["query_sets"][qid] == want
    assert run_cli(["validate", "--gt", str(ds / "vq_val.json"), "--pred", str(out)]) == 0


def test_merge_reports_duplicates_and_foreign_files(ds, tmp_path, capsys):
    full = ds / "full.json"
    out = tmp_path / "m.json"
    args = ["--annotations", str(ds / "vq_val.json"), "--out", str(out)]
    capsys.readouterr()
    assert run_cli(["merge", str(full), str(full), *args]) == 2
    err = capsys.readouterr().err
    assert "each query set in one part only" in err and f"also in {full}" in err
    bad = json.loads(full.read_text())
    bad["version"], bad["challenge"] = "0.0", "other"
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    assert run_cli(["merge", str(tmp_path / "bad.json"), *args]) == 2
    err = capsys.readouterr().err
    assert "bad.json: challenge: expected 'ego4d_vq2d_challenge', found 'other'" in err
    assert "bad.json: version: expected" in err and not out.exists()


def test_without_ray_the_ray_executor_says_how_to_install_it(ds, tmp_path):
    """`ray` made unimportable in a fresh interpreter: the error names the extra; local runs never import
    ray."""
    code = (
        "import sys\n"
        "sys.modules['ray'] = None\n"  # import ray -> ImportError, as when it is not installed
        "from eagle_cli.cli.main import run_cli\n"
        f"rc = run_cli(['predict', 'vq2d', '--annotations', {str(ds / 'vq_val.json')!r}, '--cache', "
        f"{str(ds / 'cache')!r}, '--out', {str(tmp_path / 'p.json')!r}, '--method', 'template', '--quiet', "
        "'--executor', 'ray'])\n"
        "assert rc == 2, rc\n"
        "del sys.modules['ray']\n"
        f"rc = run_cli(['predict', 'vq2d', '--annotations', {str(ds / 'vq_val.json')!r}, '--cache', "
        f"{str(ds / 'cache')!r}, '--out', {str(tmp_path / 'q.json')!r}, '--method', 'template', '--quiet'])\n"
        "assert rc == 0, rc\n"
        "assert 'ray' not in sys.modules, 'a local run imported ray'\n"
    )
    repo = Path(__file__).parents[1]
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=repo)
    assert r.returncode == 0, r.stderr
    assert "--executor ray needs Ray, an optional extra: pip install 'eagle-vq[ray]'" in r.stderr


def test_bad_scale_flags_are_named(ds, tmp_path, capsys):
    capsys.readouterr()
    assert predict(ds, ds / "cache", tmp_path / "p.json", "--shard", "3/3", "--executor", "dask",
                   "--cpus-per-task", "2") == 2
    err = capsys.readouterr().err
    assert "--shard" in err and "--executor: expected local or ray, found 'dask'" in err
    assert "--cpus-per-task: expected only with --executor ray" in err


def test_vq3d_shards_then_one_assembling_run_equal_the_unsharded_run(ds, tmp_path):
    full = tmp_path / "full" / "res.json"
    assert predict_vq3d(ds, ds / "full.json", full) == 0
    out = tmp_path / "sharded" / "res.json"
    for i in range(2):
        assert predict_vq3d(ds, ds / "full.json", out, "--shard", f"{i}/2") == 0
        assert not out.exists()  # a shard writes its clips' parts only
    parts = sorted(Path(f"{out}.parts").glob("*.json"))
    assert [p.name for p in parts] == sorted(p.name for p in Path(f"{full}.parts").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in parts]
    assert predict_vq3d(ds, ds / "full.json", out) == 0
    assert [p.stat().st_mtime_ns for p in parts] == stamps  # assembled from the saved clips
    assert out.read_bytes() == full.read_bytes()


def _records(pred2d: Path) -> dict[str, int]:
    """relative path -> mtime of every 2D record of PRED2D."""
    root = Path(f"{pred2d}.queries")
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in sorted(root.rglob("*.json"))}


def _details(res: Path) -> dict:
    """RESULTS.details.json's clips and queries without their timings."""
    d = json.loads(Path(f"{res}.details.json").read_text())
    for item in [*d["queries"], *d["clips"].values()]:
        for k in ("seconds", "geometry_seconds"):
            item.pop(k, None)
    return {"clips": d["clips"], "queries": d["queries"]}


def test_sharded_predict_all_then_one_assembling_run_equal_the_unsharded_run(ds, tmp_path, capsys):
    full2d, full3d = tmp_path / "full" / "pred2d.json", tmp_path / "full" / "res.json"
    assert predict_all(ds, full2d, full3d) == 0
    assert full2d.read_bytes() == (ds / "full.json").read_bytes()  # its 2D step is `predict vq2d`
    lifted = {q["track_source"] for q in json.loads(Path(f"{full3d}.details.json").read_text())["queries"]}
    assert lifted == {"record"}  # the 3D step reads the 2D records: where they live matters below
    d = tmp_path / "sharded"
    pred2d, out = d / "pred2d.json", d / "res.json"
    owner = shard_of_clips(json.loads((ds / "vq_val.json").read_text()), 3)
    for i in range(3):
        assert predict_all(ds, pred2d, out, "--shard", f"{i}/3") == 0
        assert not pred2d.exists() and not out.exists()  # a shard writes its parts only
        part = json.loads((d / f"pred2d.shard-{i}-of-3.json").read_text())
        assert part["shard"]["index"] == i
        clips = {c["clip_uid"] for v in part["results"]["videos"] for c in v["clips"]}
        assert clips == {u for u, k in owner.items() if k == i}
    records = _records(pred2d)
    assert list(records) == list(_records(full2d))  # all shards' records in the one shared folder
    # a shard rerun with --overwrite recomputes its own clips' records only
    assert predict_all(ds, pred2d, out, "--shard", "1/3", "--overwrite") == 0
    again = _records(pred2d)
    for rel, stamp in records.items():
        assert (again[rel] != stamp) == (owner[rel.split("/")[0]] == 1), rel
    # the VQ2D parts are `eagle merge` inputs too
    merged = tmp_path / "merged.json"
    parts = [str(p) for p in sorted(d.glob("pred2d.shard-*-of-3.json"))]
    assert len(parts) == 3
    assert run_cli(["merge", *parts, "--annotations", str(ds / "vq_val.json"), "--out", str(merged)]) == 0
    assert merged.read_bytes() == full2d.read_bytes()
    assert Path(f"{merged}.config.json").read_bytes() == Path(f"{full2d}.config.json").read_bytes()
    clip_parts = sorted(Path(f"{out}.parts").glob("*.json"))
    assert [p.name for p in clip_parts] == sorted(p.name for p in Path(f"{full3d}.parts").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in clip_parts]
    capsys.readouterr()
    assert predict_all(ds, pred2d, out) == 0  # the same command without --shard assembles
    assert f"(0 computed, {len(records)} reused)" in capsys.readouterr().err
    assert [p.stat().st_mtime_ns for p in clip_parts] == stamps  # no clip lifted again
    assert pred2d.read_bytes() == full2d.read_bytes()
    assert out.read_bytes() == full3d.read_bytes()
    assert _details(out) == _details(full3d)


def test_predict_all_names_bad_scale_flags(ds, tmp_path, capsys):
    capsys.readouterr()
    assert predict_all(ds, tmp_path / "p.json", tmp_path / "r.json", "--shard", "2/2",
                       "--gpus-per-task", "1") == 2
    err = capsys.readouterr().err
    assert "--shard" in err and "--gpus-per-task: expected only with --executor ray" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_leftover_temp_folders_are_found_in_one_scan(tmp_path):
    from eagle_cli.preprocess.cache import leftover_dirs, partial_dirs
    from eagle_cli.preprocess.clip import remove_stale_partials

    names = [".a.partial-1", ".a.partial-999999999", ".a.old-5", ".b[1].partial-7", ".ab.partial-3",
             "a", ".x"]
    for n in names:
        (tmp_path / n).mkdir()
    found = leftover_dirs(tmp_path)
    assert {k: sorted(p.name for p in v) for k, v in found.items()} == {
        "a": [".a.old-5", ".a.partial-1", ".a.partial-999999999"], "b[1]": [".b[1].partial-7"],
        "ab": [".ab.partial-3"]}
    assert [p.name for p in partial_dirs(tmp_path, "b[1]")] == [".b[1].partial-7"]  # no glob pattern
    remove_stale_partials(tmp_path, "a", found["a"])  # pids 1 (init, alive) stays; dead pid and old go
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".a.")) == [".a.partial-1"]
