#!/usr/bin/env bash
# The stitching benchmark of the README: every method and peer on 20 synthetic rings per N = 2..6
# and on the real sets in ../shared/data, in one run. Writes bench/results/{table.md,results.json,plot.png}.
# Synthetic sets are rendered once into bench/work/ (kept between runs).
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/chatstitch eval --sets synthetic,real --per-n "${PER_N:-20}" --out bench/results "$@"
