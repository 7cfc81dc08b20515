// h2_gpu_check: the H^2 engine on the GPU against the same engine on the host
// (issue 3 item 7, ARCHITECTURE.md §7).
//
// Builds the H^2 matrix (tensor Chebyshev interpolation) of the fractional DD kernel on a
// 2D uniform grid twice in one binary -- on the device execution space (Kokkos::Cuda in
// the CUDA build) and on Kokkos::Serial -- compresses both to --compress-eps (the
// compression's small dense algebra runs on the host, ARCHITECTURE.md §7), applies the
// interpolation and the compressed matrices to the same random X (1, 16 and 64 vectors)
// and prints the relative difference ||Y_gpu - Y_host||_F / ||Y_host||_F, the
// construction, compression and apply times, the device's measured read bandwidth and the
// compressed apply's bandwidth floor (stored bytes / bandwidth).  --no-host skips the host
// side (timings only, for sizes whose host build is too slow).  Exit code 1 if a difference exceeds the tolerance
// (default 1e-12), if the host result is zero / not finite, or if the host H2 result
// misses the direct kernel sum on sampled rows by more than --accuracy-tol (default 1e-5;
// a guard against both sides being wrong the same way, not the engine's accuracy test;
// <= 0 reports it only).
//
//   frach2_h2_gpu_check [--n-side 256] [--alpha 1.5] [--m 10] [--eta 0.8] [--leaf 64]
//                       [--reps 20] [--host-reps 3] [--tol 1e-12] [--accuracy-tol 1e-5]
//                       [--seed 1] [--compress-eps 1e-5 (0: none)] [--no-host]
//                       [--lanes 1,4,8,16,32] [--max-vectors 64] [--max-interp-vectors 64]
//                       [--bad-input] [--inverse [--expect-u0 V]]
//                       [--batched-qr [--qr-shape 200x40] [--qr-count 8192]] [Kokkos options]
//
// --batched-qr: instead of the check, frach2::batchedHouseholderQR + batchedFormThinQ (the
// compression's per-node QRs as one device kernel, issue 12 item 2) on --qr-count random
// matrices of --qr-shape, on the device and on the host from the same values: the median
// time of --reps (device) / --host-reps (host) runs, GFLOP/s, and the factors and Q of both
// (must agree to 1e-12 relative).
//
// --inverse: instead of the check, Case 2 steady with the approximate inverse on the device
// (issue 12 items 4-5), the paper's Table 4 at --n-side 161 (N = 25,921): particles on the grid
// of [-4, 4]^2 (frach2's Case 2 domain), s = 2h, A = h^2 K compressed to 1e-10 (give --m 14, the
// steady solve's m) and its copy at 1e-6 for the products (frach2's "Operator tolerance"), the
// hyperpower inverse of -A + 1e-4 I with the library's defaults (HyperpowerParams: frach2's Case 2
// steady/Approximate inverse), then preconditioned CG on -A u = -q (q the Gaussian source, from 0,
// to 1e-10 relative residual, as Belos there) with every vector in device Views.  Prints the
// phases' times, CG's iterations and time per iteration and u(0); --expect-u0 V fails the run if
// |u(0) - V| > 1e-6 |V| (V: frach2's host solve, benchmarks/inverse.md).
//
// --bad-input: instead of the check, the device's refusals (issue 12 item 7): the H2 matrix of
// the --n-side grid at --m (e.g. 4096 and 16: ~TB) must be refused before any allocation with
// the bytes it needs and the card's free and total memory, the free memory unchanged; a
// kernel launched with an invalid configuration must be reported by checkDeviceErrors and by
// the next H2Matrix::apply (naming it), and the apply after that must be right again.
//
// --max-vectors / --max-interp-vectors: skip the widths above (compressed / interpolation
// matrix), for sizes whose one-core host applies would not fit a device call.
//
// --lanes: after the default run, the device's compressed apply (1 and 16 vectors) again with
// each of these team vector lengths (H2Matrix::setTeamVectorLength): its median time and its
// difference from the default's product (must be <= --tol, else the check fails).
//
// --leaf-lanes: after that, the leaf kernel's own lanes (H2Matrix::setLeafTeamVectorLength: z_t =
// U_t y^_t + the dense near field) swept with the others at the default, same checks; with
// --profile also the phases of the one-vector apply.
//
// --profile: after each compressed apply's timing, a second pass with a fence and a clock after
// each phase (leaf upsweep, transfer upsweep, coupling, downsweep, leaves + dense; FracH2's
// detail::applyProfile): milliseconds per apply and phase.  The fences cost a little; the
// medians above are without them.
//
// Defaults: N = 256^2 = 65,536 points on [-1, 1]^2, h = 2/(n_side-1), smoothing length
// s = 2h (ARCHITECTURE.md §4).  Times are wall-clock seconds with Kokkos::fence() around each
// region; apply times are medians over --reps (device) / --host-reps (host) applies after
// one warm-up apply.
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iostream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "FracH2_BatchedQR.hpp"
#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"

