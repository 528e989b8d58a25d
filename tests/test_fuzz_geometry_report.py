"""Seeded fuzzing of `eagle geometry ego4d` and `eagle report` with damaged inputs and bad output paths, and
the real-data check of `make test` (tests/shared_data.py).

Every run must end with exit 0 and the right result, or exit 2 and exactly one `error:` line, never a
traceback; it leaves no temporary file, writes nothing outside what it is meant to write (no sidecar
outside --out, no empty OUT/img/, no report folder after a failure) and never changes a protected file
(an input, a page it did not write, a sidecar it keeps). Each case is one test, named by its seed (kind
and case number), so a failure can be replayed. The last tests break a check on purpose (monkeypatched
to a no-op) and show that the same case then fails.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import subprocess
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.vq3d.given import load_sidecar
from tests.report_fixture import make_run
from tests.test_geometry_ego4d import random_poses

SEED = 32
N = 4  # poses per clip
K_SMALL = np.array([[20.0, 0.0, 7.5], [0.0, 20.0, 5.5], [0.0, 0.0, 1.0]])  # 16 x 12 images (pixel centres)
UIDS = ("clipA", "clipB")
FLAGS = [True, True, False, True]
ABS = "@ABS@"  # stands for an absolute path inside the test's folder (filled in per case)


# ------------------------------------------------------------------ shared invariants
def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int | None, str]:
    """run_cli in-process; (exit code or None after an exception, stdout + stderr with any traceback)."""
    try:
        rc, tb = run_cli(argv), ""
    except BaseException:  # noqa: BLE001 - an escaped exception is the failure this suite looks for
        rc, tb = None, traceback.format_exc()
    cap = capsys.readouterr()
    return rc, cap.out + cap.err + tb


def _snapshot(root: Path) -> dict[str, str]:
    """Every file (content hash) and folder ('dir') under root."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = "dir" if p.is_dir() else hashlib.sha1(p.read_bytes()).hexdigest()
    return out


def _temp_files(root: Path) -> list[str]:
    return [str(p) for p in root.rglob("*")
            if p.name.endswith(".tmp") or p.name.startswith(".eagle-write-test") or ".report-" in p.name]


def _check(rc: int | None, text: str, want: str, root: Path, before: dict[str, str], allowed: str | None,
           protected: dict[str, str]) -> None:
    """The invariants of one run. want: 'ok', 'error' or 'either'; allowed: the only top-level entry of
    root that may be new or changed (the output), or None; protected: {path: hash} that must not change."""
    assert "Traceback" not in text, text
    assert not _temp_files(root), _temp_files(root)
    for path, digest in protected.items():
        assert Path(path).is_file() and hashlib.sha1(Path(path).read_bytes()).hexdigest() == digest, (
            f"protected file changed: {path}\n{text}")
    after = _snapshot(root)
    changed = sorted(k for k in set(after) | set(before) if after.get(k) != before.get(k))
    outside = [k for k in changed if allowed is None or k.split(os.sep)[0] != allowed]
    assert not outside, f"written outside the output: {outside}\n{text}"
    assert rc in (0, 2), (rc, text)
    if want != "either":
        assert rc == (0 if want == "ok" else 2), (rc, want, text)
    errors = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert len(errors) == (1 if rc == 2 else 0), text


def _digest(p: Path) -> str:
    return hashlib.sha1(p.read_bytes()).hexdigest()


def _full_disk(monkeypatch: pytest.MonkeyPatch, after: int) -> None:
    """Every atomic write syncs its temp file (eagle_cli.utils.io): the sync number `after` + 1 onwards
    fails as a full disk does."""
    calls = {"n": 0}
    real = os.fsync

    def fsync(fd: int) -> None:
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


