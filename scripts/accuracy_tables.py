"""The accuracy report's tables from bench/results/predict_<set>.json (`{{ accuracy_tables }}` in
docs/src/accuracy.md, filled by scripts/build_docs.py). The numbers in the report are generated, never
typed. Usage: python scripts/accuracy_tables.py (= rebuild the docs)
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"

SETS = {
    "synth42": "42-query synth bench (seed 7, 14 clips, 150-250 frames)",
    "real_heldout": "held-out real set (22 queries, 11 DAVIS sequences never tuned on)",
    "real_dev": "real dev set (7 queries; tuned on)",
    "ablation105": "ablation set (105 synth queries, seed 23, 35 clips, 100-150 frames)",
}
LABELS = {
    "eagle": "**EAGLE** (default: MobileNetV2 s4+s8, weight-free learned parts)",
    "eagle_trained": "EAGLE with the shipped trained model (`--checkpoint default`)",
    "no_modulator_P": "w/o P (`amm.use_modulator=false`)",
    "no_reweighting_W": "w/o W (`amm.use_reweighting=false`)",
    "crop_ratio_1.0": "crop ratio 1.0 (`amm.crop_area_ratios=[1.0]`)",
    "crop_ratio_1.2": "crop ratio 1.2",
    "crop_ratio_2.0": "crop ratio 2.0",
    "s_conf_0.2": "s_conf admission 0.2 (`amm.admit_conf`)",
    "s_conf_0.4": "s_conf admission 0.4",
    "s_conf_0.8": "s_conf admission 0.8",
    "no_amm_memory": "w/o O_AMM (`amm.enabled=false`)",
    "no_glm_memory": "w/o O_GLM (`glm.enabled=false`)",
    "no_verification": "w/o verification (`fusion.score=s_conf`: no v, no v gate)",
    "eagle_fhog": "EAGLE on fhog (the weight-free backbone)",
    "template_features": "template on the same features (`--method template --backbone mobilenetv2`)",
    "template": "template on pixels (`--method template`)",
}

# bench_predict's trained_<ablation> variants: the ablation on top of the trained model; previous_trained: the
# model shipped before the current one (its rows renamed when it was replaced)
_ABLATIONS = [(v, label) for v, label in LABELS.items() if not v.startswith(("eagle", "template"))]
LABELS.update({f"trained_{v}": f"trained, {label}" for v, label in _ABLATIONS})
LABELS["previous_trained"] = "EAGLE with the model shipped before (no feature adapter)"


def rows_by_metric(path: Path) -> dict[str, float]:
    return {r["metric"]: float(r["value"]) for r in json.loads(path.read_text())["rows"]}


def variants_in(m: dict[str, float]) -> list[str]:
    return [v for v in LABELS if f"{v}.tAP_25" in m]  # names hold dots (crop_ratio_1.0): no split


def main_table(m: dict[str, float]) -> list[str]:
    lines = ["| variant | tAP25 | stAP25 | recovery % | success % | GT-frame hits % | frames / CPU-s |",
             "|---|---|---|---|---|---|---|"]
    for v in variants_in(m):
        lines.append(
            f"| {LABELS[v]} | {m[f'{v}.tAP_25']:.3f} | {m[f'{v}.stAP_25']:.3f} | {m[f'{v}.recovery']:.1f} | "
            f"{m[f'{v}.success']:.1f} | {m[f'{v}.gt_frame_hit50']:.1f} | {m[f'{v}.frames_per_cpu_s']:.1f} |"
        )
    return lines


def paired_table(m: dict[str, float], base: str = "eagle") -> list[str]:
    rows = [v for v in variants_in(m) if f"{v}.vs_{base}.success_sign_p" in m]
    if not rows:
        return []
    against = {"eagle": "EAGLE", "eagle_trained": "the trained model"}[base]
    lines = [f"| against {against} | success: queries better / worse for it (sign p) | stIoU Wilcoxon p | "
             "GT-frame hits, mean per-query change (Wilcoxon p) | stAP25 change [paired bootstrap 95 %] |",
             "|---|---|---|---|---|"]
    for v in rows:
        p = f"{v}.vs_{base}."
        lines.append(
            f"| {LABELS[v]} | {m[p + 'success_better']:.0f} / {m[p + 'success_worse']:.0f} "
            f"(p = {m[p + 'success_sign_p']:.3g}) | {m[p + 'stiou_wilcoxon_p']:.3g} | "
            f"{m[p + 'hits_diff']:+.1f} pts (p = {m[p + 'hits_wilcoxon_p']:.3g}) | {stap_change(m, p)} |"
        )
    return lines


def stap_change(m: dict[str, float], p: str) -> str:
    if p + "stap25_diff" not in m:
        return ""
    ci = f" [{m[p + 'stap25_ci_lo']:+.3f}, {m[p + 'stap25_ci_hi']:+.3f}]" if p + "stap25_ci_lo" in m else ""
    return f"{m[p + 'stap25_diff']:+.3f}{ci}"


def training_tables() -> str:
    """The shipped trained model against the weight-free default (same backbone), where both ran."""
    out: list[str] = [
        "| set | model | tAP25 | stAP25 | recovery % | success % | GT-frame hits % |",
        "|---|---|---|---|---|---|---|",
    ]
    tests: list[str] = []
    outcomes: list[str] = []
    kinds: list[str] = []  # bench_predict.OUTCOMES, in the order its rows were written
    for name, title in SETS.items():
        path = RESULTS / f"predict_{name}.json"
        if not path.is_file():
            continue
        m = rows_by_metric(path)
        if "eagle_trained.tAP_25" not in m or "eagle.tAP_25" not in m:
            continue
        pair = (("eagle_trained", "trained (`--checkpoint default`)"), ("eagle", "weight-free (default)"))
        for v, label in pair:
            out.append(
                f"| {title} | {label} | {m[f'{v}.tAP_25']:.3f} | {m[f'{v}.stAP_25']:.3f} | "
                f"{m[f'{v}.recovery']:.1f} | {m[f'{v}.success']:.1f} | {m[f'{v}.gt_frame_hit50']:.1f} |"
            )
        for v, label in pair:
            mine = [k.rsplit(".", 1)[1] for k in m if k.startswith(f"{v}.frames.")]
            kinds = kinds or mine
            if mine:
                cells = " | ".join(f"{m[f'{v}.frames.{k}']:.1f}" for k in kinds)
                outcomes.append(f"| {title} | {label} | {cells} |")
        p = "eagle_trained.vs_eagle."
        if p + "hits_diff" in m:
            tests.append(
                f"| {title} | {m[p + 'hits_diff']:+.1f} pts (p = {m[p + 'hits_wilcoxon_p']:.3g}) | "
                f"{m[p + 'success_better']:.0f} / {m[p + 'success_worse']:.0f} "
                f"(p = {m[p + 'success_sign_p']:.3g}) | {stap_change(m, p)} | "
                f"{m[p + 'stiou_wilcoxon_p']:.3g} |"
            )
    if len(out) == 2:
        return "(no set has both the trained and the weight-free runs yet)"
    if tests:
        out += [
            "",
            "Paired over the queries, trained minus weight-free (`eval/stats.py`, as `eagle compare`):",
            "",
            "| set | GT-frame hits, mean per-query change (Wilcoxon p) | success: queries better / worse "
            "with training (sign p) | stAP25 change [paired bootstrap 95 %] | stIoU Wilcoxon p |",
            "|---|---|---|---|---|",
            *tests,
        ]
    if outcomes:
        out += [
            "",
            "What each ground-truth frame's per-frame box was (% of the GT frames in the search windows): "
            "IoU >= 0.5 (hit); holding >= 80 % of the GT box but larger (big); >= 80 % inside it but smaller "
            "(small); overlapping otherwise (shifted); touching nothing of it (away); no box (none):",
            "",
            "| set | model | " + " | ".join(kinds) + " |",
            "|---|---|" + "---|" * len(kinds),
            *outcomes,
        ]
    return "\n".join(out)


def stage_line(m: dict[str, float]) -> str:
    keys = ("backbone", "glm", "update", "mask_box", "amm", "verify", "init", "fusion", "read")
    parts = [f"{k} {m[f'eagle.ms_per_frame.{k}']:.1f}" for k in keys if f"eagle.ms_per_frame.{k}" in m]
    total = m.get("eagle.ms_per_frame.total_cpu", float("nan"))
    return f"EAGLE CPU per processed frame, ms: {', '.join(parts)}; total {total:.1f}."


def build() -> str:
    out: list[str] = []
    for name, title in SETS.items():
        path = RESULTS / f"predict_{name}.json"
        if not path.is_file():
            continue
        m = rows_by_metric(path)
        n = next((r.get("queries") for r in json.loads(path.read_text())["rows"] if "queries" in r), "?")
        out += [f"**{title}**, {n} queries (`bench/results/{path.name}`):", "", *main_table(m), ""]
        paired = paired_table(m)
        if paired:
            out += ["Paired tests over the queries (`eval/stats.py`, as `eagle compare`):", "", *paired, ""]
        paired = paired_table(m, "eagle_trained")
        if paired:
            out += ["The ablations on top of the trained model, paired against it:", "", *paired, ""]
        if "eagle.ms_per_frame.backbone" in m:
            out += [stage_line(m), ""]
    return "\n".join(out).rstrip()


def main() -> int:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "build_docs.py")]).returncode


if __name__ == "__main__":
    sys.exit(main())