namespace {

using HostDevice = Kokkos::Device<Kokkos::Serial, Kokkos::HostSpace>;
#ifdef KOKKOS_ENABLE_CUDA
using GpuDevice = Kokkos::Device<Kokkos::Cuda, Kokkos::CudaSpace>;
#else
// Host-only Kokkos (a CPU-side test of this program): the "device" is the default space.
using GpuDevice = Kokkos::Device<Kokkos::DefaultExecutionSpace,
                                 Kokkos::DefaultExecutionSpace::memory_space>;
#endif

struct Options {
  int n_side = 256;
  double alpha = 1.5;
  int m = 10;
  double eta = 0.8;
  std::int64_t leaf = 64;
  int reps = 20;
  int host_reps = 3;
  double tol = 1e-12;
  double accuracy_tol = 1e-5;  // H2 (host) vs direct sum guard; <= 0: report only
  unsigned seed = 1;
  double compress_eps = 1e-5;  // 0: no compression
  bool host = true;            // --no-host: device timings only
  bool bad_input = false;      // --bad-input: only the device's error checks (below)
  bool inverse = false;        // --inverse: Case 2 steady with the approximate inverse (below)
  bool batched_qr = false;     // --batched-qr: the batched Householder QR, device vs host (below)
  int qr_m = 200, qr_n = 40, qr_count = 8192;  // --qr-shape MxN, --qr-count
  double expect_u0 = std::numeric_limits<double>::quiet_NaN();
  std::vector<int> lanes;      // --lanes: team vector lengths to sweep (device, compressed)
  std::vector<int> leaf_lanes; // --leaf-lanes: the leaf kernel's own lanes to sweep (device, compressed)
  int max_nv = 64, max_interp_nv = 64;
  bool profile = false;        // --profile: the compressed apply's phases, fenced (a pass of its own)
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    auto is = [&](const char* name) { return std::strcmp(argv[i], name) == 0 && i + 1 < argc; };
    if (is("--n-side")) o.n_side = std::atoi(argv[++i]);
    else if (is("--alpha")) o.alpha = std::atof(argv[++i]);
    else if (is("--m")) o.m = std::atoi(argv[++i]);
    else if (is("--eta")) o.eta = std::atof(argv[++i]);
    else if (is("--leaf")) o.leaf = std::atoll(argv[++i]);
    else if (is("--reps")) o.reps = std::atoi(argv[++i]);
    else if (is("--host-reps")) o.host_reps = std::atoi(argv[++i]);
    else if (is("--tol")) o.tol = std::atof(argv[++i]);
    else if (is("--accuracy-tol")) o.accuracy_tol = std::atof(argv[++i]);
    else if (is("--seed")) o.seed = static_cast<unsigned>(std::atol(argv[++i]));
    else if (is("--compress-eps")) o.compress_eps = std::atof(argv[++i]);
    else if (std::strcmp(argv[i], "--no-host") == 0) o.host = false;
    else if (std::strcmp(argv[i], "--bad-input") == 0) o.bad_input = true;
    else if (std::strcmp(argv[i], "--inverse") == 0) o.inverse = true;
    else if (std::strcmp(argv[i], "--batched-qr") == 0) o.batched_qr = true;
    else if (std::strcmp(argv[i], "--profile") == 0) o.profile = true;
    else if (is("--qr-count")) o.qr_count = std::atoi(argv[++i]);
    else if (is("--qr-shape")) {
      if (std::sscanf(argv[++i], "%dx%d", &o.qr_m, &o.qr_n) != 2 || o.qr_m < 0 || o.qr_n < 0) {
        std::fprintf(stderr, "h2_gpu_check: --qr-shape %s: expected MxN, e.g. 200x40\n", argv[i]);
        std::exit(2);
      }
    }
    else if (is("--expect-u0")) o.expect_u0 = std::atof(argv[++i]);
    else if (is("--max-vectors")) o.max_nv = std::atoi(argv[++i]);
    else if (is("--max-interp-vectors")) o.max_interp_nv = std::atoi(argv[++i]);
    else if (is("--lanes")) {
      for (char* tok = std::strtok(argv[++i], ","); tok != nullptr; tok = std::strtok(nullptr, ","))
        o.lanes.push_back(std::atoi(tok));
    }
    else if (is("--leaf-lanes")) {
      for (char* tok = std::strtok(argv[++i], ","); tok != nullptr; tok = std::strtok(nullptr, ","))
        o.leaf_lanes.push_back(std::atoi(tok));
    }
    // anything else is left to Kokkos (it ignores what it does not know)
  }
  return o;
}

