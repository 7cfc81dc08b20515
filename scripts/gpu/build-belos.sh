#!/usr/bin/env bash
# Build Teuchos + Belos from Debian bookworm's Trilinos 13.2.0 source, WITHOUT Kokkos, MPI or
# Fortran, as static libraries, for the GPU program frach2_belos_gpu_check (Belos CG on the
# engine's Kokkos Views in device memory).  Debian's Teuchos links Debian's
# own host-only Kokkos and must not share a process with the CUDA Kokkos (ARCHITECTURE.md §7);
# Teuchos' core does not need Kokkos at all, and Belos reaches FracH2's vectors only through
# its traits (packages/tpetra/src/FracH2_BelosKokkos.hpp), so this stack is Kokkos-free.
#
#   scripts/gpu/build-belos.sh [PREFIX]        (default <repo>/.gpu/teuchos-belos)
#
# then:  FRACH2_CMAKE_ARGS="-DFRACH2_BELOS_DIR=PREFIX" scripts/gpu/build-cuda.sh
#
# BLAS / LAPACK: Debian's reference libblas.a / liblapack.a (static: the binary carries them;
# it then needs only libgfortran.so.5 and libquadmath.so.0, copied to PREFIX/lib-runtime for
# the GPU machine).  118 compile units, a few minutes on 2 cores, no GPU needed.
#
# Environment: JOBS (default nproc), FRACH2_GPU_DIR (default <repo>/.gpu).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
gpu_dir="${FRACH2_GPU_DIR:-$repo/.gpu}"
export FRACH2_GPU_DIR="$gpu_dir"
prefix="${1:-$gpu_dir/teuchos-belos}"
jobs="${JOBS:-$(nproc)}"
top="Trilinos-trilinos-release-13-2-0"
log() { echo "[build-belos] $*"; }
die() { echo "[build-belos] ERROR: $*" >&2; exit 1; }

if [[ -f "$prefix/lib/cmake/Belos/BelosConfig.cmake" ]]; then
  log "already installed: $prefix"
  exit 0
fi
"$here/fetch-kokkos.sh" --orig
orig="$gpu_dir/download/trilinos_13.2.0.orig.tar.gz"
[[ -f "$orig" ]] || die "no $orig"

blas=/usr/lib/x86_64-linux-gnu/libblas.a
lapack=/usr/lib/x86_64-linux-gnu/liblapack.a
[[ -f "$blas" && -f "$lapack" ]] || die "$blas / $lapack missing (apt-get install libblas-dev liblapack-dev)"

src="$gpu_dir/teuchos-belos-src"
build="$gpu_dir/teuchos-belos-build"
if [[ ! -d "$src/$top/packages/belos" ]]; then
  rm -rf "$src" && mkdir -p "$src"
  log "extracting the TriBITS tree, packages/teuchos and packages/belos"
  tar -C "$src" -xzf "$orig" --exclude="$top/packages/*"
  tar -C "$src" -xzf "$orig" "$top/packages/teuchos" "$top/packages/belos"
  # g++ 12/13: Teuchos_BigUIntDecl.hpp uses std::uint32_t without <cstdint>.
  sed -i 's|#include <iosfwd>|#include <iosfwd>\n#include <cstdint>|' \
    "$src/$top/packages/teuchos/core/src/Teuchos_BigUIntDecl.hpp"
fi
gen=()
command -v ninja >/dev/null 2>&1 && gen=(-G Ninja)
cmake -S "$src/$top" -B "$build" "${gen[@]}" \
  -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$prefix" -DBUILD_SHARED_LIBS=OFF \
  -DCMAKE_POSITION_INDEPENDENT_CODE=ON \
  -DTrilinos_ENABLE_ALL_OPTIONAL_PACKAGES=OFF -DTrilinos_ASSERT_MISSING_PACKAGES=OFF \
  -DTrilinos_ENABLE_Teuchos=ON -DTrilinos_ENABLE_Belos=ON -DTrilinos_ENABLE_Kokkos=OFF \
  -DTeuchos_ENABLE_KokkosCompat=OFF -DTeuchos_ENABLE_KokkosComm=OFF \
  -DTPL_ENABLE_MPI=OFF -DTrilinos_ENABLE_Fortran=OFF \
  -DTPL_BLAS_LIBRARIES="$blas" -DTPL_LAPACK_LIBRARIES="$lapack" \
  -DTrilinos_ENABLE_TESTS=OFF -DTrilinos_ENABLE_EXAMPLES=OFF > "$build.configure.log" 2>&1 ||
  die "configure failed: $build.configure.log"
t0=$(date +%s)
cmake --build "$build" -j "$jobs"
cmake --install "$build" > /dev/null
mkdir -p "$prefix/lib-runtime"
for l in libgfortran.so.5 libquadmath.so.0; do
  p="$(ldconfig -p | awk -v l="$l" '$1 == l {print $NF; exit}')"
  [[ -n "$p" ]] && cp -L "$p" "$prefix/lib-runtime/"
done
log "Teuchos + Belos built in $(( $(date +%s) - t0 )) s -> $prefix"
