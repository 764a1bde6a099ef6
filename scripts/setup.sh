#!/usr/bin/env bash
# Installs what is missing (Debian packages), then configures and builds rtdiff into ./build.
# Used by quickstart.sh and test.sh; safe to run again (it only installs what is absent).
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ccache pkg-config
  libtorch-dev libopenblas0-pthread
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libeigen3-dev libabsl-dev libspdlog-dev libgtest-dev nlohmann-json3-dev
  libmujoco-dev libqhull-dev libhdf5-dev zlib1g-dev libcli11-dev prometheus-cpp-dev
  python3-h5py python3-numpy python3-matplotlib python3-grpcio python3-protobuf openssl
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for pkg in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
fi

BUILD_DIR="${RTDIFF_BUILD_DIR:-build}"
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE="${RTDIFF_BUILD_TYPE:-RelWithDebInfo}" \
  ${RTDIFF_CMAKE_ARGS:-}
# RTDIFF_BUILD_TARGETS: build only these targets (the quickstart builds its three binaries).
cmake --build "$BUILD_DIR" -j"$(nproc)" ${RTDIFF_BUILD_TARGETS:+--target $RTDIFF_BUILD_TARGETS}
