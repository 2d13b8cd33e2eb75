#!/usr/bin/env bash
# Trains the embedded default model on scenes the project generates itself (no outside data).
#   3 (the default since session 16): the soft anchored lk recipe, see models/train_lk.sh.
#   2 (session 15's default): the same with the surface views against the whole LiDAR view.
#   1: session 4's model (own FPS centres, the pose objective), kept for comparison.
# Usage: models/train_default.sh [VERSION=3] [STEPS]   (from the repository root, after
# ./setup.sh)
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-3}
case "$version" in
  3) exec models/train_lk.sh "${2:-600}" default ;;
  2) exec models/train_lk.sh "${2:-600}" default2 ;;
  1) ;;
  *) echo "VERSION must be 1, 2 or 3" >&2; exit 2 ;;
esac
steps=${2:-1500}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
training_scenes 11 12 13 14 15 16
"$lprnet" train --data "${data[@]}" --preset small --objective pose --steps "$steps" --seed 1 \
  --out models/default/1 --json | tee models/default/training-1.json
