#!/usr/bin/env bash
# Configures and builds FracH2 (Release) in ${FRACH2_BUILD_DIR:-build}.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${FRACH2_BUILD_DIR:-build}
JOBS=${FRACH2_JOBS:-$(nproc)}
GEN=()
command -v ninja >/dev/null && GEN=(-G Ninja)
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  cmake -S . -B "$BUILD" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$PWD/$BUILD/install" "$@"
fi
start=$(date +%s)
cmake --build "$BUILD" --parallel "$JOBS"
echo "build: $(( $(date +%s) - start )) s"
