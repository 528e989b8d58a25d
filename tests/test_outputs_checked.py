"""Output paths and config values are checked before any work: `eagle compare --json`, `eagle evaluate
vq2d|vq3d --json / --per-query` (the typer path and the fast path), `eagle schema export`, `eagle config
show`, `eagle synth --seed` and the scale-out options. Each bad case must end in exit 2 with one `error:`
line naming the option or key, leave the protected file's bytes as they were and leave no temporary file;
a full disk (ENOSPC, simulated in-process) is one `error:` line as well."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from eagle_cli.cli import fast_evaluate
from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.inputs import check_outputs_vs_inputs, same_path

EX = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    """Copies of the example files (the commands must never touch the originals)."""
    out = {}
    for name, src in (("gt", "vq2d_val_example.json"), ("pred", "vq2d_predictions_example.json"),
                      ("res3d", "vq3d_results_example.json")):
        out[name] = tmp_path / f"{name}.json"
        shutil.copyfile(EX / src, out[name])
    return out


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _leftovers(root: Path) -> list[str]:
    return [str(p) for p in root.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".eagle-write")]


def refused(argv: list[str], capsys, *needles: str) -> str:
    """Exit 2, exactly one `error:` line, no traceback, every needle in the message."""
    rc = run_cli(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert sum(ln.startswith("error:") for ln in err.splitlines()) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def _compare(f: dict[str, Path], *extra: str) -> list[str]:
    return ["compare", str(f["pred"]), str(f["pred"]), "--gt", str(f["gt"]), "--bootstrap", "0", *extra]


def _evaluate(f: dict[str, Path], *extra: str, fast: bool = True) -> list[str]:
    # `--verbose` first keeps `evaluate vq2d` off the typer-free fast path (eagle_cli/cli/fast_evaluate.py)
    head = [] if fast else ["--verbose"]
    argv = [*head, "evaluate", "vq2d", "--gt", str(f["gt"]), "--pred", str(f["pred"]), *extra]
    assert (fast_evaluate.parse(argv[2:]) is not None) == fast  # the path the test means to take
    return argv


# ------------------------------------------------------------------ an output that is an input


def test_compare_never_destroys_its_gt(files, tmp_path, capsys):
    """The issue's example: `eagle compare pred.json pred.json --gt gt.json --json gt.json`."""
    before = _snapshot(tmp_path)
    for extra in ([], ["--overwrite"]):
        refused(_compare(files, "--json", str(files["gt"]), *extra), capsys,
                "--json: expected a path other than the input --gt", "even with --overwrite")
    assert _snapshot(tmp_path) == before and not _leftovers(tmp_path)


