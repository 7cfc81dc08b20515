#!/usr/bin/env bash
# Build a CUDA Kokkos 3.4.01 (patched, scripts/gpu/fetch-kokkos.sh) and the FracH2 engine
# against it in engine-only mode (no Trilinos), with the GPU check program.
# ARCHITECTURE.md §7.  Works on the CPU machines (nvcc, no GPU: compile only) and on the GPU
# machine (no network: carry .gpu/kokkos-3.4.01-src.tar.gz).
#
#   scripts/gpu/build-cuda.sh [BUILD_DIR]        (default <repo>/build-cuda)
#
# Layout under BUILD_DIR:
#   kokkos-build/     Kokkos build tree (CUDA + Serial, Kokkos_ARCH_$KOKKOS_ARCH)
#   kokkos-install/   Kokkos prefix (bin/nvcc_wrapper, lib/cmake/Kokkos)
#   frach2/           FracH2 build tree (FRACH2_ENABLE_TRILINOS=OFF, FRACH2_ENABLE_CUDA=ON)
#
# Environment:
#   JOBS                 parallel compile jobs (default: nproc)
#   KOKKOS_ARCH          Kokkos GPU arch option (default HOPPER90, from the project's patch)
#   CMAKE_BUILD_TYPE     default Release
#   FRACH2_TARGETS       FracH2 targets to build (default: all)
#   FRACH2_CMAKE_ARGS    extra arguments for the FracH2 configure
#   FRACH2_GPU_DIR       where fetch-kokkos.sh keeps the source (default <repo>/.gpu)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
build="${1:-$repo/build-cuda}"
mkdir -p "$build"
build="$(cd "$build" && pwd)"
jobs="${JOBS:-$(nproc)}"
arch="${KOKKOS_ARCH:-HOPPER90}"
btype="${CMAKE_BUILD_TYPE:-Release}"
gpu_dir="${FRACH2_GPU_DIR:-$repo/.gpu}"
export FRACH2_GPU_DIR="$gpu_dir"

log() { echo "[build-cuda] $*"; }
die() { echo "[build-cuda] ERROR: $*" >&2; exit 1; }
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$(now)" 'BEGIN{printf "%.1f", b-a}'; }

# --- CUDA toolkit -------------------------------------------------------------------
if ! command -v nvcc >/dev/null 2>&1; then
  for d in /usr/local/cuda/bin /usr/local/cuda-*/bin; do
    if [[ -x "$d/nvcc" ]]; then export PATH="$d:$PATH"; break; fi
  done
fi
command -v nvcc >/dev/null 2>&1 || die "nvcc not found (PATH, /usr/local/cuda*/bin)"
export CUDACXX="${CUDACXX:-$(command -v nvcc)}"
log "nvcc: $(command -v nvcc) ($(nvcc --version | sed -n 's/.*release \([0-9.]*\).*/\1/p'))"
log "cmake: $(cmake --version | head -1); jobs: $jobs; arch: $arch; build: $build"

gen=()
if command -v ninja >/dev/null 2>&1; then gen=(-G Ninja); fi

t_all="$(now)"

# --- Kokkos source ------------------------------------------------------------------
"$here/fetch-kokkos.sh"
ksrc="$gpu_dir/kokkos-3.4.01-src"

# --- Kokkos -------------------------------------------------------------------------
kbuild="$build/kokkos-build"
kprefix="$build/kokkos-install"
t0="$(now)"
if [[ ! -f "$kbuild/CMakeCache.txt" ]]; then
  cmake -S "$ksrc" -B "$kbuild" "${gen[@]}" \
    -DCMAKE_BUILD_TYPE="$btype" \
    -DCMAKE_INSTALL_PREFIX="$kprefix" \
    -DCMAKE_CXX_COMPILER="$ksrc/bin/nvcc_wrapper" \
    -DCMAKE_CXX_STANDARD=17 \
    -DKokkos_ENABLE_SERIAL=ON \
    -DKokkos_ENABLE_CUDA=ON \
    -DKokkos_ENABLE_CUDA_LAMBDA=ON \
    -DKokkos_ARCH_"$arch"=ON \
    -DKokkos_ENABLE_TESTS=OFF \
    -DKokkos_ENABLE_EXAMPLES=OFF \
    -DCMAKE_POSITION_INDEPENDENT_CODE=ON
elif ! grep -Eq '^CMAKE_POSITION_INDEPENDENT_CODE:[A-Z]+=(ON|TRUE|1)$' "$kbuild/CMakeCache.txt"; then
  # (an older tree without it: libfrach2_cuda_operator.so links Kokkos into a shared library)
  cmake "$kbuild" -DCMAKE_POSITION_INDEPENDENT_CODE=ON
fi
cmake --build "$kbuild" -j "$jobs"
cmake --install "$kbuild" >/dev/null
[[ -x "$kprefix/bin/nvcc_wrapper" ]] || die "no $kprefix/bin/nvcc_wrapper after install"
log "Kokkos built and installed in $(elapsed "$t0") s -> $kprefix"

# --- FracH2 (engine-only, CUDA) -------------------------------------------------------
fbuild="$build/frach2"
t0="$(now)"
# shellcheck disable=SC2086
cmake -S "$repo" -B "$fbuild" "${gen[@]}" \
  -DCMAKE_BUILD_TYPE="$btype" \
  -DFRACH2_ENABLE_TRILINOS=OFF \
  -DFRACH2_ENABLE_CUDA=ON \
  -DFRACH2_ENABLE_TESTS=OFF \
  -DFRACH2_ENABLE_BENCHMARKS=OFF \
  -DFRACH2_ENABLE_GPU_CHECK=ON \
  -DCMAKE_POSITION_INDEPENDENT_CODE=ON \
  -DKokkos_ROOT="$kprefix" \
  -DCMAKE_CXX_COMPILER="$kprefix/bin/nvcc_wrapper" \
  ${FRACH2_CMAKE_ARGS:-}
log "FracH2 configured in $(elapsed "$t0") s"
t0="$(now)"
targets=()
for t in ${FRACH2_TARGETS:-}; do targets+=(--target "$t"); done
cmake --build "$fbuild" -j "$jobs" "${targets[@]}"
log "FracH2 built in $(elapsed "$t0") s (${FRACH2_TARGETS:-all})"
log "total $(elapsed "$t_all") s"