double now() {
  static Kokkos::Timer t;
  return t.seconds();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0.0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

using HostMV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

constexpr int kWidths = 3;  // X with 1, 16 and 64 vectors

template <class Device>
struct Run {
  double kernel_s = 0, build_s = 0, compress_s = 0;
  double apply_s[kWidths] = {0, 0, 0};   // interpolation matrix
  double capply_s[kWidths] = {0, 0, 0};  // compressed matrix
  HostMV y[kWidths], cy[kWidths];
  frach2::H2MemoryStats mem, cmem;
  int failures = 0;  // the lanes sweep
};

// ||a - b||_F / ||b||_F, NaN-propagating (any NaN gives NaN).
double relDiff(const HostMV& a, const HostMV& b) {
  double num = 0, den = 0;
  for (size_t j = 0; j < b.extent(1); ++j)
    for (size_t i = 0; i < b.extent(0); ++i) {
      const double d = a(i, j) - b(i, j);
      num += d * d;
      den += b(i, j) * b(i, j);
    }
  return std::sqrt(num) / std::sqrt(den);
}

// Median seconds of reps applies Y = A X (after one warm-up) and Y copied to the host.
template <class Device, class MV>
double timeApply(const frach2::H2Matrix<Device>& A, const MV& X, const MV& Y, int reps, HostMV& yh) {
  Kokkos::deep_copy(Y, std::numeric_limits<double>::quiet_NaN());  // beta = 0 overwrites
  A.apply(X, Y, 1.0, 0.0);  // warm-up (allocates the work arrays, loads the kernels)
  Kokkos::fence();
  std::vector<double> ts;
  for (int rep = 0; rep < std::max(1, reps); ++rep) {
    Kokkos::deep_copy(Y, std::numeric_limits<double>::quiet_NaN());
    Kokkos::fence();
    const double a0 = now();
    A.apply(X, Y, 1.0, 0.0);
    Kokkos::fence();
    ts.push_back(now() - a0);
  }
  // A copy of its own, always: create_mirror_view_and_copy hands back Y itself when Y is in
  // HostSpace, and the next apply into Y (the compressed matrix's) would overwrite this result
  // (on the host only: the 2026-12-19 run compared the GPU's interpolation product with the
  // host's compressed one).
  yh = HostMV("frach2::h2_gpu_check::y", Y.extent(0), Y.extent(1));
  Kokkos::deep_copy(yh, Y);
  return median(ts);
}

// Read bandwidth of Device's memory: a sum over a 1 GiB array (median of 10 after a warm-up).
template <class Device>
double readBandwidth() {
  using exec = typename Device::execution_space;
  const std::int64_t n = (std::int64_t(1) << 30) / 8;
  Kokkos::View<double*, typename Device::memory_space> a("bw", n);
  Kokkos::deep_copy(a, 1.0);
  std::vector<double> ts;
  for (int rep = 0; rep < 11; ++rep) {
    double sum = 0;
    Kokkos::fence();
    const double t0 = now();
    Kokkos::parallel_reduce(
        "frach2::bandwidth", Kokkos::RangePolicy<exec>(0, n),
        KOKKOS_LAMBDA(const std::int64_t i, double& acc) { acc += a(i); }, sum);
    Kokkos::fence();
    if (rep > 0) ts.push_back(now() - t0);
    if (sum != double(n)) std::printf("bandwidth probe: wrong sum %.17g\n", sum);
  }
  return 8.0 * n / median(ts);
}

// Build + apply on Device; Y copied back to the host.
template <class Device>
Run<Device> runOn(const char* name, const std::vector<double>& coords, std::int64_t n,
                  double s, const Options& o, const HostMV xs[2], int reps, int builds, bool sweep_lanes) {
  using mem_space = typename Device::memory_space;
  using MV = Kokkos::View<double**, Kokkos::LayoutLeft, mem_space>;
  Run<Device> r;
  Kokkos::fence();
  double t0 = now();
  frach2::DDKernel<mem_space> kernel(2, o.alpha, s);
  Kokkos::fence();
  r.kernel_s = now() - t0;

  frach2::H2Params params;
  params.leaf_size = o.leaf;
  params.eta = o.eta;
  params.cheb_points = o.m;
  frach2::H2Matrix<Device> A;
  for (int b = 0; b < std::max(1, builds); ++b) {
    A = frach2::H2Matrix<Device>();  // free the previous one first
    Kokkos::fence();
    t0 = now();
    A = frach2::buildH2Matrix<Device>(coords.data(), n, 2, kernel, params);
    Kokkos::fence();
    r.build_s = now() - t0;  // the last one is reported in the summary
    r.mem = A.memoryStats();
    std::printf("[%s] kernel table %.4f s, H2 construction #%d (tree + block tree + fill) %.3f s, "
                "%.1f MiB (dense %.1f, low rank %.1f)\n",
                name, r.kernel_s, b + 1, r.build_s, r.mem.totalBytes() / 1048576.0,
                r.mem.dense_bytes / 1048576.0, r.mem.lowRankBytes() / 1048576.0);
  }

  frach2::H2Matrix<Device> C;
  if (o.compress_eps > 0) {
    Kokkos::fence();
    t0 = now();
    frach2::CompressionStats cs;
    C = frach2::compress(A, o.compress_eps, &cs);
    Kokkos::fence();
    r.compress_s = now() - t0;
    r.cmem = C.memoryStats();
    // (where the compression's time goes: its stages, for issue 12 item 2)
    std::printf("[%s] compression stages (s): orthogonalise %.3f, weights %.3f (blocks %.3f, linear algebra %.3f), "
                "truncate %.3f, project %.3f (blocks %.3f, linear algebra %.3f); the rest %.3f (copies, setup)\n",
                name, cs.t_ortho, cs.t_weights_kernel + cs.t_weights_la, cs.t_weights_kernel, cs.t_weights_la,
                cs.t_truncate, cs.t_project_kernel + cs.t_project_la, cs.t_project_kernel, cs.t_project_la,
                r.compress_s - (cs.t_ortho + cs.t_weights_kernel + cs.t_weights_la + cs.t_truncate +
                                cs.t_project_kernel + cs.t_project_la));
    int max_rank = 0;
    for (int v : C.structure().max_rank_per_level) max_rank = std::max(max_rank, v);
    std::printf("[%s] compression to %.0e: %.3f s, %.1f MiB (dense %.1f, low rank %.1f), max rank %d\n", name,
                o.compress_eps, r.compress_s, r.cmem.totalBytes() / 1048576.0, r.cmem.dense_bytes / 1048576.0,
                r.cmem.lowRankBytes() / 1048576.0,
                max_rank);
  }
  for (int k = 0; k < kWidths; ++k) {
    const int nv = static_cast<int>(xs[k].extent(1));
    auto X = Kokkos::create_mirror_view_and_copy(mem_space(), xs[k]);
    MV Y("Y", n, nv);
    if (nv <= o.max_interp_nv) {
      r.apply_s[k] = timeApply(A, X, Y, reps, r.y[k]);
      std::printf("[%s] apply nv = %2d: median %.6f s over %d\n", name, nv, r.apply_s[k], std::max(1, reps));
    }
    if (o.compress_eps > 0 && nv <= o.max_nv) {
      r.capply_s[k] = timeApply(C, X, Y, reps, r.cy[k]);
      const double gflops = 2.0 * (r.cmem.totalBytes() / 8.0) * nv / r.capply_s[k] / 1e9;
      std::printf("[%s] compressed apply nv = %2d: median %.6f s (%.1f GFLOP/s on the stored entries)\n", name,
                  nv, r.capply_s[k], gflops);
      if (o.profile) {  // the phases, fenced, in a pass of their own (the times above have no fences)
        auto& pr = frach2::detail::applyProfile();
        HostMV unused;
        frach2::detail::applyProfileEnabled() = true;
        (void)timeApply(C, X, Y, 0, unused);  // (warm-up pass with the profile off below)
        pr = frach2::detail::ApplyProfile();
        (void)timeApply(C, X, Y, reps, unused);
        frach2::detail::applyProfileEnabled() = false;
        std::printf("[%s] compressed apply nv = %2d phases (fenced, ms per apply over %ld):", name, nv, pr.applies);
        for (int p = 0; p < static_cast<int>(frach2::detail::ApplyPhase::Count); ++p)
          std::printf(" %s %.4f;", frach2::detail::ApplyProfile::name(p), 1e3 * pr.seconds[p] / std::max(1L, pr.applies));
        std::printf("\n");
      }
    }
  }
  // The team vector length sweep (device only: the host ignores it).
  if (o.compress_eps > 0 && sweep_lanes) {
    const int dflt = C.teamVectorLength();
    for (int lanes : o.lanes) {
      C.setTeamVectorLength(lanes);
      for (int k = 0; k < 2; ++k) {
        if (r.cy[k].extent(1) == 0) continue;  // (--max-vectors)
        const int nv = static_cast<int>(xs[k].extent(1));
        auto X = Kokkos::create_mirror_view_and_copy(mem_space(), xs[k]);
        MV Y("Y", n, nv);
        HostMV yl;
        const double t = timeApply(C, X, Y, reps, yl);
        const double rd = relDiff(yl, r.cy[k]);
        const bool ok = rd <= o.tol;  // false for NaN
        if (!ok) ++r.failures;
        std::printf("[%s] lanes %2d: compressed apply nv = %2d: median %.6f s (%.1f GFLOP/s), vs lanes %d: %.3e %s\n",
                    name, lanes, nv, t, 2.0 * (r.cmem.totalBytes() / 8.0) * nv / t / 1e9, dflt, rd,
                    ok ? "OK" : "FAIL");
      }
    }
    C.setTeamVectorLength(dflt);
  }
  // The leaf kernel's own lanes (setLeafTeamVectorLength), the others at the default.
  if (o.compress_eps > 0 && sweep_lanes && !o.leaf_lanes.empty()) {
    for (int lanes : o.leaf_lanes) {
      C.setLeafTeamVectorLength(lanes);
      for (int k = 0; k < 2; ++k) {
        if (r.cy[k].extent(1) == 0) continue;  // (--max-vectors)
        const int nv = static_cast<int>(xs[k].extent(1));
        auto X = Kokkos::create_mirror_view_and_copy(mem_space(), xs[k]);
        MV Y("Y", n, nv);
        HostMV yl;
        const double t = timeApply(C, X, Y, reps, yl);
        const double rd = relDiff(yl, r.cy[k]);
        const bool ok = rd <= o.tol;  // false for NaN
        if (!ok) ++r.failures;
        std::printf("[%s] leaf lanes %2d (others %d): compressed apply nv = %2d: median %.6f s (%.1f GFLOP/s), vs "
                    "default: %.3e %s\n",
                    name, lanes, C.teamVectorLength(), nv, t, 2.0 * (r.cmem.totalBytes() / 8.0) * nv / t / 1e9, rd,
                    ok ? "OK" : "FAIL");
        if (o.profile && k == 0) {
          auto& pr = frach2::detail::applyProfile();
          HostMV unused;
          frach2::detail::applyProfileEnabled() = true;
          pr = frach2::detail::ApplyProfile();
          (void)timeApply(C, X, Y, reps, unused);
          frach2::detail::applyProfileEnabled() = false;
          std::printf("[%s] leaf lanes %2d: nv = %2d phases (fenced, ms per apply):", name, lanes, nv);
          for (int p = 0; p < static_cast<int>(frach2::detail::ApplyPhase::Count); ++p)
            std::printf(" %s %.4f;", frach2::detail::ApplyProfile::name(p), 1e3 * pr.seconds[p] / std::max(1L, pr.applies));
          std::printf("\n");
        }
      }
    }
    C.setLeafTeamVectorLength(0);
  }
  return r;
}

#ifdef KOKKOS_ENABLE_CUDA
__global__ void noopKernel() {}
#endif

// --bad-input (see the header).  Returns the number of failed expectations.
int badInputChecks(const Options& o) {
  int failures = 0;
  auto expect = [&](const char* what, const std::function<void()>& f, std::initializer_list<const char*> words) {
    std::string msg;
    try {
      f();
    } catch (const std::exception& e) {
      msg = e.what();
    }
    bool ok = !msg.empty();
    for (const char* w : words) ok = ok && msg.find(w) != std::string::npos;
    std::printf("[bad input] %s: %s\n  message: %s\n", what, ok ? "OK" : "FAIL",
                msg.empty() ? "(nothing thrown)" : msg.c_str());
    if (!ok) ++failures;
  };
#ifdef KOKKOS_ENABLE_CUDA
  const frach2::DeviceMemory before = frach2::deviceMemory();
  std::printf("[bad input] card: %s free of %s\n", frach2::formatBytes(double(before.free)).c_str(),
              frach2::formatBytes(double(before.total)).c_str());
  {
    const frach2::ParticleSet big =
        frach2::makeUniformGrid(2, {-1.0, -1.0, 0.0}, {1.0, 1.0, 0.0}, {o.n_side, o.n_side, 1});
    frach2::DDKernel<Kokkos::CudaSpace> kernel(2, o.alpha, 2.0 * big.spacing);
    frach2::H2Params params;
    params.leaf_size = o.leaf;
    params.eta = o.eta;
    params.cheb_points = o.m;
    const double t0 = now();
    expect("an H2 matrix larger than the card",
           [&] { (void)frach2::buildH2Matrix<GpuDevice>(big.coords.data(), big.size(), 2, kernel, params); },
           {"Chebyshev points per dimension", "of GPU memory", "of the card's", "(cudaMemGetInfo)"});
    const frach2::DeviceMemory after = frach2::deviceMemory();
    const double grew = double(before.free - after.free);
    std::printf("[bad input] refused after %.2f s; free device memory changed by %s: %s\n", now() - t0,
                frach2::formatBytes(std::abs(grew)).c_str(), grew < 64.0 * 1048576.0 ? "OK" : "FAIL");
    if (!(grew < 64.0 * 1048576.0)) ++failures;
  }
  {
    const frach2::ParticleSet grid = frach2::makeUniformGrid(2, {-1.0, -1.0, 0.0}, {1.0, 1.0, 0.0}, {64, 64, 1});
    frach2::DDKernel<Kokkos::CudaSpace> kernel(2, o.alpha, 2.0 * grid.spacing);
    frach2::H2Params params;
    params.cheb_points = 6;
    auto A = frach2::buildH2Matrix<GpuDevice>(grid.coords.data(), grid.size(), 2, kernel, params);
    using MV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::CudaSpace>;
    MV X("X", grid.size(), 1), Y("Y", grid.size(), 1), Y2("Y2", grid.size(), 1);
    Kokkos::deep_copy(X, 1.0);
    A.apply(X, Y);
    Kokkos::fence();
    noopKernel<<<1, 4096>>>();  // 4096 threads per block: more than any card allows
    expect("a launch of 4096 threads per block, checkDeviceErrors", [&] { frach2::checkDeviceErrors("the self-test"); },
           {"the self-test", "a GPU kernel failed", "cudaError"});  // (CUDA 13: cudaErrorInvalidValue)
    noopKernel<<<1, 4096>>>();
    expect("the same, then H2Matrix::apply", [&] { A.apply(X, Y2); }, {"frach2::H2Matrix::apply", "a GPU kernel failed", "cudaError"});
    A.apply(X, Y2);  // the error was reported (and cleared): the next apply is right again
    Kokkos::fence();
    auto yh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Y);
    auto y2h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Y2);
    double diff = 0, norm = 0;
    for (std::int64_t i = 0; i < grid.size(); ++i) {
      diff = std::max(diff, std::abs(yh(i, 0) - y2h(i, 0)));
      norm = std::max(norm, std::abs(yh(i, 0)));
    }
    const bool ok = norm > 0 && diff <= 1e-14 * norm;
    std::printf("[bad input] the apply after the reported error: max |Y2 - Y| = %.3g (|Y| %.3g): %s\n", diff, norm,
                ok ? "OK" : "FAIL");
    if (!ok) ++failures;
  }
