#!/usr/bin/env bash
# make demo: the main job on the bundled example (extended by later stages).
set -euo pipefail
DIR="${1:-data/demo}"
BIN=.venv/bin
mkdir -p "$DIR"
echo "(demo pipeline not assembled yet)"
