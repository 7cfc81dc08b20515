// h2_gpu_check_interpolation.cpp -- the default program of frach2_h2_gpu_check (h2_gpu_check.cpp):
// the interpolation build, its compression and their applies on the device against the same
// engine on the host.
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
#include <Kokkos_Core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "h2_gpu_check.hpp"

namespace h2_gpu_check {
namespace {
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
    // (where the compression's time goes: its stages)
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
      // the phases, fenced, in a pass of their own (the times above have no fences); not on the host,
      // whose AVX2 apply has phases of its own (multiplyClusterOrderHost) and no clock
      if (o.profile && !std::is_same<typename Device::execution_space, Kokkos::DefaultHostExecutionSpace>::value)
        printProfiledPass(C, X, Y, reps, "[" + std::string(name) + "] compressed apply nv = " + std::to_string(nv));
    }
  }
  // The lanes sweeps (device only: the host ignores them): each value set by `set`, the compressed
  // apply of 1 and 16 vectors timed and checked against the default's product (<= --tol), the
  // phases of the one-vector apply with --profile; `reset` restores the default.
  auto sweep = [&](const char* what, const std::vector<int>& values, auto&& set, auto&& reset, bool profile) {
    for (int lanes : values) {
      set(lanes);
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
        const std::string label = "[" + std::string(name) + "] " + what + " " + std::to_string(lanes);
        std::printf("%s: compressed apply nv = %2d: median %.6f s (%.1f GFLOP/s), vs default: %.3e %s\n",
                    label.c_str(), nv, t, 2.0 * (r.cmem.totalBytes() / 8.0) * nv / t / 1e9, rd, ok ? "OK" : "FAIL");
        if (profile && k == 0) printProfiledPass(C, X, Y, reps, label + ": nv = 1");
      }
    }
    reset();
  };
  if (o.compress_eps > 0 && sweep_lanes) {
    const int dflt = C.teamVectorLength();
    sweep("lanes", o.lanes, [&](int v) { C.setTeamVectorLength(v); }, [&] { C.setTeamVectorLength(dflt); }, false);
    // the leaf kernel's own lanes (setLeafTeamVectorLength), the others at the default
    sweep("leaf lanes", o.leaf_lanes, [&](int v) { C.setLeafTeamVectorLength(v); },
          [&] { C.setLeafTeamVectorLength(0); }, o.profile);
  }
  return r;
}

}  // namespace

int interpolationCheck(const Options& o) {
  int failures = 0;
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
  const double bwSum = readBandwidth<GpuDevice>(), bw = triadBandwidth<GpuDevice>();
  std::printf("[device] bandwidth: STREAM triad over 4.5 GiB %.1f GB/s (sum over 1 GiB: %.1f GB/s)", bw / 1e9,
              bwSum / 1e9);
  if (o.compress_eps > 0)
    std::printf("; compressed apply floor (%.1f MiB / bandwidth): %.6f s", g.cmem.totalBytes() / 1048576.0,
                g.cmem.totalBytes() / bw);
  std::printf("\n");
  if (!o.host) {
    std::printf("\nSUMMARY  N %lld | device only (--no-host) | construction %.3f s | compression %.3f s | "
                "apply nv=1 %.6f s, compressed %.6f s (floor %.6f s) | nv=64 compressed %.6f s\n",
                static_cast<long long>(n), g.build_s, g.compress_s, g.apply_s[0], g.capply_s[0],
                g.cmem.totalBytes() / bw, g.capply_s[2]);
    return failures;  // (main reports "device only")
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
  return failures;
}

}  // namespace h2_gpu_check
