#!/usr/bin/env bash
# Trains the embedded default model on scenes the project generates itself (no outside data).
# Usage: models/train_default.sh [STEPS]   (from the repository root, after ./setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-1500}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
"$lprnet" train --data "${data[@]}" --preset small --objective pose --steps "$steps" --seed 1 \
  --out models/default/1 --json | tee models/default/training.json