#else
  (void)o;
  (void)expect;
  std::printf("[bad input] a host-only build: no device to refuse or fail (the host's refusals are tested by ctest)\n");
#endif
  std::printf("h2_gpu_check --bad-input: %s (%d failed)\n", failures == 0 ? "OK" : "FAILED", failures);
  return failures;
}

// CG's vector operations on the first column of device Views (named functions: CUDA's
// extended lambdas may not be defined inside another lambda).
template <class Exec, class V>
double dotOf(const V& a, const V& c) {
  double acc = 0;
  Kokkos::parallel_reduce(
      "frach2::gpu_check::dot", Kokkos::RangePolicy<Exec>(0, a.extent(0)),
      KOKKOS_LAMBDA(const std::int64_t i, double& sum) { sum += a(i, 0) * c(i, 0); }, acc);
  return acc;
}
template <class Exec, class V>
void axpbyOf(const V& y, double beta, double a, const V& x) {  // y = beta y + a x
  Kokkos::parallel_for(
      "frach2::gpu_check::axpby", Kokkos::RangePolicy<Exec>(0, y.extent(0)),
      KOKKOS_LAMBDA(const std::int64_t i) { y(i, 0) = beta * y(i, 0) + a * x(i, 0); });
}

// --batched-qr (see the header).  Returns the number of failed expectations.
template <class Device>
struct QrBatch {
  using MS = typename Device::memory_space;
  frach2::MatrixBatch<MS> batch;
  Kokkos::View<double*, MS> tau, q;
  Kokkos::View<std::int64_t*, MS> toff, qoff;
};

