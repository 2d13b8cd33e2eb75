# Sourced by the training scripts: generates the project's own 120 m scenes into a temporary
# folder (removed on exit) and lists their clouds in the array `data`.
# Usage: training_scenes SEED...
training_scenes() {
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  data=()
  for seed in "$@"; do
    build/core/cli/lprnet scene --seed "$seed" --size 120 "$work/scene$seed" 2>/dev/null
    data+=("$work/scene$seed/lidar.las" "$work/scene$seed/photo.las")
  done
}
