#!/usr/bin/env bash
# Trains the two learned comparison methods shipped beside the default model, on the same
# generated scenes: FMR-style (shared-MLP integrator, reconstruction objective) and
# PointNetLK-style (shared-MLP integrator, unrolled IC-LK pose objective).
# Usage: models/train_variants.sh [STEPS=300]   (from the repository root, after ./setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-300}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
for variant in fmr:mae pointnetlk:pose; do
  name=${variant%%:*}
  objective=${variant##*:}
  rm -rf "models/$name/1"
  mkdir -p "models/$name"
  "$lprnet" train --data "${data[@]}" --preset small --integrator smlp --grouping knn \
    --objective "$objective" --steps "$steps" --seed 1 --out "models/$name/1" --json |
    tee "models/$name/training.json"
done