# ------------------------------------------------------------------ geometry ego4d
def _release(root: Path, rng: np.random.Generator) -> dict[str, Any]:
    """A tiny release in both layouts: poses.json, tree/<uid>/egovideo/..., k.txt, depth/, vq3d_val.json."""
    root.mkdir(parents=True, exist_ok=True)
    poses = {u: random_poses(rng, N) for u in UIDS}
    data = {u: {"camera_poses": p.tolist(), "good_poses": list(FLAGS)} for u, p in poses.items()}
    intr = root / "k.txt"
    np.savetxt(intr, K_SMALL)
    depth = root / "depth"
    depth.mkdir()
    for u in UIDS:
        np.save(depth / f"{u}.npy", rng.uniform(0.5, 5.0, (N, 12, 16)).astype(np.float32))
    tree = root / "tree"
    for u, p in poses.items():
        d = tree / u / "egovideo" / "superglue_track" / "poses"
        d.mkdir(parents=True)
        np.save(d / "cameras_pnp_triangulation.npy", p)
        np.save(d / "good_pose_reprojection.npy", np.array(FLAGS))
        np.savetxt(tree / u / "egovideo" / "intrinsics.txt", K_SMALL)
    ann = {"version": "1", "date": "x", "description": "x", "manifest": "x", "videos": [
        {"video_uid": "v", "clips": [{"clip_uid": u, "annotations": []} for u in UIDS]}]}
    (root / "vq3d_val.json").write_text(json.dumps(ann))
    return {"data": data, "json": root / "poses.json", "intr": intr, "depth": depth, "tree": tree,
            "ann": root / "vq3d_val.json", "ann_data": ann}


def _pose(rng: np.random.Generator, rows: int = 3) -> list[list[float]]:
    return random_poses(rng, 1)[0].tolist() + ([[0.0, 0.0, 0.0, 1.0]] if rows == 4 else [])


POSES_VARIANTS = [
    lambda rng: {"0": _pose(rng)}, lambda rng: "poses", lambda rng: 7, lambda rng: None, lambda rng: [],
    lambda rng: [[1, 2]] * N, lambda rng: [_pose(rng), _pose(rng, 4), _pose(rng), _pose(rng)],
    lambda rng: [[[str(v) for v in row] for row in _pose(rng)]] * N,
    lambda rng: [[[float("nan")] * 4] * 3] * N, lambda rng: [_pose(rng, 4) for _ in range(N)],  # last: ok
]
FLAGS_VARIANTS: list[tuple[Any, str]] = [
    ({"0": True}, "error"), ("yes", "error"), ([True] * (N - 1), "error"), (["true"] * N, "error"),
    (None, "error"), ([2] * N, "error"), ([1, 0, 1, 1], "ok"), ([True] * (N + 1), "error"),
]
KEY_VARIANTS: list[tuple[str, str]] = [
    ("../escaped_clip", "error"), ("a/b", "error"), ("..", "error"), (".", "error"), ("", "error"),
    ("x y", "error"), (ABS, "error"), ("sub\\..\\x", "error"), ("clipC.v2_final-1", "ok"),
]
INTRINSICS_VARIANTS: list[tuple[str, str]] = [
    ("20 0 -3.5\n0 20 5.5\n0 0 1\n", "error"), ("20 0 7.5\n0 20 -0.5\n0 0 1\n", "error"),
    ("0 0 7.5\n0 20 5.5\n0 0 1\n", "error"), ("20 0 7.5\n0 20 5.5\n0 0\n", "error"),
    ("garbage\n", "error"), ("20 0 nan\n0 20 5.5\n0 0 1\n", "error"),
    ("20 0 7.5\n0 20 5.5\n1 0 1\n", "error"), ("", "error"), ("20 0 7.5\n0 20 5.5\n0 0 1\n", "ok"),
]


def _depth_variant(path: Path, rng: np.random.Generator, k: int) -> str:
    """Replace the depth file at `path` with variant k; the expected outcome."""
    arr = rng.uniform(0.5, 5.0, (N, 12, 16)).astype(np.float32)
    if k == 0:
        path.write_bytes(rng.bytes(300))
    elif k == 1:
        np.save(path, arr)
        path.write_bytes(path.read_bytes()[:90])
    elif k == 2:
        np.save(path, arr)
        path.write_bytes(path.read_bytes()[:-40])
    elif k == 3:
        with open(path, "wb") as fh:
            np.savez(fh, depth=arr)
    elif k == 4:
        np.save(path, np.array([{"a": 1}] * 3, dtype=object), allow_pickle=True)
    elif k == 5:
        np.save(path, arr[:, :, :15])
    elif k == 6:
        arr[2, 3, 4] = np.nan
        np.save(path, arr)
    elif k == 7:
        arr[1, 0, 0] = -1.0
        np.save(path, arr)
    elif k == 8:
        path.write_bytes(b"")
    elif k == 9:
        np.save(path, (arr * 100).astype(np.int16))
        return "ok"
    else:
        path.unlink()  # no depth for this clip: a poses-only sidecar
        return "ok"
    return "error"


