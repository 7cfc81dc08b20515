// h2_gpu_check_inverse.cpp -- frach2_h2_gpu_check --inverse (h2_gpu_check.cpp): a steady solve
// with the approximate inverse as preconditioner, every vector on the device.
//
// --inverse: instead of the check, Case 2 steady with the approximate inverse on the device
// (the GPU Krylov path), the paper's Table 4 at --n-side 161 (N = 25,921): particles on the grid
// of [-4, 4]^2 (frach2's Case 2 domain), s = 2h, A = h^2 K compressed to 1e-10 (give --m 14, the
// steady solve's m) and its copy at 1e-6 for the products (frach2's "Operator tolerance"), the
// hyperpower inverse of -A + 1e-4 I with the library's defaults (HyperpowerParams: frach2's Case 2
// steady/Approximate inverse), then preconditioned CG on -A u = -q (q the Gaussian source, from 0,
// to 1e-10 relative residual, as Belos there) with every vector in device Views.  Prints the
// phases' times, CG's iterations and time per iteration and u(0); --expect-u0 V fails the run if
// |u(0) - V| > 1e-6 |V| (V: frach2's host solve, benchmarks/inverse.md).
#include <Kokkos_Core.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <limits>

#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "h2_gpu_check.hpp"

namespace h2_gpu_check {
namespace {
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

int inverseCheck(const Options& o) { return inverseRun<GpuDevice>(o); }

}  // namespace h2_gpu_check
