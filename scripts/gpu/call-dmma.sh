#!/usr/bin/env bash
# On the GPU machine (device tool), one call: the batched apply's register-direct tensor-core kernel
# (FracH2_H2BatchedApply.hpp dmmaCall, "frach2::batched_fused_dmma"; issue 34 target 2;
# benchmarks/gpu/README.md, "2026-12-25 (night)") against d939be0's auto, both binaries prebuilt here
# with CI's nvcc 13 (sm_90) and carried:
#   .gpu/prebuilt-dmma/before/frach2_h2_gpu_check   d939be0 (auto = fused SIMT kernel for coupling + upsweep,
#                                                   rounds / cuBLAS for the rest; never measured before)
#   .gpu/prebuilt-dmma/after/frach2_h2_gpu_check    + the dmma kernel (backends dmma, auto-dmma, auto-dmma-nf)
# First the DMMA fragment layout probe (packages/core/gpu/dmma_layout_probe.cu, nvcc there, one warp).
# Steps (run-prepared.sh's batched256 (N = 65,536, every device result against the host's build, tol
# 1e-12), batched1m (2^20, with the fenced phase profile) and batched2m (2^21)):
#   before   the before binary, FRACH2_BATCHED_BACKENDS=$BEFORE_BACKENDS (default auto,rounds)
#   after    the after binary, $AFTER_BACKENDS (default auto,auto-dmma-nf,auto-dmma,dmma,auto-dmma@32)
#   nt2      the after binary with FRACH2_DMMA_NT=2 (16 vectors a warp), $NT2_BACKENDS (default
#            auto-dmma-nf,auto-dmma), batched1m only
#   ncu      Nsight Compute on the after binary, auto-dmma-nf, 2^20: the dmma kernel's 64-vector launch
#            (speed of light, compute and memory workload, occupancy, launch statistics), at most 150 s;
#            NCU=0 skips it
#   sass     cuobjdump's listing of the dmma kernels ($OUT/sass-dmma.txt), instruction counts in the summary
# Logs (7 files): $OUT/<step>.tar.gz (run-prepared's per-part logs and summary), $OUT/ncu.txt, $OUT/summary.txt
# (the SUMMARY / vs host / phase lines).
#   run(command="bash scripts/gpu/call-dmma.sh", carry=[".gpu/prebuilt-dmma"], timeout_s=600)
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${OUT:-$repo/gpu-out}"
work=/tmp/call-dmma
export PATH="$PATH:/usr/local/cuda/bin$(for d in /opt/nvidia/nsight-compute/*/; do printf ':%s' "${d%/}"; done 2>/dev/null)"
mkdir -p "$out" "$work"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader | tee -a "$out/summary.txt"
# the DMMA fragment layout the kernel assumes (packages/core/gpu/dmma_layout_probe.cu), a few seconds
if nvcc -arch=sm_90 -o /tmp/dmma_layout_probe "$repo/packages/core/gpu/dmma_layout_probe.cu" > /tmp/dmma_probe_build.txt 2>&1; then
  echo "dmma layout probe: $(/tmp/dmma_layout_probe 2>&1)" | tee -a "$out/summary.txt"
else
  echo "dmma layout probe: nvcc failed: $(tail -2 /tmp/dmma_probe_build.txt)" | tee -a "$out/summary.txt"
fi
for d in before after; do echo "$d: $(head -1 "$repo/.gpu/prebuilt-dmma/$d/BUILT.txt" 2>/dev/null)" | tee -a "$out/summary.txt"; done
step() {  # name, prebuilt dir, backends[, parts (default batched256 batched1m batched2m)]
  local name=$1 pre=$2 backends=$3 parts=${4:-batched256 batched1m batched2m} t0
  t0=$(date +%s)
  mkdir -p "$work/$name"
  # shellcheck disable=SC2086
  OUT="$work/$name" FRACH2_BATCHED_BACKENDS=$backends FRACH2_PREBUILT="$pre" \
    bash "$here/run-prepared.sh" $parts > "$work/$name/stdout.txt" 2>&1
  tar -czf "$out/$name.tar.gz" -C "$work" "$name"
  echo "== $name: $(( $(date +%s) - t0 )) s" | tee -a "$out/summary.txt"
  grep -h -E 'SUMMARY|vs host|phases|FAILED|rc [1-9]' "$work/$name"/*.log 2>/dev/null | sed "s/^/$name: /" | tee -a "$out/summary.txt"
}
step before "$repo/.gpu/prebuilt-dmma/before" "${BEFORE_BACKENDS:-auto,rounds}"
step after "$repo/.gpu/prebuilt-dmma/after" "${AFTER_BACKENDS:-auto,auto-dmma-nf,auto-dmma,dmma,auto-dmma@32}"
# 16 vectors a warp at every chunk (FRACH2_DMMA_NT = 2: twice the warps a team, 122 instead of 164 registers), 2^20 only
FRACH2_DMMA_NT=2 step nt2 "$repo/.gpu/prebuilt-dmma/after" "${NT2_BACKENDS:-auto-dmma-nf,auto-dmma}" batched1m
# the dmma kernels' SASS (DMMA and load instructions counted; the whole listing in $OUT/sass-dmma.txt)
if command -v cuobjdump > /dev/null; then
  cuobjdump -sass "$repo/.gpu/prebuilt-dmma/after/frach2_h2_gpu_check" 2>/dev/null |
    awk '/Function : /{keep = ($0 ~ /8dmmaCall/)} keep' > "$out/sass-dmma.txt"
  echo "sass: $(grep -c 'Function : ' "$out/sass-dmma.txt") dmma functions; DMMA $(grep -c 'DMMA' "$out/sass-dmma.txt")," \
    "LDG $(grep -c 'LDG' "$out/sass-dmma.txt"), of them .CONSTANT $(grep -c 'LDG.*CONSTANT' "$out/sass-dmma.txt")," \
    "BAR $(grep -c 'BAR' "$out/sass-dmma.txt")" | tee -a "$out/summary.txt"
fi
if [[ ${NCU:-1} != 0 ]] && command -v ncu > /dev/null; then
  # (--reps 1, no profile: each nv runs the kernel 3 times -- first apply, warm-up, one timed -- so the
  # 10th launch is nv = 64's first)
  P="$repo/.gpu/prebuilt-dmma/after/frach2_h2_gpu_check"
  for d in /usr/local/cuda/lib64 /usr/local/cuda-*/lib64; do
    [[ -f "$d/libcublas.so.13" ]] && { export LD_LIBRARY_PATH="$d${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"; break; }
  done
  t0=$(date +%s)
  FRACH2_BATCHED_BACKENDS=auto-dmma-nf timeout 150 ncu --clock-control none --kernel-name-base demangled \
    --kernel-name regex:dmmaCall --launch-skip 9 --launch-count 1 \
    --section SpeedOfLight --section ComputeWorkloadAnalysis --section MemoryWorkloadAnalysis \
    --section Occupancy --section LaunchStats \
    "$P" --batched --n-side 1024 --reps 1 --no-host > "$out/ncu.txt" 2>&1
  echo "== ncu: rc $? $(( $(date +%s) - t0 )) s" | tee -a "$out/summary.txt"
  grep -E 'Duration|Throughput|DRAM|L1/TEX Hit|L2 Hit|Registers Per|Achieved Occupancy|Theoretical Occupancy|Pipe|Block Limit' \
    "$out/ncu.txt" | head -40 | sed 's/^/ncu: /' | tee -a "$out/summary.txt"
fi
exit 0