def _expected_sidecars(out: Path, inp: dict[str, Any], uids: list[str]) -> None:
    """The sidecars of a run that succeeded equal what the inputs say."""
    for u in uids:
        sc = load_sidecar(out, u)
        entry = inp["data"][u]
        poses = np.asarray(entry["camera_poses"], float)[:, :3, :]
        valid = np.asarray(entry["good_poses"], bool)
        assert sc.image_size == (16, 12) and sc.K[0, 2] == 8.0 and sc.K[1, 2] == 6.0
        assert np.array_equal(sc.valid, valid) and np.allclose(sc.c2w[valid, :3, :], poses[valid])
        assert np.allclose(sc.c2w[~valid], np.eye(4))
        dfile = inp["depth"] / f"{u}.npy"
        assert sc.has_depth == dfile.is_file()
        if sc.has_depth:
            assert np.array_equal(sc.depth_maps()[0], np.load(dfile).astype(np.float16))


# kind -> its number of variants: case c of a kind runs variant c (the rng, seeded by kind and case, draws
# the poses, depths, truncation points)
GEO_VARIANTS = {"poses": len(POSES_VARIANTS), "flags": len(FLAGS_VARIANTS), "clip_key": len(KEY_VARIANTS),
                "depth": 11, "intrinsics": len(INTRINSICS_VARIANTS), "annotations": 3, "tree": 5,
                "out_path": 6, "existing": 2, "full_disk": 2}
GEO_KINDS = tuple(GEO_VARIANTS)