template <class Device>
QrBatch<Device> makeQrBatch(const Options& o, const Kokkos::View<double*, Kokkos::HostSpace>& values) {
  using MS = typename Device::memory_space;
  QrBatch<Device> b;
  const std::int64_t nb = o.qr_count;
  const int p = std::min(o.qr_m, o.qr_n);
  b.batch.offset = Kokkos::View<std::int64_t*, MS>("offset", nb);
  b.batch.rows = Kokkos::View<int*, MS>("rows", nb);
  b.batch.cols = Kokkos::View<int*, MS>("cols", nb);
  b.toff = Kokkos::View<std::int64_t*, MS>("tau_offset", nb);
  b.qoff = Kokkos::View<std::int64_t*, MS>("q_offset", nb);
  auto off = Kokkos::create_mirror_view(b.batch.offset);
  auto rows = Kokkos::create_mirror_view(b.batch.rows);
  auto cols = Kokkos::create_mirror_view(b.batch.cols);
  auto toff = Kokkos::create_mirror_view(b.toff);
  auto qoff = Kokkos::create_mirror_view(b.qoff);
  for (std::int64_t i = 0; i < nb; ++i) {
    off(i) = i * o.qr_m * o.qr_n;
    rows(i) = o.qr_m;
    cols(i) = o.qr_n;
    toff(i) = i * p;
    qoff(i) = i * o.qr_m * p;
  }
  Kokkos::deep_copy(b.batch.offset, off);
  Kokkos::deep_copy(b.batch.rows, rows);
  Kokkos::deep_copy(b.batch.cols, cols);
  Kokkos::deep_copy(b.toff, toff);
  Kokkos::deep_copy(b.qoff, qoff);
  b.batch.data = Kokkos::View<double*, MS>("data", values.extent(0));
  b.tau = Kokkos::View<double*, MS>("tau", std::max<std::int64_t>(1, nb * p));
  b.q = Kokkos::View<double*, MS>("q", std::max<std::int64_t>(1, nb * o.qr_m * p));
  return b;
}

