#!/usr/bin/env bash
# Trains the soft anchored models (issue 12): soft patches around the reference's centres, four
# coarse-to-fine levels, trained through unrolled IC-LK (the lk objective, eight steps unrolled)
# with the tokens the moving view does not cover left out of the residual and of attention, as
# the solver serves it; on the project's own generated scenes (no outside data, none of the
# bench's files).
#   2        models/lk/2: LiDAR views only.
#   default  models/default/2, the embedded default since session 15: the same recipe with half
#            the moving views photogrammetry-like (`--lk-surface-share 0.5`), better on LiDAR /
#            photogrammetry pairs, a little worse on LiDAR / LiDAR ones (docs/BENCHMARKS.md).
#            Session 14 trained it with this command as models/lk/3 (its log still says so).
# models/lk/1 (session 10) is lk/2's recipe with `--lk-coverage 0`, four steps and without
# `--lk-mask-attention`.
# Usage: models/train_lk.sh [STEPS=600] [2|default]   (from the repository root, after
# ./setup.sh; ~8 min on 2 cores for 2, ~20 min for default on a slower machine)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-600}
which=${2:-2}
case "$which" in
  2) extra=() out=models/lk/2 log=models/lk/training-2.json ;;
  default) extra=(--lk-surface-share 0.5) out=models/default/2 log=models/default/training-2.json ;;
  *) echo "the second argument must be 2 or default" >&2; exit 2 ;;
esac
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
rm -rf "$out"
mkdir -p "$(dirname "$out")"
"$lprnet" train --data "${data[@]}" --preset small --centres anchored --grouping soft \
  --input-points 4096 --groups 64 --group-size 32 --levels 4 --objective lk --steps "$steps" \
  --lk-coverage 0.45 --lk-mask-attention --unroll-steps 8 "${extra[@]}" --seed 3 \
  --out "$out" --json | tee "$log"