def geometry_case(kind: str, case: int, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                  monkeypatch: pytest.MonkeyPatch, variant: int | None = None) -> None:
    rng = np.random.default_rng([SEED, GEO_KINDS.index(kind), case])
    inp = _release(tmp_path / "in", rng)
    data = inp["data"]
    out = tmp_path / "out"
    want, allowed, protected, layout = "ok", "out", {}, "json"
    extra: list[str] = []
    uids = list(UIDS)

    def pick(n: int) -> int:  # every variant in turn; the rng draws the data
        return (variant if variant is not None else case) % n

    if kind == "poses":
        k = pick(len(POSES_VARIANTS))
        data["clipB"]["camera_poses"] = POSES_VARIANTS[k](rng)
        want = "ok" if k == len(POSES_VARIANTS) - 1 else "error"
    elif kind == "flags":
        data["clipB"]["good_poses"], want = FLAGS_VARIANTS[pick(len(FLAGS_VARIANTS))]
    elif kind == "clip_key":
        key, want = KEY_VARIANTS[pick(len(KEY_VARIANTS))]
        key = str(tmp_path / "abs_escape") if key == ABS else key
        data[key] = {"camera_poses": [_pose(rng) for _ in range(N)], "good_poses": [True] * N}
        uids.append(key)
    elif kind == "depth":
        want = _depth_variant(inp["depth"] / "clipB.npy", rng, pick(GEO_VARIANTS["depth"]))
    elif kind == "intrinsics":
        text, want = INTRINSICS_VARIANTS[pick(len(INTRINSICS_VARIANTS))]
        inp["intr"].write_text(text)
    elif kind == "annotations":
        k = pick(GEO_VARIANTS["annotations"])
        ann = inp["ann_data"]
        if k == 0:
            ann["videos"][0]["clips"][1]["clip_uid"] = "../clipB"
            want = "error"
        elif k == 1:
            ann["videos"][0]["clips"] = ann["videos"][0]["clips"][:1]  # only clipA
            uids = ["clipA"]
        else:
            ann["videos"][0]["clips"].append({"clip_uid": "clip-missing", "annotations": []})
        inp["ann"].write_text(json.dumps(ann))
        extra += ["--annotations", str(inp["ann"])]
    elif kind == "tree":
        layout = "tree"
        d = inp["tree"] / "clipB" / "egovideo" / "superglue_track" / "poses"
        k = pick(GEO_VARIANTS["tree"])
        want = "error"
        if k == 0:
            (d / "good_pose_reprojection.npy").unlink()
        elif k == 1:
            (d / "cameras_pnp_triangulation.npy").write_bytes(rng.bytes(200))
        elif k == 2:
            np.save(d / "good_pose_reprojection.npy", np.ones(N + 2, bool))
        elif k == 3:
            shutil.copytree(inp["tree"] / "clipA", inp["tree"] / "clip A")  # a folder name with a space
        else:
            (inp["tree"] / "clipB" / "egovideo" / "intrinsics.txt").write_text("20 0 -1\n0 20 5.5\n0 0 1\n")
    elif kind == "out_path":
        k = pick(GEO_VARIANTS["out_path"])
        want, allowed = "error", None
        if k == 0:
            out = tmp_path / "in" / "afile"
            out.write_text("mine")
            protected[str(out)] = _digest(out)
        elif k == 1:
            (tmp_path / "in" / "afile").write_text("mine")
            out = tmp_path / "in" / "afile" / "geometry"
        elif k == 2:
            out = Path("/proc/eagle-fuzz-geometry")
        elif k == 3:
            out = inp["depth"]
        elif k == 4:
            out, layout = inp["tree"], "tree"
        else:
            out = inp["json"]
    elif kind == "existing":
        out.mkdir()
        kept = out / "clipA.npz"
        kept.write_bytes(b"an earlier sidecar, kept")
        if case % 2 == 0:
            protected[str(kept)] = _digest(kept)
            uids = ["clipB"]
        else:
            extra.append("--overwrite")
    elif kind == "full_disk":
        want = "error"
    inp["json"].write_text(json.dumps(data, allow_nan=True))
    if layout == "json":
        argv = ["geometry", "ego4d", "--poses-json", str(inp["json"]), "--intrinsics", str(inp["intr"])]
    else:
        argv = ["geometry", "ego4d", "--poses-root", str(inp["tree"])]
    argv += ["--out", str(out), "--depth-dir", str(inp["depth"]), *extra]
    before = _snapshot(tmp_path)
    if kind == "full_disk":
        _full_disk(monkeypatch, after=case % 2)  # the first sidecar fails, or the second
    rc, text = _run(argv, capsys)
    monkeypatch.undo()
    _check(rc, text, want, tmp_path, before, allowed, protected)
    if rc == 2 and kind not in ("full_disk", "out_path", "existing"):
        assert not out.exists(), f"{out} written on exit 2\n{text}"  # nothing written before the checks
    if rc == 2 and kind in ("poses", "flags", "clip_key", "depth", "intrinsics", "annotations"):
        src = {"depth": inp["depth"] / "clipB.npy", "intrinsics": inp["intr"], "annotations": inp["ann"]}
        assert str(src.get(kind, inp["json"])) in text, text  # the error names the file
    if kind == "poses" and rc == 2:
        assert '["clipB"].camera_poses' in text, text
    if kind == "flags" and rc == 2:
        assert '["clipB"].good_poses' in text, text
    if kind == "full_disk":
        assert "No space left on device" in text
        for p in out.glob("*.npz") if out.exists() else []:
            load_sidecar(out, p.stem)  # what is left is complete
    if kind == "existing":
        assert ("1 kept" in text) == (case % 2 == 0), text
    if rc == 0:
        _expected_sidecars(out, inp, [u for u in uids if u != "clip-missing"])


@pytest.mark.parametrize(("kind", "case"), [(k, c) for k, n in GEO_VARIANTS.items() for c in range(n)])
def test_fuzz_geometry_ego4d(kind, case, tmp_path, capsys, monkeypatch):
    geometry_case(kind, case, tmp_path, capsys, monkeypatch)


# ------------------------------------------------------------------ report
@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return make_run(tmp_path_factory.mktemp("fuzzreport"))


def _copy_pred(run: dict[str, Any], to: Path) -> Path:
    to.mkdir(parents=True, exist_ok=True)
    pred = to / "pred.json"
    shutil.copyfile(run["pred"], pred)
    shutil.copytree(f"{run['pred']}.queries", f"{pred}.queries")
    if Path(f"{run['pred']}.config.json").is_file():
        shutil.copyfile(f"{run['pred']}.config.json", f"{pred}.config.json")
    return pred


