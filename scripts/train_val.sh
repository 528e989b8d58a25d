#!/usr/bin/env bash
# make train-val: the shipped model's recipe with the validation sequences left out, scored on the real
# validation plans (bench/results/dev_models_val.json) and the synth dev set (dev_models.json).
#   It reuses make train-default's synth split and cache (built here if missing), trains into DIR/val_seed<SEED>_<ITERATIONS>
#   with train.heldout_sequences = the held-out ones + real_splice.VAL_SEQUENCES, and scores the model, the
#   checkpoints it wrote at CHECKPOINTS, the weight-free parts and the shipped model (which trained on these
#   sequences: in-sample) on the 6 validation plans. Rows: val_seed<SEED>_<ITERATIONS>[_it<K>].
# Resumable: a rerun continues an interrupted training run; finished predictions are redone (a few minutes).
set -euo pipefail
DIR="${1:-data/train_default}"
ITERATIONS="${ITERATIONS:-600}"
SEED="${SEED:-0}"
CHECKPOINTS="${CHECKPOINTS:-150 250 350 500}"  # those < ITERATIONS are kept
SHARED="${EAGLE_SHARED:-../shared}"
PY=.venv/bin/python
DATA="$DIR/synth_train"
CACHE="$DIR/cache_train"
NAME="val_seed${SEED}_${ITERATIONS}"
RUN="$DIR/$NAME"
CK=()
for k in $CHECKPOINTS; do if [ "$k" -lt "$ITERATIONS" ]; then CK+=("$k"); fi; done

bash scripts/train_data.sh "$DIR"
HELDOUT=$($PY -c "
from eagle_cli.config import TrainConfig
from eagle_cli.datasets.real_splice import VAL_SEQUENCES
print('[' + ','.join((*TrainConfig().heldout_sequences, *VAL_SEQUENCES)) + ']')")
echo "== eagle train ($ITERATIONS iterations, seed $SEED; held out: $HELDOUT)"
RESUME=()
[ -f "$RUN/checkpoint.pt" ] && RESUME=(--resume)
# keep a copy of the run's checkpoint at each of CHECKPOINTS (written every train.checkpoint_every = 50)
$PY scripts/train_snapshots.py "$RUN" "${CK[@]}" -- .venv/bin/eagle train --annotations "$DATA/vq_train.json" \
    --cache "$CACHE" --real "$SHARED/data/real" --out "$RUN" --iterations "$ITERATIONS" \
    --set "train.heldout_sequences=$HELDOUT" --set "train.seed=$SEED" "${RESUME[@]}"
MODELS=("${NAME}=fusion.checkpoint=$RUN/model.pt")
for k in "${CK[@]}"; do MODELS+=("${NAME}_it${k}=fusion.checkpoint=$RUN/it$k.pt"); done
echo "== scoring on the real validation plans"
$PY bench/bench_dev_models.py --dataset real_val --keep "$DIR/bench_val" --json bench/results/dev_models_val.json \
    weight_free= shipped=fusion.checkpoint=default "${MODELS[@]}"
echo "== scoring the finished model on the synth dev set"
$PY bench/bench_dev_models.py --keep "$DIR/bench_synth_dev" --json bench/results/dev_models.json "${MODELS[0]}"
