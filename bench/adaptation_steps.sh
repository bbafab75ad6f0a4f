#!/usr/bin/env bash
# SV-UDIS quality against the number of test-time adaptation steps (0, 10, 25, 50, the default 100
# and 150 per camera and pyramid level, each stopping early when the loss stops improving),
# on synthetic rings and the real sets. Writes bench/results/steps/{table.md,results.json,plot.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/chatstitch eval --sets synthetic,real --per-n "${PER_N:-3}" --out bench/results/steps \
    --methods calibrated,svudis-no-adaptation,svudis-steps-10,svudis-steps-25,svudis-steps-50,svudis,svudis-steps-150 "$@"
