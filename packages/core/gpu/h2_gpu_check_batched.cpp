// h2_gpu_check_batched.cpp -- frach2_h2_gpu_check --batched (h2_gpu_check.cpp): the batched-GEMM
// apply (FracH2_H2BatchedApply.hpp: cuBLAS grouped batched dgemm on Kokkos::Cuda) against the
// Kokkos apply, on the build frach2 uses (buildCompressedH2Matrix to --compress-eps, DD kernel on
// an n_side^2 grid).  For nv = 1, 4, 16, 64 (up to --max-vectors): Z = A X by both engines in
// cluster order, the relative difference (must be <= --tol: the same products in another order),
// the median seconds of --reps applies after a warm-up (the batched one's first apply marshals its
// pointer arrays: timed on its own line), GFLOP/s on the stored entries (the metric: 2 x
// stored doubles x nv / time) and on the products the apply does (the plan's 2 m k per problem);
// with --profile, a pass with a fence after every batched call: ms per phase.  (The kernels are
// H2Matrix's own apply with FRACH2_APPLY_ENGINE=kernels: from 16 vectors it takes the batched
// engine by itself.)  FRACH2_BATCHED_BACKENDS=auto,fused,rounds,... times each backend
// (FRACH2_BATCHED_BACKEND, FracH2_H2BatchedApply.hpp) in turn on the same matrix and X; without it
// the one FRACH2_BATCHED_BACKEND names (auto by default).  With the host on (no --no-host) and
// N <= 300,000, the same matrix is built on the host too (Kokkos::Serial, the host's kernels apply) and
// every device result is compared with the host's (--tol).
#include <Kokkos_Core.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "FracH2_H2BatchedApply.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "h2_gpu_check.hpp"

