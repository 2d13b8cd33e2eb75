#!/usr/bin/env bash
# Builds the lprnet image with podman and prints its size.
# Usage: docker/build.sh [IMAGE]   (default localhost/lprnet:latest; as root)
# No registry is needed: when debian:12-slim is missing it is made with debootstrap from the
# host's Debian mirror (apt's own sources, security updates included) and imported under that
# name. The host's ccache and apt archives are lent to the build, so a build after ./setup.sh
# downloads and recompiles little.
set -euo pipefail
cd "$(dirname "$0")/.."
image=${1:-localhost/lprnet:latest}
base=docker.io/library/debian:12-slim
export CONTAINERS_CONF=${CONTAINERS_CONF:-$PWD/docker/containers.conf}
start=$(date +%s)

if ! podman image exists "$base"; then
  rootfs=$(mktemp -d)
  trap 'rm -rf "$rootfs"' EXIT
  mirror=$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
  [ -n "$mirror" ] || mirror=$(awk '$1 == "deb" {print $2; exit}' /etc/apt/sources.list)
  echo "making $base with debootstrap from $mirror"
  debootstrap --variant=minbase --cache-dir=/var/cache/apt/archives bookworm "$rootfs" "$mirror" \
    >/dev/null
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    cp /etc/apt/sources.list.d/debian.sources "$rootfs/etc/apt/sources.list.d/"
    rm -f "$rootfs/etc/apt/sources.list"
  fi
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  tar -C "$rootfs" -c . | podman import --quiet - "$base" >/dev/null
  echo "base image made in $(($(date +%s) - start)) s"
fi

ccache_dir=$(ccache -k cache_dir 2>/dev/null || echo "$HOME/.cache/ccache")
mkdir -p "$ccache_dir"
# --format docker keeps the HEALTHCHECK (OCI images have none).
podman build --pull=never --format docker --volume "$ccache_dir:/ccache" \
  --volume /var/cache/apt/archives:/var/cache/apt/archives \
  -f docker/Dockerfile -t "$image" .
podman image prune -f >/dev/null  # the replaced image and the build stage
size=$(podman image inspect --format '{{.Size}}' "$image")
echo "image $image: $((size / 1000000)) MB, built in $(($(date +%s) - start)) s"
