#!/usr/bin/env bash
# Trains the Table V ablation variants (grouping x embedding x integrator, the paper's MAE
# objective) on the project's generated scenes and benchmarks each one's learned solve on
# paper-protocol pairs from the real LiDAR. Usage (from the repository root, after ./setup.sh):
#   models/train_ablation.sh OUTDIR [STEPS=300] [PAIRS=20] [DATA=tests/data]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?output folder}
steps=${2:-300}
pairs=${3:-20}
data_dir=${4:-tests/data}
lprnet=build/core/cli/lprnet
mkdir -p "$out"
source models/training_scenes.sh
training_scenes 11 12 13
echo "| grouping | embedding | integrator | strict (alone) | RMSE-T (alone) | strict (+ ICP) | RMSE-T (+ ICP) |"
echo "|---|---|---|---|---|---|---|"
for grouping in knn msfps; do
  for embedding in pe fe re; do
    for integrator in smlp transformer; do
      name="$grouping-$embedding-$integrator"
      "$lprnet" train --data "${data[@]}" --preset small --objective mae --steps "$steps" \
        --grouping "$grouping" --embedding "$embedding" --integrator "$integrator" --seed 1 \
        --out "$out/$name" --json >/dev/null
      "$lprnet" bench --protocol paper --pairs "$pairs" --methods lprnet-alone,paper \
        --model "$out/$name" --data "$data_dir" --out "$out/$name.bench" --json > "$out/$name.json"
      python3 - "$out/$name.json" "$grouping" "$embedding" "$integrator" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
a, p = j["methods"][0], j["methods"][1]
print(f"| {sys.argv[2]} | {sys.argv[3]} | {sys.argv[4]} | {100*a['strict']:.0f} % | {a['rmse_t']:.3f} | {100*p['strict']:.0f} % | {p['rmse_t']:.3f} |")
PY
    done
  done
done
