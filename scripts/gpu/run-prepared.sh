#!/usr/bin/env bash
# On the GPU machine (device tool): the prepared GPU work (benchmarks/gpu/README.md), from the binary compiled
# here with CI's nvcc (sm_90) and carried as .gpu/prebuilt/frach2_h2_gpu_check.  Each part runs
# under its own timeout and writes $OUT/<part>.log; a summary line per part goes to stdout and
# $OUT/summary.txt.  Parts (in the order given; default: all, which needs two calls' time):
#
#   badinput   --bad-input: an H2 matrix larger than the card refused before allocation (4096^2
#              points at m = 16), a failed kernel launch reported by checkDeviceErrors and by the
#              next apply                                                          (~30 s)
#   inverse    --inverse: Case 2 steady at N = 25,921 (Table 4, alpha 1.5) with the approximate
#              inverse built on the device and PCG in device Views, u(0) against the host's
#              (benchmarks/inverse.md: -0.2007066474)                              (~2-4 min)
#   sweep256   the check at N = 65,536 against the host, team vector lengths 1 ... 32   (~1 min)
#   sweep1024  N = 1,048,576 against the host (1 / 16 vectors), lanes 1, 4, 8, 16, 32   (~4 min)
#   sweep1448  N = 2,096,704, device only, lanes 1, 4, 8, 16, 32                      (~3 min)
#   apply1m    N = 1,048,576 device only: compression, compressed apply 1 / 16 vectors, 20 reps (~1 min)
#   apply1m-profile, apply2m-profile   the same (2m: N = 2,096,704) with --profile: ms per phase
#              of the apply, fenced, in a pass of its own (needs a binary with --profile)   (~1-2 min)
#   leaflanes1m, leaflanes2m   apply1m-profile plus the leaf kernel's own lanes 4, 8, 16, 32 (--leaf-lanes)
#   lean1m     --lean: buildCompressedH2Matrix (frach2's build, never the uncompressed matrix) at
#              N = 1,048,576 on the device (twice) and the host, stages, error, apply   (~2 min)
#   lean2m     the same at N = 2,096,704, device only                              (~1-2 min)
#   lean1m-hostla, lean1m-p0   lean1m device only, with the weights' and the projection's products
#              on the host threads (--host-la) / without the refinement pass (--passes 0)   (~30 s)
#   batched256, batched1m, batched2m   --batched: the batched-GEMM apply (cuBLAS grouped batched
#              dgemm) against the Kokkos apply at N = 65,536 / 1,048,576 / 2,096,704, nv = 1, 4, 16,
#              64, equality, times, GFLOP/s, per-phase profile (needs a binary of 1e3fb95 or later and
#              the device image's libcublas.so.13, found below)                (~1 / 2 / 3 min)
#
# The binary: $FRACH2_PREBUILT/frach2_h2_gpu_check, or one compiled for the host ISA
# (FRACH2_GPU_HOST_MARCH) in $FRACH2_PREBUILT/x86-64-v4 or x86-64-v3 when this CPU runs it
# (FRACH2_ISA=portable: the first always).
#   belos25k   Belos PseudoBlockCG on device Views (frach2_belos_gpu_check): Case 2
#              steady at N = 25,921 with the approximate inverse, u(0) against the host's (~2-4 min)
#   belos1m    the same Belos CG at N = 1,048,576 (operator at 1e-6, m 10), 50 iterations,
#              unpreconditioned: the time per iteration                           (~2 min)
#
#   run(command="bash scripts/gpu/run-prepared.sh badinput inverse sweep256", carry=[".gpu/prebuilt"], timeout_s=560)
#   run(command="bash scripts/gpu/run-prepared.sh sweep1024 sweep1448", carry=[".gpu/prebuilt"], timeout_s=560)
#
# Rebuild the binaries here first:
#   JOBS=2 scripts/gpu/build-belos.sh                       (once: .gpu/teuchos-belos, ~3 min)
#   JOBS=2 FRACH2_TARGETS="frach2_h2_gpu_check frach2_belos_gpu_check" \
#     FRACH2_CMAKE_ARGS="-DFRACH2_BELOS_DIR=$PWD/.gpu/teuchos-belos" scripts/gpu/build-cuda.sh
# and copy build-cuda/frach2/packages/core/gpu/frach2_{h2,belos}_gpu_check to .gpu/prebuilt/ (with
# BUILT.txt: what was built, from which commit).
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${OUT:-$repo/gpu-out}"
mkdir -p "$out"
# FRACH2_PREBUILT: another folder of the two binaries (e.g. an older build, for before / after)
pre="${FRACH2_PREBUILT:-$repo/.gpu/prebuilt}"
# A binary compiled for the host ISA (FRACH2_GPU_HOST_MARCH: the compression's host Eigen code
# vectorised for AVX2 / AVX-512) in $pre/x86-64-v4 or $pre/x86-64-v3, if this CPU runs it.
isa=portable
for v in x86-64-v4 x86-64-v3; do
  [[ ${FRACH2_ISA:-} == portable ]] && break
  [[ -x "$pre/$v/frach2_h2_gpu_check" ]] || continue
  if [[ $v == x86-64-v4 ]] && ! grep -qw avx512f /proc/cpuinfo; then continue; fi
  if ! { grep -qw avx2 /proc/cpuinfo && grep -qw fma /proc/cpuinfo; }; then continue; fi
  isa=$v
  break
done
P="$pre/frach2_h2_gpu_check"
[[ $isa != portable ]] && P="$pre/$isa/frach2_h2_gpu_check"
if [[ ! -x "$P" ]]; then
  echo "run-prepared: $P is missing: build it here (see the header) and carry .gpu/prebuilt" >&2
  exit 2
