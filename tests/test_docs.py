"""The docs cannot drift: README.md and docs/*.md are what scripts/build_docs.py makes from docs/src/ and
bench/results/ (docs/cli.md from the CLI itself), and the README's quick start runs."""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import pytest

from eagle_cli.cli.main import run_cli

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))

import build_docs  # noqa: E402


def test_generated_docs_are_up_to_date():
    stale = [str(p.relative_to(REPO)) for p, text in build_docs.build().items()
             if not p.is_file() or p.read_text(encoding="utf-8") != text]
    assert not stale, f"stale generated docs {stale}: run `make docs` (python scripts/build_docs.py)"


def test_numbers_come_from_the_results_files(monkeypatch):
    """A placeholder is filled from bench/results: change the file's value and the page changes."""
    rows = build_docs.results("predict_synth42")["rows"]
    row = next(r for r in rows if r["metric"] == "eagle.gt_frame_hit50")
    readme = build_docs.render(REPO / "docs" / "src" / "README.md")[1]
    assert f"{row['value']:.1f} % of the ground-truth frames" in readme
    monkeypatch.setitem(row, "value", 12.345)
    assert "12.3 % of the ground-truth frames" in build_docs.render(REPO / "docs" / "src" / "README.md")[1]


def test_a_merged_results_file_dates_each_set(monkeypatch):
    """`{{ NAME:date|set=S }}` is the date set S was measured on (bench_long --merge keeps `set_dates`), the
    file's own date for a set it does not list."""
    monkeypatch.setattr(build_docs, "results", lambda name: {"date": "2026-12-25", "rows": [],
                                                             "set_dates": {"old": "2026-12-01"}})
    assert build_docs.fill("long:date|set=old", "x.md") == "2026-12-01"
    assert build_docs.fill("long:date|set=new", "x.md") == "2026-12-25"
    assert build_docs.fill("long:date", "x.md") == "2026-12-25"


def test_unknown_placeholders_are_errors(tmp_path):
    with pytest.raises(build_docs.DocsError, match="expected one row"):
        build_docs.fill("predict_synth42:no.such.metric:.1f", "x.md")
    with pytest.raises(build_docs.DocsError, match="unknown placeholder"):
        build_docs.fill("nonsense", "x.md")


def test_cli_reference_matches_help(capsys):
    cli = (REPO / "docs" / "cli.md").read_text(encoding="utf-8").replace("\\|", "|")
    assert run_cli(["predict", "vq3d", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.replace("\u2502", " ").split())  # rich's box sides
    for option in ("--align", "--depth-mode", "--weighting", "--geometry"):
        assert f"`{option} " in cli, option
    assert "auto | none | umeyama | ransac | pycolmap | poses" in cli  # every value VQ3DConfig accepts
    assert "point | patch | box | cluster" in cli
    for values in ("point | patch | box | cluster", "pycolmap | poses"):
        assert values in help_text


def test_readme_is_short_and_has_contents():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 300
    assert "## Contents" in text and "https://download.pytorch.org/whl/cpu" in text
    for target in re.findall(r"\]\((docs/[\w.-]+\.md)", text):
        if target not in ("docs/training.md", "docs/scale-out.md"):  # written with `eagle train` / `merge`
            assert (REPO / target).is_file(), target


def test_no_development_log_wording():
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    bad = re.compile(r"\bissue \d+|what changed in this version|the issue.s|previous (weight-free )?default"
                     r"|-era\b", re.I)
    hits = [f"{p.name}: {m.group(0)}" for p in pages for m in bad.finditer(p.read_text(encoding="utf-8"))]
    assert not hits


def quickstart_commands() -> list[list[str]]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- quickstart[^>]*-->\s*```bash\n(.*?)```\s*<!-- /quickstart -->", text, re.S)
    assert block, "README: no quick-start block"
    joined = block.group(1).replace("\\\n", " ")
    return [shlex.split(line)[1:] for line in joined.splitlines() if line.strip().startswith("eagle ")]


def test_readme_quick_start_runs(tmp_path, monkeypatch, capsys):
    commands = quickstart_commands()
    assert [c[0] for c in commands] == ["synth", "preprocess", "predict", "evaluate", "plot", "predict",
                                        "evaluate"]
    monkeypatch.chdir(tmp_path)
    for args in commands:
        rc = run_cli(args)
        assert rc == 0, f"eagle {' '.join(args)}: exit {rc}\n{capsys.readouterr().err}"
    out = capsys.readouterr()
    assert "weights: backbone mobilenetv2" in out.err  # the weights line of predict vq2d
    qs = tmp_path / "out" / "qs"
    metrics_2d = json.loads((qs / "pred.json").read_text())
    assert metrics_2d["challenge"] == "ego4d_vq2d_challenge"
    assert sum(p.suffix == ".png" for p in (qs / "plots").iterdir()) >= 4
    # the saved run config goes back into --config unchanged
    assert run_cli(["config", "show", "--config", str(qs / "pred.json.config.json")]) == 0
    shown = capsys.readouterr().out
    assert run_cli(["config", "show"]) == 0
    assert shown == capsys.readouterr().out


def documented_command_lines() -> list[tuple[str, list[str]]]:
    """(page, argv after `eagle`) of every `eagle ...` line in the bash blocks of README.md and docs/*.md,
    continuation lines joined and trailing comments dropped."""
    out = []
    for page in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]:
        for block in re.findall(r"```bash\n(.*?)```", page.read_text(encoding="utf-8"), re.S):
            for line in block.replace("\\\n", " ").splitlines():
                line = re.sub(r"\s+#.*$", "", line).strip()
                if line.startswith("eagle "):
                    out.append((page.name, shlex.split(line)[1:]))
    return out


def test_documented_command_lines_use_real_commands_and_options():
    """Each documented `eagle` line names an existing (sub)command and only options that it takes, so a
    renamed or removed option cannot live on in a recipe."""
    import typer

    from eagle_cli.cli.main import app

    root = typer.main.get_command(app)
    lines = documented_command_lines()
    pages = {p for p, _ in lines}
    assert {"README.md", "scale-out.md", "ego4d.md"} <= pages, pages
    assert any(args[:1] == ["merge"] for p, args in lines if p == "README.md")
    bad = []
    for page, args in lines:
        cmd, rest = root, list(args)
        while rest and hasattr(cmd, "commands") and rest[0] in cmd.commands:
            cmd = cmd.commands[rest.pop(0)]
        if hasattr(cmd, "commands"):
            bad.append(f"{page}: eagle {' '.join(args)}: no such command")
            continue
        known = {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)} | {"--help", "--verbose"}
        path = " ".join(args[: len(args) - len(rest)])
        bad += [f"{page}: eagle {path}: unknown option {tok}"
                for tok in rest if tok.startswith("--") and tok.split("=")[0] not in known]
    assert not bad, "\n".join(bad)