def _records(pred: Path) -> list[Path]:
    return sorted(Path(f"{pred}.queries").rglob("*.json"))


RECORD_MUTATIONS = [
    lambda r: r.update(frames="abc"), lambda r: r.update(frames=[0, "1"]), lambda r: r.update(frames=[-1]),
    lambda r: r.update(scores=r["scores"][:-1] or [1.0, 2.0]), lambda r: r.update(smoothed={}),
    lambda r: r.update(boxes=[[1, 2, 3]] * len(r["frames"])), lambda r: r.update(response_track=[]),
    lambda r: r["response_track"].update(bboxes=[{"fno": "x"}]),
    lambda r: r["response_track"].update(score="high"), lambda r: r.update(postprocess="x"),
    lambda r: r.update(postprocess={"peak_idx": 10**6}), lambda r: r.update(query_frame="7"),
    lambda r: r.update(method=5), lambda r: r.pop("response_track"), lambda r: r.update(clip_uid="other"),
]


def _damage_record(path: Path, other: Path, rng: np.random.Generator, k: int) -> str:
    """Damage one per-query record (variant k); the expected outcome."""
    text = path.read_text()
    rec = json.loads(text)
    if k == 0:
        path.write_text(text[: int(rng.integers(1, len(text) - 1))])
        return "error"
    if k == 1:
        path.write_bytes(b"")
        return "error"
    if k == 2:
        path.write_bytes(b"\xff\xfe\x00binary")
        return "error"
    if k == 3:
        path.unlink()
        path.mkdir()
        return "error"
    if k == 4:
        path.unlink()  # no record: the page says so, no curve
        return "ok"
    if k == 5:
        shutil.copyfile(other, path)  # another query's record
        return "error"
    if k == 6:
        path.write_text(json.dumps([rec]))
        return "error"
    RECORD_MUTATIONS[k - 7](rec)
    path.write_text(json.dumps(rec))
    return "error"


REPORT_VARIANTS = {"record": 7 + len(RECORD_MUTATIONS), "compare": 5, "vq3d": 5, "out_path": 9,
                   "full_disk": 4, "clip_uid": 1}
REPORT_KINDS = tuple(REPORT_VARIANTS)