fi
summary="$out/summary.txt"
# cuBLAS (the batched apply) is linked dynamically: the toolkit's or the pip wheel's libcublas.so.13
if ldd "$P" 2>/dev/null | grep -q 'not found'; then
  for d in /usr/local/cuda/lib64 /usr/local/cuda-*/lib64 /usr/local/cuda*/lib /usr/local/cuda*/targets/x86_64-linux/lib \
           "$(python3 -c 'import nvidia.cublas, os; print(os.path.join(list(nvidia.cublas.__path__)[0], "lib"))' 2>/dev/null)"; do
    if [[ -n "$d" && -f "$d/libcublas.so.13" ]]; then export LD_LIBRARY_PATH="$d${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"; break; fi
  done
fi
say() { echo "$*" | tee -a "$summary"; }
say "== run-prepared $(date -u +%FT%TZ): $(cat "$(dirname "$P")/BUILT.txt" 2>/dev/null | head -1) [host ISA: $isa]"
ldd "$P" 2>/dev/null | grep -E 'cublas|not found' | sed 's/^/ldd: /' | tee -a "$summary"
say "CPU: $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'); nproc $(nproc); cgroup cpu.max $(cat /sys/fs/cgroup/cpu.max 2>/dev/null || echo n/a)"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader 2>&1 | sed 's/^/GPU: /' | tee -a "$summary"
parts=("$@")
[[ ${#parts[@]} -eq 0 ]] && parts=(badinput inverse sweep256 sweep1024 sweep1448)
status=0
for part in "${parts[@]}"; do
  case "$part" in
    badinput) limit=90; args=(--bad-input --n-side 4096 --m 16) ;;
    inverse) limit=330; args=(--inverse --n-side 161 --m 14 --alpha 1.5 --expect-u0 -0.2007066474) ;;
    sweep256) limit=100; args=(--n-side 256 --host-reps 1 --reps 10 --lanes 1,2,4,8,16,32) ;;
    sweep1024) limit=240; args=(--n-side 1024 --host-reps 1 --reps 10 --max-interp-vectors 1 --max-vectors 16 --lanes 1,4,8,16,32) ;;
    sweep1448) limit=200; args=(--n-side 1448 --no-host --reps 10 --max-interp-vectors 1 --max-vectors 16 --lanes 1,4,8,16,32) ;;
    apply1m) limit=150; args=(--n-side 1024 --no-host --reps 20 --max-interp-vectors 0 --max-vectors 16) ;;
    apply1m-profile) limit=150; args=(--n-side 1024 --no-host --reps 20 --max-interp-vectors 0 --max-vectors 16 --profile) ;;
    apply2m-profile) limit=200; args=(--n-side 1448 --no-host --reps 20 --max-interp-vectors 0 --max-vectors 16 --profile) ;;
    leaflanes1m) limit=150; args=(--n-side 1024 --no-host --reps 20 --max-interp-vectors 0 --max-vectors 16 --leaf-lanes 4,8,16,32 --profile) ;;
    leaflanes2m) limit=200; args=(--n-side 1448 --no-host --reps 20 --max-interp-vectors 0 --max-vectors 16 --leaf-lanes 4,8,16,32 --profile) ;;
    lean1m) limit=200; args=(--lean --n-side 1024 --reps 10 --host-reps 1) ;;
    lean2m) limit=200; args=(--lean --n-side 1448 --no-host --reps 10) ;;
    lean1m-hostla) limit=150; args=(--lean --n-side 1024 --no-host --reps 10 --host-la) ;;
    lean1m-p0) limit=150; args=(--lean --n-side 1024 --no-host --reps 10 --passes 0) ;;
    batched256) limit=90; args=(--batched --n-side 256 --reps 20 --profile) ;;
    batched1m) limit=180; args=(--batched --n-side 1024 --reps 20 --profile) ;;
    batched2m) limit=200; args=(--batched --n-side 1448 --reps 10) ;;
    belos25k) limit=330; args=(--n-side 161 --m 14 --eps 1e-10 --inverse --expect-u0 -0.2007066474) ;;
    belos1m) limit=240; args=(--n-side 1024 --m 10 --eps 1e-6 --iterations 50) ;;
    *) say "run-prepared: unknown part '$part' (expected badinput, inverse, sweep256, sweep1024, sweep1448, apply1m, apply1m-profile, apply2m-profile, leaflanes1m, leaflanes2m, lean1m, lean2m, lean1m-hostla, lean1m-p0, batched256, batched1m, batched2m, belos25k or belos1m)"; status=2; continue ;;
  esac
  prog="$P"
  if [[ $part == belos* ]]; then
    prog="$pre/frach2_belos_gpu_check"
    # (its static reference BLAS / LAPACK need libgfortran; build-belos.sh copies it beside)
    export LD_LIBRARY_PATH="$pre/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    if [[ ! -x "$prog" ]]; then say "-- $part: $prog is missing (scripts/gpu/build-belos.sh, then build-cuda.sh)"; status=1; continue; fi
  fi
  t0=$(date +%s)
  timeout "$limit" stdbuf -oL "$prog" "${args[@]}" > "$out/$part.log" 2>&1
  rc=$?
  [[ $rc -ne 0 ]] && status=1
  say "-- $part: rc $rc ($(( $(date +%s) - t0 )) s; limit $limit s)"
  grep -E 'SUMMARY|\[batched\]|h2_gpu_check|phases|stages|compressed apply nv|leaf lanes|lean build|bench_belos_kokkos|\[belos\]|\[bad input\].*(OK|FAIL)|\[inverse\]|lanes|floor' "$out/$part.log" | tail -25 | tee -a "$summary"
done
exit $status
