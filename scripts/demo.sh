#!/usr/bin/env bash
# make demo: the whole pipeline on the embedded synthetic dataset.
#   synth (generated once) -> preprocess -> predict vq2d -> evaluate vq2d -> predict vq3d -> evaluate vq3d
# Rerunning `make demo` reuses the synthetic set and the frame cache; the predictions are recomputed
# (--overwrite), so the demo always shows a fresh run.
set -euo pipefail
DIR="${1:-data/demo}"
EAGLE=.venv/bin/eagle
DATA="$DIR/synth"
CACHE="$DIR/cache"
OUT="$DIR/out"
mkdir -p "$DIR" "$OUT"

if [ ! -f "$DATA/vq_val.json" ]; then
    echo "== eagle synth: 4 clips, 8 queries (embedded default dataset, generated once)"
    $EAGLE synth --out "$DATA" --clips 4 --queries-per-clip 2 --difficulty medium --seed 0 \
        --resolution 960x540 --frames 100-140 --preview
fi

echo "== eagle preprocess"
$EAGLE preprocess --annotations "$DATA/vq_val.json" --clips "$DATA/clips" --out "$CACHE" --workers 2

echo "== eagle predict vq2d (EAGLE, ImageNet MobileNetV2 backbone)"
$EAGLE predict vq2d --annotations "$DATA/vq_val.json" --cache "$CACHE" --out "$OUT/pred_vq2d.json" --overwrite

echo "== eagle evaluate vq2d"
$EAGLE evaluate vq2d --gt "$DATA/vq_val.json" --pred "$OUT/pred_vq2d.json" --json "$OUT/metrics_vq2d.json" \
    --per-query "$OUT/per_query_vq2d.csv" --overwrite

echo "== eagle plot vq2d (score curves + track overlays)"
$EAGLE plot vq2d --annotations "$DATA/vq_val.json" --pred "$OUT/pred_vq2d.json" --cache "$CACHE" --out "$OUT/plots"

echo "== eagle predict vq3d (given geometry)"
$EAGLE predict vq3d --annotations "$DATA/vq3d_val.json" \
    --mapping "$DATA/mapping_vq2d_to_vq3d_queries_annotations_val.json" \
    --vq2d-pred "$OUT/pred_vq2d.json" --vq2d-annotations "$DATA/vq_val.json" --cache "$CACHE" \
    --geometry given --geometry-dir "$DATA/geometry" --out "$OUT/results_vq3d.json" --plots "$OUT/plots" --overwrite

echo "== eagle evaluate vq3d"
$EAGLE evaluate vq3d --results "$OUT/results_vq3d.json" --json "$OUT/metrics_vq3d.json" --overwrite

echo "demo outputs in $OUT"
