#!/usr/bin/env bash
# Trains the soft anchored models (issue 12): soft patches around the reference's centres, four
# coarse-to-fine levels, trained through unrolled IC-LK (the lk objective, eight steps unrolled)
# with the tokens the moving view does not cover left out of the residual and of attention, as
# the solver serves it; on the project's own generated scenes (no outside data, none of the
# bench's files).
#   2        models/lk/2: LiDAR views only.
#   default  models/default/5, the embedded default since session 19: default4's recipe with
#            each unrolled step's token residuals weighted as the solver weights them
#            (`--lk-robust-scale 1`, IclkSettings::robust_scale): trained as served
#            (docs/BENCHMARKS.md).
#   default4 models/default/4, the embedded default of session 18: default3's recipe with a
#            96-wide PointNet embedding (`--embed-dim 96`), solved on its three finer levels
#            (`--solve-levels 3`): the same figures as default3 at ~70 % of its time per tile.
#   default3 models/default/3, the embedded default of sessions 16-17: half the moving views
#            photogrammetry-like (`--lk-surface-share 0.5`), each compared, as the solver
#            compares a surface model, with the LiDAR view's highest point per 0.5 m cell
#            (`--lk-surface-reference`, 0.5 by default since session 16; docs/BENCHMARKS.md).
#            Session 16 trained it with this command into /tmp/d3 (its log says so).
#   fast     models/fast/1 (session 16): default's recipe at half the PointNet embedding width
#            (`--embed-dim 64`): a third less time per tile, a little less accurate on surface
#            models (docs/BENCHMARKS.md). Session 16 trained it with this command into /tmp/e64.
#   default2 models/default/2 (session 15's default, session 14's models/lk/3): the same with
#            the surface views compared with the whole LiDAR view (`--lk-surface-reference 0`).
# models/lk/1 (session 10) is lk/2's recipe with `--lk-coverage 0`, four steps and without
# `--lk-mask-attention`.
# Usage: models/train_lk.sh [STEPS=600] [2|default|default4|default3|fast|default2]   (from the repository root, after
# ./setup.sh; ~8 min on 2 cores for 2, ~20 min for default on a slower machine)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-600}
which=${2:-2}
case "$which" in
  2) extra=() out=models/lk/2 log=models/lk/training-2.json ;;
  default)
    extra=(--lk-surface-share 0.5 --embed-dim 96 --solve-levels 3 --lk-robust-scale 1)
    out=models/default/5 log=models/default/training-5.json
    ;;
  default4)
    extra=(--lk-surface-share 0.5 --embed-dim 96 --solve-levels 3)
    out=models/default/4 log=models/default/training-4.json
    ;;
  default3) extra=(--lk-surface-share 0.5) out=models/default/3 log=models/default/training-3.json ;;
  fast) extra=(--lk-surface-share 0.5 --embed-dim 64) out=models/fast/1 log=models/fast/training-1.json ;;
  default2)
    extra=(--lk-surface-share 0.5 --lk-surface-reference 0)
    out=models/default/2 log=models/default/training-2.json
    ;;
  *) echo "the second argument must be 2, default, default4, default3, fast or default2" >&2; exit 2 ;;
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
