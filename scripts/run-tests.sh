#!/usr/bin/env bash
# README command 2: install what is missing, build, and run the whole test suite
# (unit tests, application tests, MPI tests on 1 and 2 ranks, the install test).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
cd "${FRACH2_BUILD_DIR:-build}"
ctest --output-on-failure -j "${FRACH2_TEST_JOBS:-2}" "$@"
