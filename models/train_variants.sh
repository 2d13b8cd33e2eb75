#!/usr/bin/env bash
# Trains the learned comparison methods shipped beside the default model, on the same generated
# scenes: FMR-style (shared-MLP integrator, reconstruction objective) and PointNetLK-style
# (shared-MLP integrator, unrolled IC-LK).
#   1        fmr/1 and pointnetlk/1 (session 4): KNN patches around each view's own centres, the
#            pose objective for pointnetlk.
#   2        pointnetlk/2 (session 15): the embedded default's recipe (soft anchored patches, the
#            lk objective, half the moving views photogrammetry-like; models/train_lk.sh) with
#            the shared MLP in place of the transformer. FMR's reconstruction objective does not
#            train soft patches, so fmr has no second version.
#   3        pointnetlk/3 (session 16): the same with the photogrammetry-like views compared
#            with the LiDAR view's upper surface, as models/default/3 (`--lk-surface-reference`
#            0.5 m, the trainer's default since session 16; version 2 gives 0).
# Usage: models/train_variants.sh [VERSION=3] [STEPS]   (from the repository root, after
# ./setup.sh; versions 2 and 3: 5-16 min on one core)
set -euo pipefail
cd "$(dirname "$0")/.."
version=${1:-3}
lprnet=build/core/cli/lprnet
source models/training_scenes.sh
case "$version" in
  1)
    steps=${2:-300}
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
    ;;
  2 | 3)
    steps=${2:-600}
    reference=0.5
    if [ "$version" = 2 ]; then reference=0; fi
    training_scenes 11 12 13 14 15 16
    rm -rf "models/pointnetlk/$version"
    "$lprnet" train --data "${data[@]}" --preset small --integrator smlp --centres anchored \
      --grouping soft --input-points 4096 --groups 64 --group-size 32 --levels 4 --objective lk \
      --steps "$steps" --lk-coverage 0.45 --unroll-steps 8 --lk-surface-share 0.5 \
      --lk-surface-reference "$reference" --seed 3 --out "models/pointnetlk/$version" --json |
      tee "models/pointnetlk/training-$version.json"
    ;;
  *) echo "VERSION must be 1, 2 or 3" >&2; exit 2 ;;
esac
