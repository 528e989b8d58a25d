"""`make regression-update`: rerun the CI regression pipeline, rewrite tests/regression/baseline.json and
rebuild the docs that quote it. The only way the gate's baseline changes (see tests/regression_gate.py).

--variants also reruns the pipeline with the CPU's vector kernels disabled (numpy, torch, OpenCV) and one
thread, in fresh processes, and records the largest relative metric difference as "cpu_variation":
the evidence for the gate's tolerance. Without it, the previous baseline's measurement is kept.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.regression_gate import (  # noqa: E402
    BASELINE,
    DATASET,
    GATED,
    TOL_ABS,
    TOL_REL,
    TOL_REL_CONTINUOUS,
    dataset_hash,
    run_pipeline,
    tolerance_for,
)

# vector kernels off: numpy above x86-64-v2, torch's ATen dispatch, OpenCV's AVX family; one thread
SCALAR_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "ATEN_CPU_CAPABILITY": "default",
    "OPENCV_CPU_DISABLE": "AVX512_SKX,AVX512_ICL,AVX2,FMA3,AVX",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


def gated(metrics: dict) -> dict:
    return {g: {k: metrics[g][k] for k in keys if k in metrics.get(g, {})} for g, keys in GATED.items()
            if g in metrics}


def run_in_subprocess(env_extra: dict[str, str], root: Path) -> dict:
    """The pipeline in a fresh interpreter (CPU-feature variables act at import) -> its gated metrics."""
    code = ("import json, sys; from pathlib import Path; sys.path.insert(0, sys.argv[1]); "
            "from tests.regression_gate import run_pipeline; "
            "r = run_pipeline(Path(sys.argv[2])); print('METRICS ' + json.dumps(r['metrics']))")
    env = {**os.environ, **env_extra, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code, str(ROOT), str(root)], env=env, check=True,
                         capture_output=True, text=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("METRICS "))
    return gated(json.loads(line[len("METRICS "):]))


def max_rel_diff(a: dict, b: dict, keys_tol: float | None = None) -> tuple[float, str]:
    """The largest relative difference of the gated metrics of b from a, and where; with `keys_tol`,
    only over the metrics whose tolerance (`tolerance_for`) is that one."""
    worst, where = 0.0, ""
    for g, keys in a.items():
        for k, v in keys.items():
            if keys_tol is not None and tolerance_for(k) != keys_tol:
                continue
            w = b[g][k]
            if isinstance(v, float) and math.isnan(v) and isinstance(w, float) and math.isnan(w):
                continue
            d = abs(w - v) / max(abs(v), 1e-300) if v != w else 0.0
            if d > worst:
                worst, where = d, f"{g}.{k}"
    return worst, where


def readme_block(b: dict) -> str:
    m = b["metrics"]
    e, t, v = m["vq2d_eagle"], m["vq2d_template"], m.get("vq3d_eagle")
    fmt = "tAP25 {tAP_25:.3f} / stAP25 {stAP_25:.3f} / recovery {recovery:.2f} % / success {success:.1f} %"
    line = (f"CI metric gate (`tests/regression/baseline.json`, `make regression-update`, "
            f"{b['updated']}): on the {e['num_queries']}-query regression set EAGLE scores "
            f"{fmt.format(**e)}, the pixel template {fmt.format(**t)}")
    tf = m.get("vq2d_template_features")
    if tf:
        line += f", the template on EAGLE's features {fmt.format(**tf)}"
    if v:
        line += f"; VQ3D L2 {v['L2']:.3f} m, Succ* {v['success_star']:.1f} %"
    hashes = ", ".join(f"{h} ({k})" for k, h in b["config_hash"].items())
    return line + f". Config hashes {hashes}."


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", action="store_true", help="measure the CPU-kernel variation too")
    ap.add_argument("--no-readme", action="store_true", help="leave the README and docs alone")
    args = ap.parse_args()
    old = json.loads(BASELINE.read_text()) if BASELINE.is_file() else {}
    with tempfile.TemporaryDirectory(prefix="eagle_regression_") as td:
        r = run_pipeline(Path(td) / "default")
        metrics = gated(r["metrics"])
        variation = old.get("cpu_variation")
        if args.variants:
            scalar = run_in_subprocess(SCALAR_ENV, Path(td) / "scalar")
            rel, where = max_rel_diff(metrics, scalar)
            rel_exact, where_exact = max_rel_diff(metrics, scalar, TOL_REL)
            variation = {
                "max_rel_diff": rel,
                "where": where or "none (bit-identical)",
                # the metrics gated at TOL_REL (every one but VQ3D L2 and angle)
                "max_rel_diff_tol_rel": rel_exact,
                "where_tol_rel": where_exact or "none (bit-identical)",
                "how": "pipeline rerun in a fresh process with " + ", ".join(
                    f"{k}={v}" for k, v in SCALAR_ENV.items()),
                "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
                "measured": datetime.date.today().isoformat(),
            }
        baseline = {
            "about": "Exact metrics of the CI regression pipeline (tests/regression_gate.py). Written "
                     "only by `make regression-update`; tests/test_pipeline_regression.py fails when a "
                     "metric moves beyond the tolerance and reports improvements.",
            "updated": datetime.date.today().isoformat(),
            "dataset": DATASET,
            "dataset_sha256": dataset_hash(r["paths"]["ann"]),
            "config_hash": r["config_hash"],
            "tolerance": {"rel": TOL_REL, "rel_continuous": TOL_REL_CONTINUOUS, "abs": TOL_ABS},
            "cpu_variation": variation,
            "metrics": metrics,
        }
    BASELINE.parent.mkdir(parents=True, exist_ok=True)
    BASELINE.write_text(json.dumps(baseline, indent=2) + "\n")
    print(f"wrote {BASELINE}")
    if not args.no_readme:  # the docs quote the baseline (readme_block, via scripts/build_docs.py)
        subprocess.run([sys.executable, str(ROOT / "scripts" / "build_docs.py")], check=True)

if __name__ == "__main__":
    main()
