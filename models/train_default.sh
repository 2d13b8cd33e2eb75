#!/usr/bin/env bash
# Trains the embedded default model on scenes the project generates itself (no outside data).
#   5 (the default since session 19): 4's recipe trained with the solver's robust token
#     weights; see models/train_lk.sh.
#   4 (session 18's default): the soft anchored lk recipe with a 96-wide embedding, solved on
#     its three finer levels.
#   3 (sessions 16-17's default): the same recipe, 128 wide, solved on all four levels.
#   2 (session 15's default): the same with the surface views against the whole LiDAR view.
#   1: session 4's model (own FPS centres, the pose objective), kept for comparison.
# Usage: models/train_default.sh [VERSION=5] [STEPS]   (from the repository root, after
# ./setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-5}
case "$version" in
  5) exec models/train_lk.sh "${2:-600}" default ;;
  4) exec models/train_lk.sh "${2:-600}" default4 ;;
  3) exec models/train_lk.sh "${2:-600}" default3 ;;
  2) exec models/train_lk.sh "${2:-600}" default2 ;;
  1) ;;
  *) echo "VERSION must be 1, 2, 3, 4 or 5" >&2; exit 2 ;;
esac
steps=${2:-1500}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
"$lprnet" train --data "${data[@]}" --preset small --objective pose --steps "$steps" --seed 1 \
  --out models/default/1 --json | tee models/default/training-1.json
