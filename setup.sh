#!/usr/bin/env bash
# Installs lprnet's dependencies from Debian 12 packages and builds it into ./build.
# Usage: ./setup.sh   (as root, or with sudo available)
set -euo pipefail
cd "$(dirname "$0")"

PACKAGES=(
  cmake ninja-build g++ lld ccache libopenblas0-openmp libtorch-dev
  libeigen3-dev libpcl-dev libnanoflann-dev libgdal-dev libproj-dev libpng-dev
  libgrpc++-dev prometheus-cpp-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc grpc-proto
  libspdlog-dev libcli11-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev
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

cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build build -j2
