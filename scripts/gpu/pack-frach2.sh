#!/usr/bin/env bash
# Pack frach2 (built here against Debian's Trilinos) with the CUDA operator library for the GPU
# machine (Ubuntu, no Trilinos): the frach2 executable, libfrach2_cuda_operator.so, and the
# Debian shared libraries frach2 needs that the GPU machine may lack (Trilinos, Open MPI with the
# MCA components whose own dependencies come along, BLAS/LAPACK, gfortran), as one xz tarball
# small enough to carry (the device tool's 64 MiB).  scripts/gpu/run-frach2.sh unpacks and runs it.
#
#   scripts/gpu/pack-frach2.sh [HOST_BUILD] [CUDA_BUILD] [OUT_TARBALL]
#     defaults: build, build-cuda, .gpu/frach2-gpu.tar.xz
#
# Make the two builds first:
#   ninja -C build frach2
#   JOBS=2 FRACH2_TARGETS=frach2_cuda_operator scripts/gpu/build-cuda.sh build-cuda
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
hb="${1:-$repo/build}"
cb="${2:-$repo/build-cuda}"
out="${3:-$repo/.gpu/frach2-gpu.tar.xz}"
exe="$hb/src/frach2"
lib="$cb/frach2/packages/core/gpu/libfrach2_cuda_operator.so"
die() { echo "[pack-frach2] ERROR: $*" >&2; exit 1; }
[[ -x "$exe" ]] || die "$exe is missing (ninja -C $hb frach2)"
[[ -f "$lib" ]] || die "$lib is missing (FRACH2_TARGETS=frach2_cuda_operator scripts/gpu/build-cuda.sh $cb)"
# The library exports its entry point and nothing of Kokkos (cuda_operator.map).
exports="$(nm -D --defined-only "$lib")"  # (not piped into grep -q: pipefail and SIGPIPE)
if grep Kokkos <<<"$exports" >/dev/null; then die "$lib exports Kokkos symbols (version script not applied?)"; fi
grep ' frach2_create_device_matrix$' <<<"$exports" >/dev/null || die "$lib lacks frach2_create_device_matrix"

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
dst="$stage/frach2-gpu"
mkdir -p "$dst/bin" "$dst/lib/openmpi3"
cp "$exe" "$dst/bin/"
cp "$lib" "$dst/lib/"
# glibc, libstdc++ and libgcc_s are the GPU machine's own (newer, backward compatible); so is cuBLAS
# (the batched apply's: 54 + 542 MB, over the carry's 64 MiB; run-frach2.sh finds the toolkit's).
system_lib() { [[ "$1" =~ /(libc|libm|libdl|libpthread|librt|ld-linux-x86-64|libstdc\+\+|libgcc_s|libcublas|libcublasLt)\.so ]]; }
copy_deps() {  # the resolved dependencies of $1 (ldd), except the system's; an unresolved one stops
  local deps; deps="$(ldd "$1")"
  if grep 'not found' <<<"$deps" >/dev/null; then die "$1 has unresolved libraries: $(grep 'not found' <<<"$deps" | tr -s ' \t\n' ' ')"; fi
  awk '/=> \//{print $3}' <<<"$deps" | while read -r so; do
    system_lib "$so" && continue
    [[ -e "$dst/lib/$(basename "$so")" ]] || cp -L "$so" "$dst/lib/"
  done
}
copy_deps "$exe"
copy_deps "$lib"  # (libcudart)
# Open MPI opens its MCA components at MPI_Init (run-frach2.sh points it here).
comp=/usr/lib/x86_64-linux-gnu/openmpi/lib/openmpi3
if [[ -d "$comp" ]]; then
  for so in "$comp"/*.so; do
    cp "$so" "$dst/lib/openmpi3/"
    copy_deps "$so"
  done
  [[ -d /usr/share/openmpi ]] && cp -r /usr/share/openmpi "$dst/share-openmpi"
fi
{
  echo "frach2 packed $(date -u +%FT%TZ) from $(git -C "$repo" rev-parse --short HEAD)$(git -C "$repo" diff --quiet || echo '+changes')"
  echo "frach2: $exe"
  echo "CUDA operator library: $lib"
} > "$dst/PACKED.txt"
mkdir -p "$(dirname "$out")"
tar -C "$stage" -cJf "$out" frach2-gpu
echo "[pack-frach2] $out: $(du -h "$out" | cut -f1) ($(du -sh "$dst" | cut -f1) unpacked, $(ls "$dst/lib" | wc -l) libraries)"
