#!/usr/bin/env bash
# The README's main job: generate the sample scene (LiDAR + misaligned photogrammetry, UTM
# coordinates), start lprnet-server with the embedded model, register the pair through
# lprnet-client (the fused cloud streamed back), score the transform against the truth through
# the Evaluate RPC, and stop the server gracefully. Nothing is downloaded.
set -euo pipefail
cd "$(dirname "$0")"
bin=${LPRNET_BUILD:-build}
work=$(mktemp -d)
server_pid=""
cleanup() {
  if [ -n "$server_pid" ]; then kill -TERM "$server_pid" 2>/dev/null || true; wait "$server_pid" || true; fi
  rm -rf "$work"
}
trap cleanup EXIT

"$bin/core/cli/lprnet" scene --seed 1 "$work"
"$bin/server/lprnet-server" --listen 127.0.0.1:0 >"$work/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 600); do
  grep -q "listening on" "$work/server.log" && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$work/server.log"; exit 1; }
  sleep 0.1
done
address=$(sed -n 's/.*listening on \([^ ]*\).*/\1/p' "$work/server.log" | head -n 1)
[ -n "$address" ] || { echo "the server did not start"; cat "$work/server.log"; exit 1; }
client() { "$bin/client/lprnet-client" --server "$address" "$@"; }

echo "server at $address: $(client health)"
client register --source "$work/photo.las" --target "$work/lidar.las" \
  --report "$work/report.json" -o "$work/fused.las"
client evaluate --source "$work/photo.las" --target "$work/lidar.las" \
  --transform "$work/report.json" --gt "$work/gt.txt"
echo "the paper's chain (learned solve with the embedded model, then ICP), for comparison:"
client register --learned --source "$work/photo.las" --target "$work/lidar.las" \
  --report "$work/report_learned.json" | tail -n 1
client evaluate --source "$work/photo.las" --target "$work/lidar.las" \
  --transform "$work/report_learned.json" --gt "$work/gt.txt" | tail -n 1
echo "fused cloud (registered photo + LiDAR, ground kept): $("$bin/core/cli/lprnet" info --json "$work/fused.las" | sed -n "s/.*\"points\":\([0-9]*\).*/\1/p") points"

kill -TERM "$server_pid"
wait "$server_pid"
server_pid=""
echo "server log:"
sed 's/^/  /' "$work/server.log"
