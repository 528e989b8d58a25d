"""The CI metric gate: run the fixed regression pipeline, compare its metrics with the committed baseline.

Pipeline: synth (DATASET, fixed seed) -> preprocess -> predict vq2d (EAGLE with the default config, and
the template) -> evaluate vq2d -> predict vq3d (given geometry) -> evaluate vq3d. Everything is
deterministic, so the baseline (tests/regression/baseline.json) holds the exact metrics, the config
hashes and the dataset (with its seed); it changes only through `make regression-update`
(scripts/regression_update.py), which also rewrites the README lines that quote it.

Tolerance (TOL_REL, TOL_REL_CONTINUOUS, TOL_ABS): the outputs are bit-identical run to run on one
machine. On another CPU the float kernels (SIMD width, FMA, BLAS / torch reduction order) change last
bits. Measured by `scripts/regression_update.py --variants`: the pipeline rerun in a fresh process with
numpy's AVX2/AVX-512 kernels disabled (NPY_DISABLE_CPU_FEATURES), torch's vector kernels off
(ATEN_CPU_CAPABILITY=default), OpenCV's AVX family off and one thread, as a stand-in for another CPU
(recorded in the baseline as "cpu_variation"). On 2026-12-25 every 2D metric was bit-identical, so the
2D metrics keep TOL_REL = 1e-6, while the discrete metrics of 6 queries move in steps of at least 1/36
(AP) or 1/6 (success) of their value range. VQ3D L2 and angle moved by 5.1e-5 and 5.6e-5 relative (42
micrometres of L2; 6.4e-9 and 2.5e-8 on 2026-12-15, before the features were kept in float16). They get
TOL_REL_CONTINUOUS = 5e-4, nine times that and below the millimetres (1e-3 relative) by which a real
model change moves L2.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

BASELINE = Path(__file__).parent / "regression" / "baseline.json"
DATASET: dict[str, Any] = {
    "clips": 3,
    "queries_per_clip": 2,
    "resolution": [640, 360],
    "num_frames": [70, 90],
    "seed": 11,
    "difficulty": "medium",
}
METHODS = ("eagle", "template", "template_features")
# each method's `eagle predict vq2d` options: the template on pixels, and on EAGLE's own backbone features
METHOD_ARGS = {
    "eagle": ["--method", "eagle"],
    "template": ["--method", "template"],
    "template_features": ["--method", "template", "--backbone", "mobilenetv2"],
}
LOWER_IS_BETTER = {"L2", "angle"}
TOL_REL = 1e-6
TOL_REL_CONTINUOUS = 5e-4  # the continuous VQ3D metrics (CONTINUOUS)
TOL_ABS = 1e-12
CONTINUOUS = {"L2", "angle"}
GATED = {  # metrics the gate checks, per group (num_queries is checked exactly)
    "vq2d_eagle": ("tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success", "num_queries"),
    "vq2d_template": ("tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success", "num_queries"),
    "vq2d_template_features": ("tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success", "num_queries"),
    "vq3d_eagle": ("L2", "angle", "success", "success_star", "qwp", "num_queries"),
}


def run_pipeline(
    root: Path,
    overrides: tuple[str, ...] = (),
    methods: tuple[str, ...] = METHODS,
    with_vq3d: bool = True,
    out_name: str = "out",
) -> dict[str, Any]:
    """Run the regression pipeline under `root` -> {"metrics": {group: {key: value}}, "config_hash":
    {method: hash}, "paths": {...}}. overrides: `--set` options for the EAGLE run (to degrade it); the
    dataset and the frame cache under `root` are reused when present."""
    from eagle_cli.cli.main import run_cli
    from eagle_cli.synth.generate import generate_dataset

    data, cache, out = root / "synth", root / "cache", root / out_name
    if not (data / "vq_val.json").is_file():
        generate_dataset(data, **{k: tuple(v) if isinstance(v, list) else v for k, v in DATASET.items()})
    ann = str(data / "vq_val.json")

    def cli(argv: list[str]) -> None:
        rc = run_cli(argv)
        if rc != 0:
            raise RuntimeError(f"regression pipeline: `eagle {' '.join(argv)}` exited {rc}")

    if not cache.is_dir():
        cli(["preprocess", "--annotations", ann, "--clips", str(data / "clips"), "--out", str(cache),
             "--workers", "1"])
    metrics: dict[str, Any] = {}
    hashes: dict[str, str] = {}
    for method in methods:
        pred = out / f"pred_{method}.json"
        sets = [a for o in overrides for a in ("--set", o)] if method == "eagle" else []
        cli(["predict", "vq2d", "--annotations", ann, "--cache", str(cache), "--out", str(pred),
             *METHOD_ARGS[method], "--workers", "1", "--quiet", *sets])
        hashes[method] = json.loads(Path(f"{pred}.config.json").read_text())["config_hash"]
        mj = out / f"metrics_{method}.json"
        cli(["evaluate", "vq2d", "--gt", ann, "--pred", str(pred), "--json", str(mj)])
        metrics[f"vq2d_{method}"] = json.loads(mj.read_text())
    if with_vq3d:
        res = out / "results_vq3d.json"
        cli(["predict", "vq3d", "--annotations", str(data / "vq3d_val.json"),
             "--mapping", str(data / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
             "--vq2d-pred", str(out / "pred_eagle.json"), "--vq2d-annotations", ann,
             "--cache", str(cache), "--geometry", "given", "--geometry-dir", str(data / "geometry"),
             "--out", str(res), "--quiet"])
        m3 = out / "metrics_vq3d.json"
        cli(["evaluate", "vq3d", "--results", str(res), "--json", str(m3)])
        metrics["vq3d_eagle"] = json.loads(m3.read_text())
    return {"metrics": metrics, "config_hash": hashes,
            "paths": {"ann": data / "vq_val.json", "cache": cache, "out": out}}


def dataset_hash(ann_path: Path) -> str:
    """sha256 (16 hex) of the generated annotations: the dataset the seed produced."""
    return hashlib.sha256(Path(ann_path).read_bytes()).hexdigest()[:16]


def tolerance_for(key: str) -> float:
    """The relative tolerance of a gated metric: TOL_REL_CONTINUOUS for VQ3D L2 and angle, else TOL_REL."""
    return TOL_REL_CONTINUOUS if key in CONTINUOUS else TOL_REL


def within(value: float, ref: float, rel: float = TOL_REL) -> bool:
    if value != value and ref != ref:  # both NaN (e.g. an undefined mean angle): unchanged
        return True
    return abs(value - ref) <= max(TOL_ABS, rel * abs(ref))


def compare_with_baseline(metrics: dict[str, Any], baseline: dict[str, Any]) -> tuple[list[str], list[str]]:
    """-> (regressions, improvements): one line per gated metric that moved beyond the tolerance.
    A missing group or metric, or a changed query count, is a regression."""
    worse, better = [], []
    for group, keys in GATED.items():
        ref_group = baseline["metrics"].get(group)
        if ref_group is None:
            continue  # the baseline does not gate this group (e.g. written without VQ3D)
        got_group = metrics.get(group)
        for key in keys:
            if key not in ref_group:
                continue
            ref = ref_group[key]
            if got_group is None or key not in got_group:
                worse.append(f"{group}.{key}: missing (baseline {ref!r})")
                continue
            got = got_group[key]
            if key == "num_queries":
                if got != ref:
                    worse.append(f"{group}.num_queries = {got}, baseline {ref}")
                continue
            if within(got, ref, tolerance_for(key)):
                continue
            up = (got < ref) if key in LOWER_IS_BETTER else (got > ref)
            line = f"{group}.{key} = {got!r}, baseline {ref!r} ({got - ref:+.6g})"
            (better if up else worse).append(line)
    return worse, better