// The batch's QR and thin Q: median seconds over `reps` runs (each from the same values).
template <class Device>
double timeQr(QrBatch<Device>& b, const Kokkos::View<double*, Kokkos::HostSpace>& values, int reps) {
  using Exec = typename Device::execution_space;
  std::vector<double> t;
  for (int r = 0; r < std::max(1, reps); ++r) {
    Kokkos::deep_copy(b.batch.data, values);
    Kokkos::fence();
    const double t0 = now();
    frach2::batchedHouseholderQR<Exec>(b.batch, b.tau, b.toff);
    frach2::batchedFormThinQ<Exec>(b.batch, b.tau, b.toff, b.q, b.qoff);
    Kokkos::fence();
    t.push_back(now() - t0);
  }
  frach2::checkDeviceErrors("h2_gpu_check --batched-qr");
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

int batchedQrRun(const Options& o) {
  const std::int64_t per = std::int64_t(o.qr_m) * o.qr_n;
  Kokkos::View<double*, Kokkos::HostSpace> values("values", std::max<std::int64_t>(1, per * o.qr_count));
  std::mt19937_64 gen(o.seed);
  std::normal_distribution<double> N01;
  for (std::size_t i = 0; i < values.extent(0); ++i) values(i) = N01(gen);
  const int p = std::min(o.qr_m, o.qr_n);
  // QR (2 m n^2 - 2 n^3 / 3) and the thin Q (2 m p^2 - 2 p^3 / 3 for m >= n), per matrix.
  const double flops = o.qr_count * (2.0 * o.qr_m * o.qr_n * double(p) - 2.0 * p * double(p) * p / 3.0 +
                                     2.0 * o.qr_m * double(p) * p - 2.0 * p * double(p) * p / 3.0);
  std::printf("batched-qr: device %s; %d matrices of %d x %d (%.1f MiB)\n", GpuDevice::execution_space::name(),
              o.qr_count, o.qr_m, o.qr_n, values.extent(0) * 8.0 / 1048576.0);
  auto dev = makeQrBatch<GpuDevice>(o, values);
  const double td = timeQr(dev, values, o.reps);
  auto host = makeQrBatch<HostDevice>(o, values);
  const double th = timeQr(host, values, o.host ? o.host_reps : 0);
  std::printf("[batched-qr] device %.6f s (%.1f GFLOP/s), host %s %.6f s (%.2f GFLOP/s)\n", td, flops / td * 1e-9,
              HostDevice::execution_space::name(), th, flops / th * 1e-9);
  auto rd = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), dev.batch.data);
  auto qd = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), dev.q);
  double dr = 0, nr = 0, dq = 0, nq = 0;
  for (std::size_t i = 0; i < rd.extent(0); ++i) {
    dr = std::max(dr, std::abs(rd(i) - host.batch.data(i)));
    nr = std::max(nr, std::abs(host.batch.data(i)));
  }
  for (std::size_t i = 0; i < qd.extent(0); ++i) {
    dq = std::max(dq, std::abs(qd(i) - host.q(i)));
    nq = std::max(nq, std::abs(host.q(i)));
  }
  const bool ok = nr > 0 && dr <= 1e-12 * nr && dq <= 1e-12 * std::max(nq, 1.0);
  std::printf("[batched-qr] device vs host: factors %.3e (max %.3g), Q %.3e: %s\n", dr, nr, dq, ok ? "OK" : "FAIL");
  std::printf("\nSUMMARY batched-qr %d x %dx%d | device %.6f s %.1f GFLOP/s | host %.6f s | diff %.2e\n", o.qr_count,
              o.qr_m, o.qr_n, td, flops / td * 1e-9, th, std::max(dr / nr, dq));
  std::printf("h2_gpu_check --batched-qr: %s\n", ok ? "OK" : "FAILED");
  return ok ? 0 : 1;
}

