#!/usr/bin/env bash
# On the GPU machine (device tool, ARCHITECTURE.md §7): build the CUDA Kokkos and the GPU
# programs from the carried Kokkos tarball, then run the Kokkos smoke test and the H2
# GPU-vs-host check.  Logs go to $OUT (or $1, default ./gpu-out).  One call:
#
#   run(command="bash scripts/gpu/gpu-run.sh", carry=[".gpu/kokkos-3.4.01-src.tar.gz"])
#
# Environment: BUILD_DIR (default /tmp/frach2-build-cuda), JOBS (default nproc),
# CHECK_ARGS (extra arguments for frach2_h2_gpu_check), ENGINE_SNAPSHOT (below),
# SKIP_BUILD=1 (only run the carried .gpu/prebuilt binaries).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${1:-${OUT:-$repo/gpu-out}}"
mkdir -p "$out"
build="${BUILD_DIR:-/tmp/frach2-build-cuda}"
summary="$out/summary.txt"
: > "$summary"
say() { echo "$*" | tee -a "$summary"; }

say "== gpu-run $(date -u +%FT%TZ) commit $(cd "$repo" && git rev-parse --short HEAD 2>/dev/null || echo '?')"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.sm,clocks.max.sm --format=csv,noheader 2>&1 | sed 's/^/GPU: /' | tee -a "$summary"
{ command -v nvcc >/dev/null || export PATH=/usr/local/cuda/bin:$PATH; }
say "nvcc $(nvcc --version | sed -n 's/.*release \([0-9.]*\).*/\1/p'), $(cmake --version | head -1), g++ $(g++ -dumpfullversion), $(nproc) cores"

cuda_root="$(dirname "$(dirname "$(command -v nvcc)")")"
export LD_LIBRARY_PATH="${LD_LIBRARY_PATH:+$LD_LIBRARY_PATH:}$cuda_root/lib64:$cuda_root/lib"
# Optional: binaries compiled on the CPU machine (.gpu/prebuilt, carried): run them first,
# so that a result comes back even if the build here fails.
pre="$repo/.gpu/prebuilt"
if [[ -x "$pre/frach2_h2_gpu_check" ]]; then
  say "-- prebuilt binaries (compiled on the CPU machine): $(cat "$pre/BUILT" 2>/dev/null)"
  "$pre/frach2_kokkos_cuda_smoke" > "$out/prebuilt_smoke.log" 2>&1
  say "prebuilt smoke rc $? : $(grep -E 'smoke:' "$out/prebuilt_smoke.log")"
  # shellcheck disable=SC2086
  "$pre/frach2_h2_gpu_check" ${CHECK_ARGS:-} > "$out/prebuilt_h2_gpu_check.log" 2>&1
  say "prebuilt h2_gpu_check rc $?"
  grep -E 'GPU 0|construction|apply|rel\.|SUMMARY|h2_gpu_check:' "$out/prebuilt_h2_gpu_check.log" | tee -a "$summary"
  if [[ "${SKIP_BUILD:-0}" == 1 ]]; then
    say "SKIP_BUILD=1: no build from source"
    grep -q 'h2_gpu_check: OK' "$out/prebuilt_h2_gpu_check.log" && grep -q 'smoke: OK' "$out/prebuilt_smoke.log"
    exit $?
  fi
  say "-- build from source"
fi

# Optional: build a committed snapshot of the engine instead of the working tree's
# (ENGINE_SNAPSHOT=.gpu/engine-head.tar.gz, made with `git archive HEAD packages/core/src
# packages/core/CMakeLists.txt packages/fracdiff/src packages/fracdiff/CMakeLists.txt`):
# unpacked over this machine's copy of the tree only.
if [[ -n "${ENGINE_SNAPSHOT:-}" ]]; then
  tar -C "$repo" -xzf "$repo/$ENGINE_SNAPSHOT" || exit 1
  say "engine sources from $ENGINE_SNAPSHOT (commit $(cat "$repo/${ENGINE_SNAPSHOT%.tar.gz}.commit" 2>/dev/null || echo '?'))"
fi

# Eigen3: the engine links Eigen3::Eigen (headers only).  If no Eigen3Config.cmake is
# installed, provide a minimal one pointing at the headers.
extra="${FRACH2_CMAKE_ARGS:-}"
have_eigen=0
for f in /usr/share/eigen3/cmake/Eigen3Config.cmake /usr/lib/cmake/eigen3/Eigen3Config.cmake \
         /usr/local/share/eigen3/cmake/Eigen3Config.cmake /usr/share/cmake/eigen3/Eigen3Config.cmake; do
  [[ -f $f ]] && have_eigen=1
done
if [[ $have_eigen == 0 ]]; then
  inc=/usr/include/eigen3
  [[ -d $inc ]] || inc=/usr/include
  shim=/tmp/eigen3-shim
  mkdir -p $shim
  cat > $shim/Eigen3Config.cmake <<EOF
if(NOT TARGET Eigen3::Eigen)
  add_library(Eigen3::Eigen INTERFACE IMPORTED)
  set_target_properties(Eigen3::Eigen PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "$inc")
endif()
set(EIGEN3_INCLUDE_DIR "$inc")
EOF
  cat > $shim/Eigen3ConfigVersion.cmake <<'EOF'
set(PACKAGE_VERSION "3.4.0")
set(PACKAGE_VERSION_COMPATIBLE TRUE)
EOF
  extra="$extra -DEigen3_DIR=$shim"
  say "no Eigen3Config.cmake found: using a shim ($inc)"
fi

t0=$(date +%s.%N)
FRACH2_CMAKE_ARGS="$extra" FRACH2_TARGETS="frach2_kokkos_cuda_smoke frach2_h2_gpu_check" \
  bash "$here/build-cuda.sh" "$build" > "$out/build.log" 2>&1
rc_build=$?
t1=$(date +%s.%N)
grep '^\[build-cuda\]' "$out/build.log" | tee -a "$summary"
say "build rc $rc_build, $(awk -v a=$t0 -v b=$t1 'BEGIN{printf "%.1f", b-a}') s wall"
if [[ $rc_build != 0 ]]; then
  grep -E -B2 -A6 'error|Error' "$out/build.log" | head -80
  tail -40 "$out/build.log"
  exit 1
fi
bin="$build/frach2/packages/core/gpu"
command -v cuobjdump >/dev/null && cuobjdump --list-elf "$bin/frach2_h2_gpu_check" 2>&1 | sed 's/^/elf: /' | head -3 | tee -a "$summary"

"$bin/frach2_kokkos_cuda_smoke" > "$out/smoke.log" 2>&1
rc_smoke=$?
grep -E 'dot:|UVM|half_t|smoke' "$out/smoke.log" | tee -a "$summary"
say "smoke rc $rc_smoke"

# shellcheck disable=SC2086
"$bin/frach2_h2_gpu_check" ${CHECK_ARGS:-} > "$out/h2_gpu_check.log" 2>&1
rc_check=$?
cat "$out/h2_gpu_check.log" | tee -a "$summary" >/dev/null
cat "$out/h2_gpu_check.log"
say "h2_gpu_check rc $rc_check"
[[ $rc_smoke == 0 && $rc_check == 0 ]]
