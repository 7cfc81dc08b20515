#!/usr/bin/env bash
# CI (no GPU, nvcc installed): fetch and patch Kokkos 3.4.01, build it for CUDA (sm_90)
# and compile the GPU programs of packages/core/gpu (frach2_kokkos_cuda_smoke,
# frach2_h2_gpu_check, libfrach2_cuda_operator.so) without running them (they run through the device tool,
# ARCHITECTURE.md §7).  Called from .ci/run.
#
#   scripts/gpu/ci-compile.sh [BUILD_DIR]     (default <repo>/build-ci-cuda)
#
# JOBS defaults to 2 (the CI machine).  Skips with exit code 0 and a message if no nvcc
# is found, unless FRACH2_REQUIRE_NVCC=1.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
build="${1:-$repo/build-ci-cuda}"

if ! command -v nvcc >/dev/null 2>&1 && ! ls /usr/local/cuda/bin/nvcc /usr/local/cuda-*/bin/nvcc >/dev/null 2>&1; then
  if [[ "${FRACH2_REQUIRE_NVCC:-0}" == 1 ]]; then
    echo "[ci-compile] ERROR: no nvcc found" >&2; exit 1
  fi
  echo "[ci-compile] no nvcc found: GPU compile skipped"
  exit 0
fi

start=$(date +%s)
JOBS="${JOBS:-2}" FRACH2_TARGETS="frach2_kokkos_cuda_smoke frach2_h2_gpu_check frach2_cuda_operator" \
  "$here/build-cuda.sh" "$build"
for t in frach2_kokkos_cuda_smoke frach2_h2_gpu_check; do
  f="$build/frach2/packages/core/gpu/$t"
  [[ -x "$f" ]] || { echo "[ci-compile] ERROR: $f was not built" >&2; exit 1; }
  # The binary must carry sm_90 device code (cuobjdump is optional on CI machines).
  if command -v cuobjdump >/dev/null 2>&1; then
    cuobjdump --list-elf "$f" | grep -q sm_90 || { echo "[ci-compile] ERROR: no sm_90 code in $f" >&2; exit 1; }
  fi
done
# The CUDA operator library (frach2's Execution space = Cuda): sm_90 code, two exported symbols
# (the entry point and its version, FracH2_DeviceMatrix.hpp).
so="$build/frach2/packages/core/gpu/libfrach2_cuda_operator.so"
[[ -f "$so" ]] || { echo "[ci-compile] ERROR: $so was not built" >&2; exit 1; }
if command -v cuobjdump >/dev/null 2>&1; then
  cuobjdump --list-elf "$so" | grep -q sm_90 || { echo "[ci-compile] ERROR: no sm_90 code in $so" >&2; exit 1; }
fi
exports="$(nm -D --defined-only "$so" | awk '{print $NF}' | sort -u)"
[[ "$exports" == "$(printf 'frach2_create_device_matrix\nfrach2_device_matrix_version')" ]] || {
  echo "[ci-compile] ERROR: $so exports other than frach2_create_device_matrix and frach2_device_matrix_version:" \
       "$(echo "$exports" | head -5)" >&2; exit 1; }
echo "[ci-compile] GPU targets compiled (not run: no GPU here) in $(( $(date +%s) - start )) s"
