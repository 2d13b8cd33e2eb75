#!/usr/bin/env bash
# Proves the image: a serving container (port published on 127.0.0.1) and a training worker
# share one model volume; the host's lprnet-client registers the sample scene on the first and
# trains a short job on the second, the serving container then lists the new version, and both
# stop on SIGTERM with exit status 0 within their drain time.
# Usage: docker/smoke.sh [IMAGE]   (after docker/build.sh and ./setup.sh; as root)
set -euo pipefail
cd "$(dirname "$0")/.."
image=${1:-localhost/lprnet:latest}
bin=${LPRNET_BUILD:-build}
export CONTAINERS_CONF=${CONTAINERS_CONF:-$PWD/docker/containers.conf}
name=lprnet-smoke-$$
volume=$name-models
drain=10
work=$(mktemp -d)
start=$(date +%s)
cleanup() {
  podman rm -f -t 0 "$name-serve" "$name-train" >/dev/null 2>&1 || true
  podman volume rm -f "$volume" >/dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
fail() {
  echo "smoke: FAILED: $*"
  cat "$work/podman.log" 2>/dev/null || true
  for c in "$name-serve" "$name-train"; do echo "--- $c"; podman logs "$c" 2>&1 | tail -n 30 || true; done
  exit 1
}
free_port() { /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
serve_port=$(free_port)
train_port=$(free_port)
client() { local port=$1; shift; "$bin/client/lprnet-client" --server "127.0.0.1:$port" "$@"; }
# No systemd here to time healthchecks: they run on demand (podman healthcheck run); podman's
# complaints about the missing timers go to podman.log, shown only on failure.
run=(podman run -d --health-interval disable)
args=(--listen 0.0.0.0:50051 --model-root /var/lib/lprnet/models --drain-seconds "$drain")

podman volume create "$volume" >/dev/null
"${run[@]}" --name "$name-serve" -p "127.0.0.1:$serve_port:50051" -v "$volume:/var/lib/lprnet/models" \
  "$image" "${args[@]}" --no-training --reload-seconds 2 >/dev/null 2>>"$work/podman.log"
"${run[@]}" --name "$name-train" -p "127.0.0.1:$train_port:50051" -v "$volume:/var/lib/lprnet/models" \
  "$image" "${args[@]}" >/dev/null 2>>"$work/podman.log"

# The image's own HEALTHCHECK (lprnet-client health inside the container).
wait_healthy() {
  for _ in $(seq 120); do
    if podman healthcheck run "$1" >/dev/null 2>&1; then return 0; fi
    [ "$(podman inspect -f '{{.State.Status}}' "$1")" = running ] || fail "$1 exited"
    sleep 1
  done
  fail "$1 not healthy after 120 s"
}
wait_healthy "$name-serve"
wait_healthy "$name-train"
echo "smoke: both containers healthy after $(($(date +%s) - start)) s"
client "$serve_port" health >/dev/null || fail "serving port 127.0.0.1:$serve_port does not answer"

"$bin/core/cli/lprnet" scene --seed 1 "$work" >/dev/null
client "$serve_port" register --source "$work/photo.las" --target "$work/lidar.las" \
  --report "$work/report.json" >/dev/null || fail "register"
client "$serve_port" evaluate --source "$work/photo.las" --target "$work/lidar.las" \
  --transform "$work/report.json" --gt "$work/gt.txt" --json >"$work/eval.json" || fail "evaluate"
/usr/bin/python3 - "$work/report.json" "$work/eval.json" <<'PY' || fail "registration result"
import json, sys
report, ev = (json.load(open(p)) for p in sys.argv[1:])
assert report["quality"]["verdict"] == "good", report["quality"]
assert ev["gt"]["strict"], ev["gt"]
print("smoke: registered through the container: verdict good, RRE %.3f deg, RTE %.3f m"
      % (ev["gt"]["rre_deg"], ev["gt"]["rte_m"]))
PY

client "$train_port" train --data "$work/lidar.las" --name smoke --steps 8 --seed 1 \
  >"$work/train.log" 2>&1 || { cat "$work/train.log"; fail "training job"; }
listed=""
for _ in $(seq 30); do
  if client "$serve_port" models --json 2>/dev/null | grep -q '"name":"smoke"'; then listed=1; break; fi
  sleep 1
done
[ -n "$listed" ] || fail "the serving container does not list smoke/1"
echo "smoke: trained smoke/1 on the worker; the serving container lists it"

t0=$(date +%s)
podman stop -t $((drain + 20)) "$name-serve" "$name-train" >"$work/stop.log" 2>&1 ||
  { cat "$work/stop.log"; fail "podman stop"; }
took=$(($(date +%s) - t0))
for c in "$name-serve" "$name-train"; do
  code=$(podman inspect -f '{{.State.ExitCode}}' "$c")
  [ "$code" = 0 ] || fail "$c exited $code after SIGTERM"
done
[ "$took" -le "$drain" ] || fail "stopping took $took s, more than the $drain s drain"
echo "smoke: both stopped on SIGTERM with status 0 in $took s; passed in $(($(date +%s) - start)) s"
