#!/usr/bin/env bash
# The paper's ablation on our synthetic rings: the adapted mesh with and without each rectangular
# constraint and the overlap-keeping term, against the calibrated cylinder (no adaptation).
# Writes bench/results/ablation/{table.md,results.json,plot.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/chatstitch eval --sets synthetic --per-n "${PER_N:-6}" --out bench/results/ablation \
    --methods calibrated,mesh,mesh-no-shape,mesh-no-size,mesh-no-fold,mesh-no-rectangular,mesh-no-overlap-keeping "$@"
