#!/usr/bin/env bash
# SV-UDIS side by side with the baselines it must beat, in one run: 8 synthetic rings per N = 2..6
# and the real sets. `mesh` is the same adaptation from calibration or features + RANSAC (on rigs
# with cam2ego it is svudis itself); svudis-features starts every rig from features + RANSAC, and
# svudis-best-start takes, on an open calibrated chain, whichever of the two starts agrees better.
# Writes bench/results/svudis/{table.md,results.json,plot.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/chatstitch eval --sets synthetic,real --per-n "${PER_N:-8}" --out bench/results/svudis \
    --methods identity,calibrated,homography,mesh,svudis,svudis-features,svudis-best-start "$@"
