#!/usr/bin/env bash
# One device call (prepared 2026-12-23; benchmarks/gpu/README.md): the build with the Gram rows and the
# projection on the device (new/), against the last commit's engine (base/: the same binary
# compiled for the host ISA, and portable), all from .gpu/prebuilt-call12 (git-ignored):
#   new/x86-64-v4, new/x86-64-v3    frach2_h2_gpu_check of this tree, for each ISA:
#       JOBS=2 FRACH2_TARGETS=frach2_h2_gpu_check FRACH2_CMAKE_ARGS="-DFRACH2_BELOS_DIR=$PWD/.gpu/teuchos-belos \
#         -DFRACH2_GPU_HOST_MARCH=x86-64-v4" bash scripts/gpu/build-cuda.sh build-cuda
#       then copy build-cuda/frach2/packages/core/gpu/frach2_h2_gpu_check there, with a BUILT.txt line
#   base/ (portable), base/x86-64-v4, base/x86-64-v3    the same from 7d9982a (the baseline)
#   run(command="bash scripts/gpu/call12.sh", carry=[".gpu/prebuilt-call12"], timeout_s=600)
# Output: $OUT/summary-all.txt and $OUT/logs.tar.gz (the device tool returns at most 8 files).
set -u
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
B="$repo/.gpu/prebuilt-call12"
o="${OUT:-$repo/gpu-out}"
run() { local d=$1; shift; mkdir -p "$o/$d"; OUT="$o/$d" FRACH2_PREBUILT="$B/${d%%-*}" bash "$repo/scripts/gpu/run-prepared.sh" "$@"; }
FRACH2_TRACE_MEMORY=1 run new lean1m lean1m-hostla lean1m-p0
run new-2m lean2m
run base lean1m
FRACH2_ISA=portable run base-portable lean1m
cat "$o"/*/summary.txt > "$o/summary-all.txt"
tar czf "$o/logs.tar.gz" -C "$o" new new-2m base base-portable && rm -rf "$o"/new "$o"/new-2m "$o"/base "$o"/base-portable
