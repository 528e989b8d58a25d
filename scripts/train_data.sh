#!/usr/bin/env bash
# The training data of make train-default and make train-val, in DIR: the synth train split (seed 101, a
# seed no benchmark uses; exact masks) and its frame cache. Resumable: a finished split is kept, and
# preprocess skips the clips already cached.
set -euo pipefail
DIR="$1"
DATA="$DIR/synth_train"
mkdir -p "$DIR"
if [ ! -f "$DATA/dataset.json" ]; then
    echo "== eagle synth: the training split (seed 101; no benchmark set uses it)"
    .venv/bin/eagle synth --out "$DATA" --clips 12 --seed 101 --split train --masks --frames 100-160 --overwrite
fi
echo "== eagle preprocess"
.venv/bin/eagle preprocess --annotations "$DATA/vq_train.json" --clips "$DATA/clips" --out "$DIR/cache_train" --workers 2
