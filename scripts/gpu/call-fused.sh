#!/usr/bin/env bash
# On the GPU machine (device tool), one call: the batched apply before / after the fused kernel
# (issue 34 target 2; benchmarks/gpu/README.md, "2026-12-25 (evening)"), both binaries prebuilt here
# with CI's nvcc 13 (sm_90) and carried:
#   .gpu/prebuilt-fused/before/frach2_h2_gpu_check   the commit before (auto = round-wise team kernel + cuBLAS)
#   .gpu/prebuilt-fused/after/frach2_h2_gpu_check    the fused kernel
# Steps (each runs run-prepared.sh's batched256 (N = 65,536; the after binary also compares every
# device result with the host's build, tol 1e-12), batched1m (2^20, with the fenced phase profile) and
# batched2m (2^21)):
#   before   the before binary, its default backend (auto)
#   after    the after binary, FRACH2_BATCHED_BACKENDS=$AFTER_BACKENDS (default auto,auto@32,rounds,fused;
#            rounds = before's auto; "@32": FRACH2_FUSED_CHUNK = 32 vectors per team)
#   mma      the after binary, $MMA_BACKENDS (default auto-mma,auto-mma@32,fused-mma,fused-mma@32: the
#            tensor-core variant, in a process of its own, so that a failure there cannot take the other
#            numbers with it)
# (the first call of 2026-12-25 evening ran 67c2cf8 with auto,rounds,fused and auto-mma,fused-mma)
# Logs: $OUT/<step>.tar.gz (run-prepared's per-part logs and summary), $OUT/summary.txt (the SUMMARY lines).
#   run(command="bash scripts/gpu/call-fused.sh", carry=[".gpu/prebuilt-fused"], timeout_s=600)
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${OUT:-$repo/gpu-out}"
work=/tmp/call-fused
mkdir -p "$out" "$work"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader
step() {  # name, prebuilt dir, backends ("" = the binary's default)
  local name=$1 pre=$2 backends=$3 t0
  t0=$(date +%s)
  mkdir -p "$work/$name"
  if [[ -n $backends ]]; then
    OUT="$work/$name" FRACH2_BATCHED_BACKENDS=$backends FRACH2_PREBUILT="$pre" \
      bash "$here/run-prepared.sh" batched256 batched1m batched2m > "$work/$name/stdout.txt" 2>&1
  else
    OUT="$work/$name" FRACH2_PREBUILT="$pre" \
      bash "$here/run-prepared.sh" batched256 batched1m batched2m > "$work/$name/stdout.txt" 2>&1
  fi
  tar -czf "$out/$name.tar.gz" -C "$work" "$name"
  echo "== $name: $(( $(date +%s) - t0 )) s" | tee -a "$out/summary.txt"
  grep -h -E 'SUMMARY|vs host|phases|FAILED|rc [1-9]' "$work/$name"/*.log 2>/dev/null | sed "s/^/$name: /" | tee -a "$out/summary.txt"
}
step before "$repo/.gpu/prebuilt-fused/before" ""
step after "$repo/.gpu/prebuilt-fused/after" "${AFTER_BACKENDS:-auto,auto@32,rounds,fused}"
step mma "$repo/.gpu/prebuilt-fused/after" "${MMA_BACKENDS:-auto-mma,auto-mma@32,fused-mma,fused-mma@32}"
exit 0
