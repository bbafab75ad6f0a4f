#!/usr/bin/env bash
# The paper's ablation table for SV-UDIS, on synthetic rings (N = 2..6) and the real sets, in one
# run: without cylindrical projection, without test-time adaptation, without each rectangular
# constraint, the overlap-keeping term and exposure matching, with the network's 12 x 12 mesh instead
# of 20 x 20, with seams cut by OpenCV's DP seam finder or by the composition network, and with the network's motion where calibration exists, against the calibrated cylinder. Writes bench/results/ablation/{table.md,results.json,plot.png}.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/chatstitch eval --sets synthetic,real --per-n "${PER_N:-3}" --out bench/results/ablation \
    --methods calibrated,homography,svudis,svudis-no-adaptation,svudis-network,svudis-network-no-adaptation,svudis-no-cylinder,svudis-no-shape,svudis-no-size,svudis-no-fold,svudis-no-rectangular,svudis-no-overlap-keeping,svudis-no-exposure-matching,svudis-grid-12,svudis-dp-seams,svudis-network-seams "$@"
