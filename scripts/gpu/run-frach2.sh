#!/usr/bin/env bash
# On the GPU machine (device tool): frach2's XML problems with the H2 operator on the GPU
# (Operator/H2/Execution space = Cuda), from the tarball scripts/gpu/pack-frach2.sh made here
# (frach2 built against Debian's Trilinos + libfrach2_cuda_operator.so + the Debian libraries).
# Each run writes <name>.log and <name>.json (frach2's summary) into $OUT/runs.tar.gz (the device
# tool returns at most 8 files), the summary lines into $OUT/summary.txt; with a host twin
# (<name>-host) the script compares u(0), the L1 error and the times of the two.
#
#   bash scripts/gpu/run-frach2.sh PART...          (parts below; default: case2 case1-641)
#   bash scripts/gpu/run-frach2.sh custom -- FRACH2_ARGS...   (any frach2 command line, on the GPU)
#
#   case2       xml-params/case2-steady.xml with Operator/Type = H2 (N = 6,561), GPU and host
#   case1-641   xml-params/case1-transient.xml, H2, Nx = 641 (N = 410,881; Table 3's row), GPU and host
#   case2-inverse  Table 4's problem: case2-steady.xml, H2, Nx = 161 (N = 25,921), the approximate
#               inverse (built on the host) as preconditioner, operator and inverse applied on the GPU; and host
#   case1-1281  the same at Nx = 1,281 (N = 1,640,961), GPU only (the 2-core VM's host run:
#               benchmarks/paper/README.md)
#
#   run(command="bash scripts/gpu/run-frach2.sh case2 case1-641 case1-1281", carry=[".gpu/frach2-gpu.tar.xz"], timeout_s=600)
# (each part's limit is its own; keep a call's parts inside the tool's 600 s: the parts' times are in
#  benchmarks/gpu/README.md, and case2-inverse needs a call of its own)
set -u
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
out="${OUT:-$repo/gpu-out}"
mkdir -p "$out"
tarball="${FRACH2_GPU_TARBALL:-$repo/.gpu/frach2-gpu.tar.xz}"
summary="$out/summary.txt"
say() { echo "$*" | tee -a "$summary"; }
[[ -f "$tarball" ]] || { say "run-frach2: $tarball is missing (scripts/gpu/pack-frach2.sh, then carry it)"; exit 2; }
work="${TMPDIR:-/tmp}/frach2-gpu-run"
rm -rf "$work"; mkdir -p "$work"
tar -C "$work" -xJf "$tarball" || { say "run-frach2: cannot unpack $tarball"; exit 2; }
pk="$work/frach2-gpu"
say "== run-frach2 $(date -u +%FT%TZ): $(head -1 "$pk/PACKED.txt")"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | sed 's/^/GPU: /' | tee -a "$summary"
export LD_LIBRARY_PATH="$pk/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export FRACH2_DEVICE_LIBRARY="$pk/lib/libfrach2_cuda_operator.so"
# cuBLAS (the batched apply in the CUDA operator library) is the device image's: its toolkit's or pip wheel's
if ldd "$FRACH2_DEVICE_LIBRARY" 2>/dev/null | grep -q 'libcublas.*not found'; then
  for d in /usr/local/cuda/lib64 /usr/local/cuda-*/lib64 /usr/local/cuda*/lib /usr/local/cuda*/targets/x86_64-linux/lib \
           "$(python3 -c 'import nvidia.cublas, os; print(os.path.join(list(nvidia.cublas.__path__)[0], "lib"))' 2>/dev/null)"; do
    if [[ -n "$d" && -f "$d/libcublas.so.13" ]]; then export LD_LIBRARY_PATH="$LD_LIBRARY_PATH:$d"; break; fi
  done