def test_compare_in_a_process_prints_no_traceback(files, tmp_path):
    before = _snapshot(tmp_path)
    done = subprocess.run([sys.executable, "-m", "eagle_cli.cli.main", *_compare(files, "--json",
                          str(files["gt"]))], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert done.stderr.startswith("error:") and "--json" in done.stderr
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("spelling", ["symlink", "hardlink", "dotdot", "relative"])
def test_an_input_by_another_name_is_still_the_input(files, tmp_path, capsys, monkeypatch, spelling):
    monkeypatch.chdir(tmp_path)
    if spelling == "symlink":
        out = tmp_path / "link.json"
        out.symlink_to(files["pred"])
    elif spelling == "hardlink":
        out = tmp_path / "hard.json"
        os.link(files["pred"], out)
    elif spelling == "dotdot":
        (tmp_path / "sub").mkdir()
        out = tmp_path / "sub" / ".." / "pred.json"
    else:
        out = Path("pred.json")
    before = _snapshot(tmp_path)
    for argv in (_compare(files, "--json", str(out), "--overwrite"),
                 _evaluate(files, "--json", str(out), "--overwrite"),
                 _evaluate(files, "--per-query", str(out), "--overwrite", fast=False)):
        refused(argv, capsys, "expected a path other than the input")
    assert _snapshot(tmp_path) == before and not _leftovers(tmp_path)


def test_evaluate_refuses_its_inputs_and_one_file_for_two_outputs(files, tmp_path, capsys):
    before = _snapshot(tmp_path)
    for fast in (True, False):
        refused(_evaluate(files, "--json", str(files["gt"]), "--overwrite", fast=fast), capsys,
                "--json: expected a path other than the input --gt")
        refused(_evaluate(files, "--per-query", str(files["pred"]), fast=fast), capsys,
                "--per-query: expected a path other than the input --pred")
        both = str(tmp_path / "same.out")
        refused(_evaluate(files, "--json", both, "--per-query", both, fast=fast), capsys,
                "--per-query: expected a path other than --json's")
    refused(["evaluate", "vq3d", "--results", str(files["res3d"]), "--json", str(files["res3d"]),
             "--overwrite"], capsys, "--json: expected a path other than the input --results")
    assert _snapshot(tmp_path) == before and not _leftovers(tmp_path)


# ------------------------------------------------------------------ existing, unwritable, misplaced


def _bad_places(tmp_path: Path) -> list[tuple[Path, str]]:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    (tmp_path / "a_dir").mkdir()
    return [
        (tmp_path / "a_dir", "is an existing folder"),
        (blocker / "out.json", "is not a folder"),
        (blocker / "deeper" / "out.json", "is not a folder"),
        (Path("/proc/eagle-test/out.json"), "no file can be created"),
    ]


@pytest.mark.parametrize("which", ["compare", "evaluate-fast", "evaluate-typer", "per-query", "vq3d"])
def test_bad_output_places_are_option_errors(files, tmp_path, capsys, which):
    bad = _bad_places(tmp_path)
    before = _snapshot(tmp_path)
    for path, why in bad:
        argv = {
            "compare": _compare(files, "--json", str(path)),
            "evaluate-fast": _evaluate(files, "--json", str(path)),
            "evaluate-typer": _evaluate(files, "--json", str(path), fast=False),
            "per-query": _evaluate(files, "--per-query", str(path)),
            "vq3d": ["evaluate", "vq3d", "--results", str(files["res3d"]), "--per-query", str(path)],
        }[which]
        option = "--per-query" if which in ("per-query", "vq3d") else "--json"
        refused(argv, capsys, f"{option}: expected", why)
    assert _snapshot(tmp_path) == before and not _leftovers(tmp_path)


@pytest.mark.parametrize("which", ["compare", "evaluate-fast", "evaluate-typer", "vq3d"])
def test_an_existing_file_is_replaced_only_with_overwrite(files, tmp_path, capsys, which):
    out = tmp_path / "old.json"
    out.write_text("precious\n")
    argv = {
        "compare": _compare(files, "--json", str(out)),
        "evaluate-fast": _evaluate(files, "--json", str(out)),
        "evaluate-typer": _evaluate(files, "--json", str(out), fast=False),
        "vq3d": ["evaluate", "vq3d", "--results", str(files["res3d"]), "--json", str(out)],
    }[which]
    refused(argv, capsys, "--json: expected a file path that does not exist yet (or --overwrite",
            f"found an existing file {out}")
    assert out.read_text() == "precious\n"
    assert run_cli([*argv, "--overwrite"]) == 0, capsys.readouterr().err
    assert fast_evaluate.RAN is (which == "evaluate-fast")
    assert isinstance(json.loads(out.read_text()), dict) and not _leftovers(tmp_path)


def test_options_and_outputs_are_reported_together(files, tmp_path, capsys):
    out = tmp_path / "old.json"
    out.write_text("x")
    for fast in (True, False):
        refused(_evaluate(files, "--json", str(out), "--ties", "x", "--match", "y", fast=fast), capsys,
                "--ties: expected legacy or stable", "--match: expected position or uid", "--json: expected")
    assert out.read_text() == "x"


def test_schema_export_checks_its_folder_and_files(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    refused(["schema", "export", str(blocker)], capsys, "DIR: expected a folder path", "is an existing file")
    refused(["schema", "export", str(blocker / "sub")], capsys, "DIR: expected", "is not a folder")
    d = tmp_path / "schemas"
    d.mkdir()
    (d / "vq3d_results.schema.json").write_text("mine")
    refused(["schema", "export", str(d)], capsys, "DIR: expected a file path that does not exist yet",
            "vq3d_results.schema.json")
    assert [p.name for p in d.iterdir()] == ["vq3d_results.schema.json"]
    assert (d / "vq3d_results.schema.json").read_text() == "mine"
    (d / "vq2d_annotations.schema.json").mkdir()  # a folder where a file goes: refused even with --overwrite
    refused(["schema", "export", str(d), "--overwrite"], capsys,
            "vq2d_annotations.schema.json is an existing folder")
    (d / "vq2d_annotations.schema.json").rmdir()
    assert run_cli(["schema", "export", str(d), "--overwrite"]) == 0
    assert "3d_annotation_1" in (d / "vq3d_results.schema.json").read_text() and not _leftovers(tmp_path)


# ------------------------------------------------------------------ a full disk


def _full_disk(monkeypatch, where: str) -> None:
    def no_space(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    if where == "write":  # the data itself: half of it lands in the temporary file, then the disk is full
        real = Path.write_bytes

        def half(self, data):
            real(self, data[: len(data) // 2])
            no_space()

        monkeypatch.setattr(Path, "write_bytes", half)
    else:
        monkeypatch.setattr(os, where, no_space)


@pytest.mark.parametrize("where", ["write", "fsync", "replace"])
@pytest.mark.parametrize("which", ["compare", "evaluate-fast", "per-query", "vq3d", "schema"])
def test_a_full_disk_is_one_error_line_and_leaves_nothing(files, tmp_path, capsys, monkeypatch, where, which):
    out = tmp_path / "out" / "old.json"
    out.parent.mkdir()
    out.write_text("old\n")
    argv = {
        "compare": _compare(files, "--json", str(out), "--overwrite"),
        "evaluate-fast": _evaluate(files, "--json", str(out), "--overwrite"),
        "per-query": _evaluate(files, "--per-query", str(out), "--overwrite"),
        "vq3d": ["evaluate", "vq3d", "--results", str(files["res3d"]), "--json", str(out), "--overwrite"],
        "schema": ["schema", "export", str(out.parent)],
    }[which]
    before = _snapshot(tmp_path)
    _full_disk(monkeypatch, where)
    err = refused(argv, capsys, "cannot write (No space left on device)")
    monkeypatch.undo()
    target = "vq2d_annotations.schema.json" if which == "schema" else str(out)
    assert target in err
    assert _snapshot(tmp_path) == before and not _leftovers(tmp_path)


# ------------------------------------------------------------------ the shared helper


def test_check_outputs_vs_inputs_rules(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text("{}")
    assert same_path(a, tmp_path / "x" / ".." / "a.json") and not same_path(a, b)
    assert check_outputs_vs_inputs({"--out": b}, {"--in": a}) == []
    assert check_outputs_vs_inputs([("--out", None)], [("--in", a)]) == []
    (p,) = check_outputs_vs_inputs({"--out": a}, {"--in": a}, overwrite=True)
    assert p.path == "--out" and "--in" in p.expected and "even with --overwrite" in p.expected
    (p,) = check_outputs_vs_inputs({"--out": a})
    assert "--overwrite" in p.expected and p.found == f"an existing file {a}"
    assert check_outputs_vs_inputs({"--out": a}, overwrite=None) == []  # the command's own reuse rule
    (p,) = check_outputs_vs_inputs([("--x", b), ("--y", b)])
    assert p.path == "--y" and "--x" in p.expected
    run = tmp_path / "run"
    run.mkdir()
    assert check_outputs_vs_inputs({"--out": run}, {"--in": a}, kind="folder", overwrite=None) == []
    (p,) = check_outputs_vs_inputs({"--out": run}, {"--data": run}, kind="folder", overwrite=None)
    assert "--data" in p.expected
    (p,) = check_outputs_vs_inputs({"--out": a}, kind="folder", overwrite=None)
    assert p.expected == "a folder path"
    assert list(tmp_path.iterdir()) == [a, run]  # nothing created


# ------------------------------------------------------------------ config values


BAD_VALUES = [
    ("train.seed=-1", "train.seed: expected an integer >= 0 and <= 4294967295, found -1"),
    (f"train.seed={2**70}", f"train.seed: expected an integer >= 0 and <= 4294967295, found {2**70}"),
    (f"train.seed={2**32}", "train.seed: expected an integer >= 0 and <= 4294967295"),
    ("seed=-1", "seed: expected an integer >= 0"),
    ("glm.filter_size=0", "glm.filter_size: expected an integer >= 1, found 0"),
    ("amm.kernel_size=0", "amm.kernel_size: expected an integer >= 1, found 0"),
    ("amm.kernel_size=4", "amm.kernel_size: expected an odd number"),
    ("amm.capacity=0", "amm.capacity: expected an integer >= 1, found 0"),
    ("glm.capacity=0", "glm.capacity: expected an integer >= 1, found 0"),
    ("glm.scales=[]", "glm.scales: expected a non-empty list, found []"),
    ("glm.scales=[1.0, 0]", "glm.scales[1]: expected a number > 0"),
    ("amm.crop_area_ratios=[]", "amm.crop_area_ratios: expected a non-empty list"),
    ("amm.max_crop_cells=0", "amm.max_crop_cells: expected an integer >= 1, found 0"),
    ("template.scales=[]", "template.scales: expected a non-empty list"),
    ("fusion.verify_scales=[]", "fusion.verify_scales: expected a non-empty list"),
    ("fusion.presence_self_templates=-1", "fusion.presence_self_templates: expected an integer >= 0"),
    ("glm.sample_cells=0", "glm.sample_cells: expected an integer >= 1"),
    ("glm.max_factor=0", "glm.max_factor: expected a number > 0"),
    ("amm.blur_sigma=0", "amm.blur_sigma: expected a number > 0"),
    ("amm.reg_delta=0", "amm.reg_delta: expected a number > 0"),
    ("backbone.fhog_cell=0", "backbone.fhog_cell: expected an integer >= 1"),
    ("backbone.fhog_bins=0", "backbone.fhog_bins: expected an integer >= 1 and <= 127"),
    ("fusion.lam=1", "fusion.lam: expected a number >= 0 and < 1, found 1"),
    ("vq3d.vggt_image_size=500", "vq3d.vggt_image_size: expected a multiple of 14"),
    ("vq3d.s_conf_coeffs=[1, -1, 1]", "vq3d.s_conf_coeffs[1]: expected a number >= 0"),
    ("synth.crf=52", "synth.crf: expected an integer >= 0 and <= 51"),
]


@pytest.mark.parametrize(("setting", "message"), BAD_VALUES)
def test_config_values_out_of_range_are_refused_with_the_key(setting, message, tmp_path, capsys):
    refused(["config", "show", "--set", setting], capsys, f"--set: {message}")
    key, value = setting.split("=", 1)
    section, _, name = key.rpartition(".")
    text = f"{name}: {value}\n"
    for part in reversed(section.split(".") if section else []):
        text = f"{part}:\n" + "".join(f"  {ln}\n" for ln in text.splitlines())
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    refused(["config", "show", "--config", str(cfg)], capsys, f"bad.yaml: {message}")


@pytest.mark.parametrize("setting", ["train.seed=0", "train.seed=4294967295", "amm.kernel_size=1",
                                     "glm.filter_size=1", "amm.capacity=1", "glm.scales=[1.0]",
                                     "amm.max_crop_cells=1", "vq3d.vggt_image_size=14"])
def test_the_edges_of_the_ranges_are_accepted(setting):
    EagleConfig().with_overrides([setting])


def test_the_ranges_are_in_the_schema(capsys):
    assert run_cli(["config", "show", "--schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    props = {name: schema["$defs"][name]["properties"] for name in ("TrainConfig", "GLMConfig", "AMMConfig")}
    seed = props["TrainConfig"]["seed"]
    assert seed["minimum"] == 0 and seed["maximum"] == 2**32 - 1
    assert props["GLMConfig"]["filter_size"]["minimum"] == 1 and props["GLMConfig"]["scales"]["minItems"] == 1
    assert props["AMMConfig"]["crop_area_ratios"]["items"]["exclusiveMinimum"] == 0
    assert schema["properties"]["seed"]["minimum"] == 0


def test_binary_config_file_is_a_clean_error(tmp_path, capsys):
    for name, data in (("bin.yaml", bytes(range(256)) * 4), ("utf16.toml", "a = 1\n".encode("utf-16")),
                       ("nul.yaml", b"amm:\x00 {}\n")):
        (tmp_path / name).write_bytes(data)
        refused(["config", "show", "--config", str(tmp_path / name)], capsys, name,
                "expected a YAML or TOML config")


# ------------------------------------------------------------------ other bounded options


def test_synth_negative_seed_is_refused_before_anything_is_written(tmp_path, capsys):
    for seed in ("-1", str(2**32)):
        refused(["synth", "--out", str(tmp_path / "ds"), "--clips", "1", "--seed", seed], capsys,
                f"--seed {seed}: expected an integer >= 0 and <= 4294967295")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("argv", "message"), [
    (["--executor", "ray", "--cpus-per-task", "inf"], "--cpus-per-task: expected a number > 0 and <= 1024"),
    (["--executor", "ray", "--gpus-per-task", "1e9"], "--gpus-per-task: expected a number >= 0 and <= 1024"),
    (["--shard", "0/200000000"], "at most N = 100000 shards"),
    (["--shard", "0/1" + "0" * 5000], "--shard: expected I/N"),
])
def test_scale_options_have_stated_limits_and_create_nothing(tmp_path, capsys, argv, message):
    ann = tmp_path / "vq.json"
    ann.write_text("{}")
    (tmp_path / "clips").mkdir()
    refused(["preprocess", "--annotations", str(ann), "--clips", str(tmp_path / "clips"), "--out",
             str(tmp_path / "cache"), *argv], capsys, message)
    assert not (tmp_path / "cache").exists()