// --inverse (see the header).  Returns the number of failed expectations.
template <class Device>
int inverseRun(const Options& o) {
  using mem = typename Device::memory_space;
  using exec = typename Device::execution_space;
  using MV = Kokkos::View<double**, Kokkos::LayoutLeft, mem>;
  const double L = 4.0;
  const frach2::ParticleSet grid =
      frach2::makeUniformGrid(2, {-L, -L, 0.0}, {L, L, 0.0}, {o.n_side, o.n_side, 1});
  const std::int64_t n = grid.size();
  const double h = grid.spacing, s = 2.0 * h, vol = h * h;
  std::printf("inverse: device %s; Case 2 steady, N = %lld (%d^2 grid on [-4,4]^2), alpha %.3g, s = 2h = %.6g, "
              "m %d, eta %.3g, leaf %lld\n",
              exec::name(), static_cast<long long>(n), o.n_side, o.alpha, s, o.m, o.eta,
              static_cast<long long>(o.leaf));
  frach2::DDKernel<mem> kernel(2, o.alpha, s);
  frach2::H2Params hp;
  hp.leaf_size = o.leaf;
  hp.eta = o.eta;
  hp.cheb_points = o.m;
  hp.min_gap = 4.0 * s;  // frach2's "Minimum gap" default (in smoothing lengths)
  frach2::CompressionParams cp;
  cp.eps = 1e-10;
  double t0 = now();
  const auto A = frach2::buildCompressedH2Matrix<Device>(grid.coords.data(), n, 2, kernel, hp, cp);
  Kokkos::fence();
  const double t_a = now() - t0;
  cp.eps = 1e-6;
  t0 = now();
  const auto Kp = frach2::buildCompressedH2Matrix<Device>(grid.coords.data(), n, 2, kernel, hp, cp);
  Kokkos::fence();
  const double t_kp = now() - t0;
  std::printf("[inverse] operator at 1e-10: %.3f s, %.1f MiB; products' copy at 1e-6: %.3f s, %.1f MiB\n", t_a,
              A.memoryStats().totalBytes() / 1048576.0, t_kp, Kp.memoryStats().totalBytes() / 1048576.0);
  std::fflush(stdout);
  frach2::HyperpowerParams ip;  // the library's defaults, as frach2's Case 2 steady/Approximate inverse
  ip.log = &std::cout;
  frach2::HyperpowerStats st;
  t0 = now();
  const auto X = frach2::hyperpowerInverse<Device>(Kp, -vol, ip, &st);
  Kokkos::fence();
  const double t_inv = now() - t0;
  double sampling = 0, compressing = 0;
  for (const auto& it : st.iterations) {
    sampling += it.sampling_seconds;
    compressing += it.compress_seconds;
  }
  std::printf("[inverse] approximate inverse: %.3f s (%zu iterations: products %.3f s, compression %.3f s), "
              "residual estimate %.4g, %.1f MiB (low rank %.1f)\n",
              t_inv, st.iterations.size(), sampling, compressing, st.final_residual,
              X.memoryStats().totalBytes() / 1048576.0, X.memoryStats().lowRankBytes() / 1048576.0);
  std::fflush(stdout);

  // Preconditioned CG on -A u = -q, every vector on the device.
  MV b("b", n, 1), u("u", n, 1), r("r", n, 1), z("z", n, 1), pv("p", n, 1), q("q", n, 1);
  {
    auto bh = Kokkos::create_mirror_view(b);
    for (std::int64_t i = 0; i < n; ++i) bh(i, 0) = -frach2::case2Source(2, std::hypot(grid.coords[2 * i], grid.coords[2 * i + 1]));
    Kokkos::deep_copy(b, bh);
  }
  auto dot = [](const MV& a, const MV& c) { return dotOf<exec>(a, c); };
  auto axpy = [](const MV& y, double a, const MV& x) { axpbyOf<exec>(y, 1.0, a, x); };  // y += a x
  Kokkos::fence();
  t0 = now();
  Kokkos::deep_copy(u, 0.0);
  Kokkos::deep_copy(r, b);
  const double bnorm = std::sqrt(dot(b, b));
  X.apply(r, z);
  Kokkos::deep_copy(pv, z);
  double rz = dot(r, z), rel = 1.0;
  int it = 0;
  const int maxit = 2000;
  while (it < maxit) {
    A.apply(pv, q, -vol, 0.0);  // q = -A p
    const double a = rz / dot(pv, q);
    axpy(u, a, pv);
    axpy(r, -a, q);
    ++it;
    rel = std::sqrt(dot(r, r)) / bnorm;
    if (rel <= 1e-10) break;
    X.apply(r, z);
    const double rz_new = dot(r, z);
    const double beta = rz_new / rz;
    rz = rz_new;
    axpbyOf<exec>(pv, beta, 1.0, z);  // p = z + beta p
  }
  Kokkos::fence();
  const double t_cg = now() - t0;
  auto uh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), u);
  const std::int64_t origin = std::int64_t(o.n_side / 2) * o.n_side + o.n_side / 2;
  const double u0 = uh(origin, 0);
  std::printf("[inverse] CG: %d iterations to %.2e, %.3f s (%.3f ms per iteration), u(0) = %.10f "
              "(at (%.3g, %.3g))\n",
              it, rel, t_cg, 1e3 * t_cg / std::max(1, it), u0, grid.coords[2 * origin], grid.coords[2 * origin + 1]);
  int failures = 0;
  if (!(rel <= 1e-10)) {
    std::printf("[inverse] FAIL: CG did not reach 1e-10 in %d iterations\n", maxit);
    ++failures;
  }
  if (std::isfinite(o.expect_u0)) {
    const bool ok = std::abs(u0 - o.expect_u0) <= 1e-6 * std::abs(o.expect_u0);
    std::printf("[inverse] u(0) against the host's %.10f: %.3g relative: %s\n", o.expect_u0,
                std::abs(u0 - o.expect_u0) / std::abs(o.expect_u0), ok ? "OK" : "FAIL");
    if (!ok) ++failures;
  }
  std::printf("\nSUMMARY inverse N %lld | operator 1e-10 %.3f s | products' copy 1e-6 %.3f s | inverse %.3f s "
              "(%zu iterations) | CG %d iterations %.3f s (%.3f ms each) | u(0) %.10f\n",
              static_cast<long long>(n), t_a, t_kp, t_inv, st.iterations.size(), it, t_cg,
              1e3 * t_cg / std::max(1, it), u0);
  std::printf("h2_gpu_check --inverse: %s\n", failures == 0 ? "OK" : "FAILED");
  return failures;
}

}  // namespace