namespace h2_gpu_check {

int batchedCheck(const Options& o) {
  using Device = GpuDevice;
  using mem_space = Device::memory_space;
  using MV = Kokkos::View<double**, Kokkos::LayoutLeft, mem_space>;
  const frach2::ParticleSet grid = frach2::makeUniformGrid(2, {-1.0, -1.0, 0.0}, {1.0, 1.0, 0.0}, {o.n_side, o.n_side, 1});
  const std::int64_t n = grid.size();
  const double s = 2.0 * grid.spacing;
  std::printf("h2_gpu_check --batched: N = %lld (%d^2 grid), alpha %.3g, m %d, eta %.3g, leaf %lld, eps %.0e\n",
              static_cast<long long>(n), o.n_side, o.alpha, o.m, o.eta, static_cast<long long>(o.leaf), o.compress_eps);
  frach2::DDKernel<mem_space> kernel(2, o.alpha, s);
  frach2::H2Params params;
  params.leaf_size = o.leaf;
  params.eta = o.eta;
  params.cheb_points = o.m;
  frach2::CompressionParams cp;
  cp.eps = o.compress_eps;
  Kokkos::fence();
  double t0 = now();
  const auto A = frach2::buildCompressedH2Matrix<Device>(grid.coords.data(), n, 2, kernel, params, cp);
  Kokkos::fence();
  const double build_s = now() - t0;
  const double stored = double(A.memoryStats().totalBytes());
  t0 = now();
  frach2::H2BatchedApply<Device> batched(A);
  const double plan_s = now() - t0;
  std::int64_t groups = 0;
  for (const auto& c : batched.plan().calls) groups += static_cast<std::int64_t>(c.groups.size());
  std::printf("[batched] build %.3f s, %.1f MiB stored; plan %.3f s: %lld problems, %lld calls, %lld groups, "
              "%.1f MFLOP per vector\n",
              build_s, stored / 1048576.0, plan_s, static_cast<long long>(batched.numProblems()),
              static_cast<long long>(batched.numCalls()), static_cast<long long>(groups),
              batched.plan().flops_per_vector / 1e6);
  std::vector<std::string> backends;
  {
    const char* list = std::getenv("FRACH2_BATCHED_BACKENDS");
    const char* one = std::getenv("FRACH2_BATCHED_BACKEND");
    std::string l = list ? list : (one ? one : "auto");
    for (std::size_t at = 0; at <= l.size();) {
      const std::size_t e = std::min(l.find(',', at), l.size());
      if (e > at) backends.push_back(l.substr(at, e - at));
      at = e + 1;
    }
  }
  // The host's matrix (the same build on Kokkos::Serial) for the device-vs-host comparison.
  const bool with_host = o.host && n <= 300000;
  std::unique_ptr<frach2::H2Matrix<HostDevice>> Ah;
  if (with_host) {
    frach2::DDKernel<Kokkos::HostSpace> hkernel(2, o.alpha, s);
    t0 = now();
    Ah = std::make_unique<frach2::H2Matrix<HostDevice>>(
        frach2::buildCompressedH2Matrix<HostDevice>(grid.coords.data(), n, 2, hkernel, params, cp));
    std::printf("[batched] host build %.3f s, %.1f MiB stored (device: %.1f MiB)\n", now() - t0,
                double(Ah->memoryStats().totalBytes()) / 1048576.0, stored / 1048576.0);
  }
  int failures = 0;
  std::mt19937_64 gen(o.seed);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int nv : {1, 4, 16, 64}) {
    if (nv > o.max_nv) break;
    HostMV xh("X", n, nv);
    for (int j = 0; j < nv; ++j)
      for (std::int64_t i = 0; i < n; ++i) xh(i, j) = U(gen);
    MV X = Kokkos::create_mirror_view_and_copy(mem_space(), xh);
    MV Zk("Zk", n, nv), Zb("Zb", n, nv);
    auto timed = [&](auto&& f) {
      f();  // warm-up
      Kokkos::fence();
      std::vector<double> ts;
      for (int r = 0; r < std::max(1, o.reps); ++r) {
        Kokkos::fence();
        const double a = now();
        f();
        Kokkos::fence();
        ts.push_back(now() - a);
      }
      return median(ts);
    };
    // (H2Matrix<Cuda>'s own apply takes the batched engine from 16 vectors: forced to its kernels here)
    const char* was = std::getenv("FRACH2_APPLY_ENGINE");
    const std::string saved = was ? was : "";
    setenv("FRACH2_APPLY_ENGINE", "kernels", 1);
    const double tk = timed([&] { A.multiplyClusterOrder(X, Zk); });
    if (was) setenv("FRACH2_APPLY_ENGINE", saved.c_str(), 1); else unsetenv("FRACH2_APPLY_ENGINE");
    HostMV zk = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Zk);
    HostMV zhost;
    if (with_host) {
      zhost = HostMV("Zhost", n, nv);
      Ah->multiplyClusterOrder(HostMV(xh), zhost);
      const double rk = relDiff(zk, zhost);
      const bool okk = rk <= o.tol;
      if (!okk) ++failures;
      std::printf("[batched] nv = %2d: device kernels vs host %.2e %s\n", nv, rk, okk ? "OK" : "FAIL");
    }
    const char* was_b = std::getenv("FRACH2_BATCHED_BACKEND");
    const std::string saved_b = was_b ? was_b : "";
    for (const std::string& backend_spec : backends) {
    // "name@c": backend name with FRACH2_FUSED_CHUNK = c (vectors per team of the fused kernels)
    const std::size_t at = backend_spec.find('@');
    const std::string backend = backend_spec;
    setenv("FRACH2_BATCHED_BACKEND", backend_spec.substr(0, at).c_str(), 1);
    if (at != std::string::npos) setenv("FRACH2_FUSED_CHUNK", backend_spec.substr(at + 1).c_str(), 1);
    else unsetenv("FRACH2_FUSED_CHUNK");
    Kokkos::deep_copy(Zb, std::numeric_limits<double>::quiet_NaN());
    Kokkos::fence();
    const double a = now();
    try {
      batched.multiplyClusterOrder(X, Zb);  // first apply with these operands: marshals
    } catch (const std::exception& e) {
      std::printf("[batched] nv = %2d, %s: FAILED: %s\n", nv, backend.c_str(), e.what());
      ++failures;
      continue;
    }
    Kokkos::fence();
    const double first = now() - a;
    const double tb = timed([&] { batched.multiplyClusterOrder(X, Zb); });
    HostMV zb = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Zb);
    const double rd = relDiff(zb, zk);
    bool ok = rd <= o.tol;  // false for NaN
    if (with_host) {
      const double rh = relDiff(zb, zhost);
      ok = ok && rh <= o.tol;
      std::printf("[batched] nv = %2d, %s: device batched vs host %.2e %s\n", nv, backend.c_str(), rh,
                  rh <= o.tol ? "OK" : "FAIL");
    }
    if (!ok) ++failures;
    auto rate = [&](double flops, double t) { return flops / t / 1e9; };
    std::printf("[batched] nv = %2d, %s: kernels %.4f ms, batched %.4f ms (first, marshalling: %.4f ms) = %.2fx; "
                "GFLOP/s stored entries %.1f -> %.1f, products %.1f -> %.1f; batched vs kernels %.2e %s\n",
                nv, backend.c_str(), 1e3 * tk, 1e3 * tb, 1e3 * first, tk / tb, rate(2.0 * stored / 8.0 * nv, tk),
                rate(2.0 * stored / 8.0 * nv, tb), rate(batched.plan().flops_per_vector * nv, tk),
                rate(batched.plan().flops_per_vector * nv, tb), rd, ok ? "OK" : "FAIL");
    std::printf("SUMMARY batched N %lld nv %d %s | kernels %.4f ms | batched %.4f ms | %.2f TFLOP/s stored, %.1f products | %s\n",
                static_cast<long long>(n), nv, backend.c_str(), 1e3 * tk, 1e3 * tb, rate(2.0 * stored / 8.0 * nv, tb) / 1e3,
                rate(batched.plan().flops_per_vector * nv, tb) / 1e3, ok ? "OK" : "FAIL");
    if (o.profile) {
      batched.setCallTiming(true);
      const int reps = std::max(1, o.reps / 2);
      for (int r = 0; r < reps; ++r) batched.multiplyClusterOrder(X, Zb);
      std::map<std::string, double> by;
      const auto& calls = batched.plan().calls;
      for (std::size_t c = 0; c < calls.size(); ++c) {
        const std::string& ph = calls[c].phase;
        std::string cat = ph.substr(0, ph.find_first_of("0123456789") == std::string::npos
                                           ? ph.size()
                                           : ph.find_first_of("0123456789"));
        for (const char* w : {" level ", " round "})
          if (cat.size() >= std::string(w).size() && cat.compare(cat.size() - std::string(w).size(), std::string::npos, w) == 0)
            cat.resize(cat.size() - std::string(w).size());
        by[cat] += batched.callSeconds()[c] / reps;
      }
      std::printf("[batched] nv = %2d, %s phases (fenced per call, ms per apply over %d):", nv, backend.c_str(), reps);
      for (const auto& kv : by) std::printf(" %s %.4f;", kv.first.c_str(), 1e3 * kv.second);
      std::printf("\n");
      batched.setCallTiming(false);
    }
    }  // backends
    unsetenv("FRACH2_FUSED_CHUNK");
    if (was_b) setenv("FRACH2_BATCHED_BACKEND", saved_b.c_str(), 1); else unsetenv("FRACH2_BATCHED_BACKEND");
  }
  std::printf("h2_gpu_check --batched: %s\n", failures == 0 ? "OK" : "FAILED");
  return failures;
}

}  // namespace h2_gpu_check