fi
# Debian's Open MPI as a singleton: its own components, no orted, shared memory and self only.
export OMPI_MCA_mca_base_component_path="$pk/lib/openmpi3"
export OMPI_MCA_ess_singleton_isolated=1 OMPI_MCA_btl=self,vader OMPI_MCA_pml=ob1 OMPI_MCA_mtl=^ofi,psm,psm2
export OMPI_MCA_btl_vader_single_copy_mechanism=none OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
[[ -d "$pk/share-openmpi" ]] && export OPAL_PKGDATADIR="$pk/share-openmpi"
missing="$(ldd "$pk/bin/frach2" | grep 'not found')"
[[ -n "$missing" ]] && say "run-frach2: frach2 lacks libraries on this machine:" && say "$missing"
F="$pk/bin/frach2"
# The device tool brings back at most 8 files: the runs' logs and summaries go into runs/, packed as
# runs.tar.gz at the end (no field files: VTK / PNG / profile off).
runs="$out/runs"
mkdir -p "$runs"
cd "$runs"
NOFIELDS=(--set "Output/VTK file=" --set "Output/PNG file=" --set "Output/Profile file=")
status=0
run() {  # name limit args...
  local name="$1" limit="$2"; shift 2
  local t0; t0=$(date +%s)
  timeout "$limit" stdbuf -oL "$F" "$@" "${NOFIELDS[@]}" --summary "$runs/$name.json" > "$runs/$name.log" 2>&1
  local rc=$?
  [[ $rc -ne 0 ]] && status=1
  say "-- $name: rc $rc ($(( $(date +%s) - t0 )) s; limit $limit s)"
  grep -E 'operator on the device|Operator|u\(0\)|L1 error|time integration|operator construction|approximate inverse|iterations|step 100/|Total|ERROR|rror:' "$runs/$name.log" | head -16 | tee -a "$summary"
}
pack_runs() { tar -C "$out" -czf "$out/runs.tar.gz" runs; }  # (after every part: a killed call keeps what ran)
compare() {  # first second [label1 label2]
  local l1="${3:-GPU}" l2="${4:-host}"
  [[ -f "$runs/$1.json" && -f "$runs/$2.json" ]] || { say "   (no comparison: a run wrote no summary)"; return; }
  python3 - "$runs/$1.json" "$runs/$2.json" "$l1" "$l2" <<'PY' | tee -a "$summary"
import json, sys
g, h = (json.load(open(p)) for p in sys.argv[1:3])
l1, l2 = sys.argv[3], sys.argv[4]
for k in ("u_origin", "l1_error"):
    if k in g and k in h:
        a, b = g[k], h[k]
        print(f"   {k}: {l1} {a:.15g}  {l2} {b:.15g}  rel.diff {abs(a - b) / max(abs(b), 1e-300):.3e}")
for k in ("operator_construction", "approximate_inverse", "time_integration", "solve", "total"):
    tg, th = g.get("timings", {}).get(k), h.get("timings", {}).get(k)
    if tg is not None and th is not None:
        print(f"   {k}: {l1} {tg:.3f} s  {l2} {th:.3f} s  ({th / max(tg, 1e-9):.1f}x)")
PY
}
CUDA=(--set "Operator/H2/Execution space=Cuda")
parts=("$@")
[[ ${#parts[@]} -eq 0 ]] && parts=(case2 case1-641)
i=0
while [[ $i -lt ${#parts[@]} ]]; do
  part="${parts[$i]}"; i=$((i + 1))
  case "$part" in
    case2)
      a=("$repo/xml-params/case2-steady.xml" --set "Operator/Type=H2")
      run case2-gpu 200 "${a[@]}" "${CUDA[@]}"; run case2-host 200 "${a[@]}"; compare case2-gpu case2-host ;;
    case1-641)
      a=("$repo/xml-params/case1-transient.xml" --set "Operator/Type=H2" --set "Discretization/Nx=641")
      run case1-641-gpu 240 "${a[@]}" "${CUDA[@]}"; run case1-641-host 240 "${a[@]}"; compare case1-641-gpu case1-641-host ;;
    case2-inverse)
      a=("$repo/xml-params/case2-steady.xml" --set "Operator/Type=H2" --set "Discretization/Nx=161"
         --set "Case 2 steady/Preconditioner=Approximate inverse")
      run case2-inverse-gpu 280 "${a[@]}" "${CUDA[@]}"; run case2-inverse-host 280 "${a[@]}"
      compare case2-inverse-gpu case2-inverse-host ;;
    case1-1281)
      run case1-1281-gpu 400 "$repo/xml-params/case1-transient.xml" --set "Operator/Type=H2" --set "Discretization/Nx=1281" "${CUDA[@]}" ;;
    custom)
      [[ "${parts[$i]:-}" == "--" ]] && i=$((i + 1))
      run custom 580 "${parts[@]:$i}"; i=${#parts[@]} ;;
    *) say "run-frach2: unknown part '$part' (expected case2, case1-641, case1-641-pin, case2-inverse, case1-1281 or custom -- ARGS)"; status=2 ;;
  esac
  pack_runs
done
pack_runs && rm -rf "$runs"
exit $status