def report_case(run: dict[str, Any], kind: str, case: int, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                monkeypatch: pytest.MonkeyPatch, variant: int | None = None) -> None:
    rng = np.random.default_rng([SEED, 100 + REPORT_KINDS.index(kind), case])

    def pick(n: int) -> int:  # every variant in turn; the rng draws the data
        return (variant if variant is not None else case) % n

    pred = _copy_pred(run, tmp_path / "in")
    gt = run["ann"]
    out = tmp_path / "rep"
    want, allowed, protected = "ok", "rep", {str(gt): _digest(gt)}
    extra: list[str] = []
    if kind == "record":
        recs = _records(pred)
        i = int(rng.integers(len(recs)))
        want = _damage_record(recs[i], recs[(i + 1) % len(recs)], rng, pick(REPORT_VARIANTS["record"]))
        bad = recs[i]
    elif kind == "compare":
        k = pick(REPORT_VARIANTS["compare"])
        cmp = tmp_path / "in" / "other.json"
        want = "error"
        if k == 0:
            pass  # missing
        elif k == 1:
            cmp.write_text('{"x": 1}')
        elif k == 2:
            cmp.write_text(run["moved"].read_text()[:300])
        elif k == 3:
            cmp.mkdir()
        else:
            shutil.copyfile(run["moved"], cmp)
            want = "ok"
        extra += ["--compare", str(cmp)]
    elif kind == "vq3d":
        k = pick(REPORT_VARIANTS["vq3d"])
        v3 = tmp_path / "in" / "vq3d.json"
        want = "error"
        if k == 0:
            pass
        elif k == 1:
            v3.write_text('{"videos": 3}')
        elif k == 2:
            v3.write_text(run["vq3d"].read_text()[:500])
        elif k == 3:
            v3.write_bytes(b"\x00\x01")
        else:
            shutil.copyfile(run["vq3d"], v3)
            want = "ok"
        extra += ["--vq3d", str(v3)]
    elif kind == "out_path":
        k = pick(REPORT_VARIANTS["out_path"])
        want, allowed = "error", None
        if k == 0:
            out = tmp_path / "in" / "afile"
            out.write_text("mine")
        elif k == 1:
            (tmp_path / "in" / "afile").write_text("mine")
            out = tmp_path / "in" / "afile" / "rep"
        elif k == 2:
            out = Path("/proc/eagle-fuzz-report")
        elif k == 3:
            out, extra = run["cache"], ["--cache", str(run["cache"])]
        elif k == 4:
            out, extra = run["cache"] / "rep", ["--cache", str(run["cache"])]
        elif k == 5:
            out = tmp_path / "in"  # OUT/index.html would be --gt
            gt = out / "index.html"
            shutil.copyfile(run["ann"], gt)
        elif k == 6:
            out.mkdir()
            (out / "index.html").write_text("<html>my own page</html>")
        elif k == 7:
            out.mkdir()
            (out / "img").write_text("a file")
        else:  # an earlier report: the rerun replaces it, as before
            assert run_cli(["report", "--pred", str(pred), "--gt", str(gt), "--out", str(out),
                            "--bootstrap", "0", "--panels", "1"]) == 0
            capsys.readouterr()
            want, allowed = "ok", "rep"
        for p in (out, out / "index.html", out / "img", gt) if want == "error" else ():
            if p.is_file():
                protected[str(p)] = _digest(p)
    elif kind == "full_disk":
        want = "error"
        if case % 2:
            out.mkdir()
            (out / "index.html").write_text("<title>eagle report: an earlier one</title>")
            protected[str(out / "index.html")] = _digest(out / "index.html")
    elif kind == "clip_uid":
        for f in (tmp_path / "in" / "vq.json", pred):
            src = gt if f.name == "vq.json" else pred
            f.write_text(src.read_text().replace(run["clip_uids"][0], "../escaped"))
        gt = tmp_path / "in" / "vq.json"
        want = "error"
    panels = "3" if kind in ("record", "clip_uid") else "1"  # 3: every query has a panel, its record read
    argv = ["report", "--pred", str(pred), "--gt", str(gt), "--out", str(out), "--bootstrap", "0",
            "--panels", panels, *extra]
    roots = [tmp_path, run["root"]]
    before = {r: _snapshot(r) for r in roots}
    if kind == "full_disk":
        _full_disk(monkeypatch, after=(0, 2)[case // 2 % 2])  # the first picture fails, or the page
    rc, text = _run(argv, capsys)
    monkeypatch.undo()
    for r in roots:  # nothing outside OUT, and nothing at all in the shared run folder
        _check(rc, text, want, r, before[r], allowed if r == tmp_path else None, protected)
    if rc == 2 and kind not in ("out_path", "full_disk"):
        assert not out.exists(), f"{out} written on exit 2\n{text}"
    if kind == "full_disk":
        assert "No space left on device" in text and not (out / "img").exists(), text
    if kind == "record" and rc == 2:
        assert str(bad) in text, text  # the error names the record file
    if kind == "clip_uid":
        assert "../escaped" in text and "clip_uid" in text, text
    if rc == 0:
        from eagle_cli.report.output import is_report_page

        index = out / "index.html"
        assert is_report_page(index)
        html = index.read_text(encoding="utf-8")
        for src in (s.split('"')[0] for s in html.split('<img src="')[1:]):
            assert (out / src).is_file(), src


@pytest.fixture(scope="module")
def report_run(run) -> dict[str, Any]:
    ann = json.loads(run["ann"].read_text())
    return {**run, "clip_uids": [c["clip_uid"] for v in ann["videos"] for c in v["clips"]]}


@pytest.mark.parametrize(("kind", "case"), [(k, c) for k, n in REPORT_VARIANTS.items() for c in range(n)])
def test_fuzz_report(report_run, kind, case, tmp_path, capsys, monkeypatch):
    report_case(report_run, kind, case, tmp_path, capsys, monkeypatch)


# ------------------------------------------------------------------ proof of teeth
def test_teeth_clip_uid_check(tmp_path, capsys, monkeypatch):
    """With the plain-name check off, `../escaped_clip` writes escaped_clip.npz outside --out again, and
    the case fails on exactly that."""
    monkeypatch.setattr("eagle_cli.vq3d.ego4d_poses.plain_name_problems", lambda *a, **k: [])
    with pytest.raises(AssertionError, match=r"written outside the output: \['escaped_clip.npz'\]"):
        geometry_case("clip_key", 0, tmp_path, capsys, monkeypatch, variant=0)


def test_teeth_depth_check(tmp_path, capsys, monkeypatch):
    """With the depth check off, a depth file that is not numpy is a traceback again, after clipA.npz."""
    monkeypatch.setattr("eagle_cli.vq3d.ego4d_poses.depth_problems", lambda *a, **k: [])
    with pytest.raises(AssertionError, match="Traceback"):
        geometry_case("depth", 0, tmp_path, capsys, monkeypatch, variant=0)


def test_teeth_report_output_check(report_run, tmp_path, capsys, monkeypatch):
    """With the output checks off, a page that eagle did not write is replaced, and the case says so."""
    monkeypatch.setattr("eagle_cli.report.output.output_problems", lambda *a, **k: [])
    with pytest.raises(AssertionError, match="protected file changed: .*index.html"):
        report_case(report_run, "out_path", 0, tmp_path, capsys, monkeypatch, variant=6)


def test_teeth_report_record_check(report_run, tmp_path, capsys, monkeypatch):
    """With the record check off, a record whose frames are a string is a traceback again."""
    monkeypatch.setattr("eagle_cli.report.records.record_problems", lambda *a, **k: [])
    with pytest.raises(AssertionError, match="Traceback"):
        report_case(report_run, "record", 0, tmp_path, capsys, monkeypatch, variant=7)  # frames="abc"


# ------------------------------------------------------------------ make test's real-data check
def _fake_real(root: Path) -> Path:
    from tests.shared_data import REAL_FOLDERS

    real = root / "data" / "real"
    for name, (_, needed) in REAL_FOLDERS.items():
        for p in needed:
            target = real / name / p
            target.parent.mkdir(parents=True, exist_ok=True)
            if "." in target.name:
                target.write_text("x")
            else:
                target.mkdir()
    return real


def test_real_data_check_names_each_missing_folder(tmp_path):
    from tests.shared_data import REAL_FOLDERS, missing_message

    real = _fake_real(tmp_path)
    assert missing_message(real) is None
    for name in REAL_FOLDERS:
        moved = tmp_path / "moved"
        (real / name).rename(moved)
        msg = missing_message(real)
        moved.rename(real / name)
        assert msg is not None and f"- {name}/ (" in msg and str(real) in msg, msg
        assert msg.count("\n  - ") == 1  # only that folder
    shutil.rmtree(real / "davis2016" / "dog")
    assert "davis2016/ (DAVIS 2016" in (missing_message(real) or "")


def test_make_test_check_fails_with_one_message_without_the_data(tmp_path):
    """`python -m tests.shared_data` (the first step of `make test`) with EAGLE_SHARED at an empty folder:
    exit 1, one `error:` line naming every folder and where it goes; at the fake full layout: exit 0."""
    repo = Path(__file__).resolve().parents[1]
    env = {**os.environ, "EAGLE_SHARED": str(tmp_path / "nowhere")}
    res = subprocess.run([sys.executable, "-m", "tests.shared_data"], cwd=repo, env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 1 and res.stdout == ""
    lines = res.stderr.splitlines()
    assert [ln for ln in lines if ln.startswith("error:")] == [lines[0]]
    assert str(tmp_path / "nowhere" / "data" / "real") in lines[0]
    for words in ("davis2016/ (DAVIS 2016", "ltmu_yamaha/ (VOT-LT", "otb_lemming/ (OTB-100", "vot_bag/ (VOT"):
        assert words in res.stderr, res.stderr
    _fake_real(tmp_path / "full")
    env["EAGLE_SHARED"] = str(tmp_path / "full")
    res = subprocess.run([sys.executable, "-m", "tests.shared_data"], cwd=repo, env=env, capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0 and res.stderr == ""