int main(int argc, char** argv) {
  int failures = 0;
  Kokkos::initialize(argc, argv);
  {
    const Options o = parse(argc, argv);
    if (o.bad_input || o.inverse || o.batched_qr) {
      failures = o.bad_input ? badInputChecks(o) : o.inverse ? inverseRun<GpuDevice>(o) : batchedQrRun(o);
      Kokkos::finalize();
      return failures == 0 ? 0 : 1;
    }
    // Points: the nodal uniform grid of packages/fracdiff (x fastest), point-major.
    const frach2::ParticleSet grid =
        frach2::makeUniformGrid(2, {-1.0, -1.0, 0.0}, {1.0, 1.0, 0.0}, {o.n_side, o.n_side, 1});
    const std::vector<double>& coords = grid.coords;
    const std::int64_t n = grid.size();
    const double s = 2.0 * grid.spacing;
    std::printf("h2_gpu_check: device %s (host %s); N = %lld (%d^2 grid on [-1,1]^2), alpha %.3g, "
                "s = 2h = %.6g, m %d, eta %.3g, leaf %lld, tol %.1e\n",
                GpuDevice::execution_space::name(), HostDevice::execution_space::name(),
                static_cast<long long>(n), o.n_side, o.alpha, s, o.m, o.eta,
                static_cast<long long>(o.leaf), o.tol);
#ifdef KOKKOS_ENABLE_CUDA
    {
      cudaDeviceProp p;
      int dev = 0;
      cudaGetDevice(&dev);
      cudaGetDeviceProperties(&p, dev);
      std::printf("GPU %d: %s, CC %d.%d, %d SMs, %.1f GiB\n", dev, p.name, p.major, p.minor,
                  p.multiProcessorCount, p.totalGlobalMem / 1073741824.0);
    }
#endif
    // Random X (the same for both), uniform in [-1, 1].
    HostMV xs[kWidths] = {HostMV("X1", n, 1), HostMV("X16", n, 16), HostMV("X64", n, 64)};
    std::mt19937_64 gen(o.seed);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    for (int k = 0; k < kWidths; ++k)
      for (size_t j = 0; j < xs[k].extent(1); ++j)
        for (std::int64_t i = 0; i < n; ++i) xs[k](i, j) = U(gen);

    // The device builds twice: the first includes loading the kernels' modules.
    auto g = runOn<GpuDevice>("device", coords, n, s, o, xs, o.reps, 2, true);
    failures += g.failures;
    const double bw = readBandwidth<GpuDevice>();
    std::printf("[device] read bandwidth (sum over 1 GiB): %.1f GB/s", bw / 1e9);
    if (o.compress_eps > 0)
      std::printf("; compressed apply floor (%.1f MiB / bandwidth): %.6f s", g.cmem.totalBytes() / 1048576.0,
                  g.cmem.totalBytes() / bw);
    std::printf("\n");
    if (!o.host) {
      std::printf("\nSUMMARY  N %lld | device only (--no-host) | construction %.3f s | compression %.3f s | "
                  "apply nv=1 %.6f s, compressed %.6f s (floor %.6f s) | nv=64 compressed %.6f s\n",
                  static_cast<long long>(n), g.build_s, g.compress_s, g.apply_s[0], g.capply_s[0],
                  g.cmem.totalBytes() / bw, g.capply_s[2]);
      // Release the Views of this scope before finalize (Kokkos aborts on a View freed after it).
      g = decltype(g)();
      for (auto& x : xs) x = HostMV();
      Kokkos::finalize();
      std::printf("h2_gpu_check: %s (device only)\n", failures ? "FAILED" : "OK");
      return failures ? EXIT_FAILURE : EXIT_SUCCESS;
    }
    auto hr = runOn<HostDevice>("host  ", coords, n, s, o, xs, o.host_reps, 1, false);

    // GPU vs host (interpolation and compressed matrices).
    double worst = 0;
    auto compare = [&](const char* what, const HostMV& gy, const HostMV& hy) {
      const double rd = relDiff(gy, hy);
      double col_worst = 0;  // worst single column
      for (size_t j = 0; j < hy.extent(1); ++j) {
        double num = 0, den = 0;
        for (std::int64_t i = 0; i < n; ++i) {
          num += (gy(i, j) - hy(i, j)) * (gy(i, j) - hy(i, j));
          den += hy(i, j) * hy(i, j);
        }
        const double c = std::sqrt(num / den);
        col_worst = (c > col_worst || std::isnan(c)) ? c : col_worst;
      }
      const bool ok = rd <= o.tol && col_worst <= o.tol;  // false for NaN
      std::printf("rel. difference GPU vs host, %s, nv = %2zu: %.3e (worst column %.3e) %s\n", what, hy.extent(1),
                  rd, col_worst, ok ? "OK" : "FAIL");
      if (!ok) ++failures;
      worst = std::isnan(rd) ? rd : std::max(worst, rd);
    };
    for (int k = 0; k < kWidths; ++k) {
      if (g.y[k].extent(1) > 0) compare("interpolation", g.y[k], hr.y[k]);
      if (o.compress_eps > 0 && g.cy[k].extent(1) > 0) compare("compressed   ", g.cy[k], hr.cy[k]);
    }
    // The host results must be finite and non-zero.
    {
      double nrm = 0;
      for (std::int64_t i = 0; i < n; ++i) nrm += hr.y[0](i, 0) * hr.y[0](i, 0);
      if (!(nrm > 0) || !std::isfinite(nrm)) {
        std::printf("host result is zero or not finite: FAIL\n");
        ++failures;
      }
    }
    // Accuracy of the host H2 result against the direct kernel sum on sampled rows.
    {
      frach2::DDKernel<Kokkos::HostSpace> k(2, o.alpha, s);
      std::mt19937_64 rg(o.seed + 12345);
      std::uniform_int_distribution<std::int64_t> pick(0, n - 1);
      double num = 0, den = 0;
      const int samples = 32;
      for (int q = 0; q < samples; ++q) {
        const std::int64_t i = pick(rg);
        double y = 0;
        for (std::int64_t j = 0; j < n; ++j) y += k(&coords[2 * i], &coords[2 * j]) * xs[0](j, 0);
        num += (y - hr.y[0](i, 0)) * (y - hr.y[0](i, 0));
        den += y * y;
      }
      const double err = std::sqrt(num / den);
      const bool enforce = o.accuracy_tol > 0;
      const bool ok = std::isfinite(err) && (!enforce || err <= o.accuracy_tol);
      std::printf("H2 (host) vs direct sum on %d sampled rows, nv = 1: rel. error %.3e %s\n",
                  samples, err, !ok ? "FAIL" : enforce ? "OK" : "(not enforced)");
      if (!ok) ++failures;
    }
    std::printf("\nSUMMARY  N %lld | construction: device %.3f s, host %.3f s | compression: device %.3f s, "
                "host %.3f s | apply nv=1: device %.6f s, host %.6f s | apply nv=16: device %.6f s, host %.6f s | "
                "compressed apply nv=1: device %.6f s (floor %.6f s), host %.6f s | H2 bytes %.1f MiB, "
                "compressed %.1f MiB | rel.diff %.3e (tol %.0e)\n",
                static_cast<long long>(n), g.build_s, hr.build_s, g.compress_s, hr.compress_s, g.apply_s[0],
                hr.apply_s[0], g.apply_s[1], hr.apply_s[1], g.capply_s[0], g.cmem.totalBytes() / bw,
                hr.capply_s[0], g.mem.totalBytes() / 1048576.0, g.cmem.totalBytes() / 1048576.0, worst, o.tol);
  }
  Kokkos::finalize();
  std::printf("h2_gpu_check: %s\n", failures ? "FAILED" : "OK");
  return failures ? EXIT_FAILURE : EXIT_SUCCESS;
}
