#!/usr/bin/env bash
# Installs lprnet's dependencies from Debian 12 packages and builds it into ./build.
# Usage: ./setup.sh   (as root, or with sudo available; LPRNET_CMAKE_ARGS adds CMake options)
set -euo pipefail
cd "$(dirname "$0")"

PACKAGES=(
  cmake ninja-build g++ lld ccache libopenblas0-openmp libtorch-dev
  libeigen3-dev libpcl-dev libnanoflann-dev libgdal-dev libproj-dev libpng-dev
  libgrpc++-dev prometheus-cpp-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc grpc-proto
  libspdlog-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-grpcio python3-protobuf python3-numpy
  nodejs
)
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; fi
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${PACKAGES[@]}"

# Debian's nodejs comes without npm; a nodejs from elsewhere (NodeSource) bundles it and conflicts
# with Debian's npm package, so npm is installed only when no npm is there yet.
if [ "${LPRNET_NO_TEST_ORACLES:-0}" != 1 ] && ! command -v npm >/dev/null; then
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends npm
fi

# The tests' independent LAZ decoder (laz-perf's WASM build) from the npm registry; an image
# build that runs no tests skips it with LPRNET_NO_TEST_ORACLES=1.
if [ "${LPRNET_NO_TEST_ORACLES:-0}" != 1 ] && [ ! -f .cache/lazperf/node_modules/laz-perf/package.json ]; then
  npm install --prefix .cache/lazperf --no-audit --no-fund --loglevel=error laz-perf@0.0.7
fi

# The manifests' offline check (deploy/check/check.js): kustomize and the Kubernetes OpenAPI
# models, pinned, from the npm registry.
if [ "${LPRNET_NO_TEST_ORACLES:-0}" != 1 ] && [ ! -f .cache/k8s/node_modules/kubernetes-models/package.json ]; then
  npm install --prefix .cache/k8s --no-audit --no-fund --loglevel=error \
    kustomize@4.5.4 kubernetes-models@4.5.1 js-yaml@4.1.0
fi

# Paths relative to the repository in ccache's keys, and the compiler known by its content, so
# the image's build stage (docker/build.sh lends it this cache) hits what this build left.
# ccache also hashes the locale, so the build runs without one (as the image's build stage).
export CCACHE_BASEDIR="$PWD" CCACHE_COMPILERCHECK=content
unset LANG LC_ALL LC_CTYPE LC_MESSAGES
# shellcheck disable=SC2086  # LPRNET_CMAKE_ARGS: extra options, split on spaces
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release ${LPRNET_CMAKE_ARGS:-}
cmake --build build -j2
