#!/usr/bin/env bash
# Trains the soft anchored model shipped as models/lk/2 (issue 12): soft patches around the
# reference's centres, four coarse-to-fine levels, trained through unrolled IC-LK (the lk
# objective, eight steps unrolled) with the tokens the moving view does not cover left out of
# the residual and of attention, as the solver serves it; on the project's own generated scenes
# (no outside data, none of the bench's files). models/lk/1 (session 10) is the same recipe with
# `--lk-coverage 0`, four steps and without `--lk-mask-attention`.
# Usage: models/train_lk.sh [STEPS=600]   (from the repository root, after ./setup.sh; ~8 min on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-600}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
rm -rf models/lk/2
mkdir -p models/lk
"$lprnet" train --data "${data[@]}" --preset small --centres anchored --grouping soft \
  --input-points 4096 --groups 64 --group-size 32 --levels 4 --objective lk --steps "$steps" \
  --lk-coverage 0.45 --lk-mask-attention --unroll-steps 8 --seed 3 --out models/lk/2 --json |
  tee models/lk/training-2.json
