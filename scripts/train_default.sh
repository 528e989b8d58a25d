#!/usr/bin/env bash
# make train-default: train the model shipped as eagle_cli/model/weights/eagle_default.pt, from scratch.
#   eagle synth --split train --masks (exact masks) -> eagle preprocess -> eagle train (+ the real DAVIS
#   sequences minus the held-out ones) -> scripts/ship_checkpoint.py copies the model into the package.
# Resumable: a rerun reuses the finished synth set and cache and continues an interrupted training run.
set -euo pipefail
DIR="${1:-data/train_default}"
ITERATIONS="${ITERATIONS:-600}"
SHARED="${EAGLE_SHARED:-../shared}"
EAGLE=.venv/bin/eagle
DATA="$DIR/synth_train"
CACHE="$DIR/cache_train"
RUN="$DIR/run"
start=$(date +%s)

bash scripts/train_data.sh "$DIR"
echo "== eagle train ($ITERATIONS iterations)"
RESUME=()
[ -f "$RUN/checkpoint.pt" ] && RESUME=(--resume)
$EAGLE train --annotations "$DATA/vq_train.json" --cache "$CACHE" --real "$SHARED/data/real" \
    --out "$RUN" --iterations "$ITERATIONS" "${RESUME[@]}"
.venv/bin/python scripts/ship_checkpoint.py "$RUN" --seconds $(( $(date +%s) - start ))
