// bench_kernel -- evaluation rate and accuracy of the tabulated DD kernel (FracH2_DDKernel.hpp).
//
// For d = 1, 2, 3, alpha = 1.1, 1.5, 1.9 and several ranges of r it times, on one core:
//   G(r)      the table evaluation (uniform pieces for r < 8, octave pieces for 8 <= r < 2048,
//             the asymptotic series beyond),
//   k(x, y)   the full kernel call including the distance, for point pairs at distance r s,
//   ref       the long-double series evaluator ddKernelG_reference (the baseline it replaces),
// and reports the error of G against the reference on the same samples: the max relative error
// at least 0.15 away from the sign change r0 of G (relative error is meaningless at r0) and the
// max absolute error in units of |G(0)| within 0.15 of r0 (the criterion of the tests:
// 2e-15 relative, 2e-16 |G(0)| absolute).
//
// In a device build (CUDA) a second table gives the rate of G in the default execution space.
//
// Usage: frach2_bench_kernel [samples (default 1048576)] [reference samples (default 100000)]
#include "FracH2_DDKernel.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <type_traits>
#include <vector>

namespace {

using Clock = std::chrono::steady_clock;

double seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

volatile double g_sink;  // keeps the timed sums alive

/// Best of `reps` timings of f() (seconds).
template <class F>
double bestTime(int reps, F&& f) {
  double best = 1e300;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    g_sink = f();
    best = std::min(best, seconds(t0));
  }
  return best;
}

/// Device build only (e.g. CUDA): evaluations/s of G in the default execution space over n
/// samples uniform in [lo, hi] (best of 5 fenced launches after a warm-up), and the max
/// relative error of the device values against the host table (CUDA's pow/sqrt vs glibc's).
void deviceRate(int d, double alpha, double lo, double hi, long n, double& rate, double& maxDiff) {
  using Space = Kokkos::DefaultExecutionSpace;
  const frach2::DDKernel<Space::memory_space> kernel(d, alpha, 1.0);
  const frach2::DDKernel<> hostKernel(d, alpha, 1.0);
  Kokkos::View<double*, Space::memory_space> r("r", n), g("g", n);
  auto rh = Kokkos::create_mirror_view(r);
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> U(lo, hi);
  for (long i = 0; i < n; ++i) rh(i) = U(rng);
  Kokkos::deep_copy(r, rh);
  // (A plain loop, not a lambda around the launch: nvcc does not allow an extended lambda inside
  // another lambda.)
  double t = 1e300;
  for (int rep = 0; rep < 6; ++rep) {
    const auto t0 = Clock::now();
    Kokkos::parallel_for("bench_dd_device", Kokkos::RangePolicy<Space>(0, n),
                         KOKKOS_LAMBDA(long i) { g(i) = kernel.G(r(i)); });
    Space().fence();
    if (rep > 0) t = std::min(t, seconds(t0));  // rep 0 is the warm-up
  }
  rate = n / t;
  auto gh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), g);
  maxDiff = 0;
  for (long i = 0; i < n; i += 97) {
    const double h = hostKernel.G(rh(i));
    if (h != 0) maxDiff = std::max(maxDiff, std::fabs(gh(i) - h) / std::fabs(h));
  }
}

}  // namespace

int main(int argc, char** argv) {
  const long nSamples = argc > 1 ? std::atol(argv[1]) : 1L << 20;
  const long nRef = argc > 2 ? std::atol(argv[2]) : 100000;
  Kokkos::initialize(argc, argv);
  {
    struct Range {
      double lo, hi;
    };
    const Range ranges[] = {{0, 8}, {0, 12}, {8, 30}, {30, 1000}, {2048, 1e5}};
    std::printf("# DD kernel G(r) from its table (r < 2048) / asymptotic series (r >= 2048); one core, %ld samples\n",
                nSamples);
    std::printf("# %-3s %-5s %-13s %12s %12s %13s %8s %12s %13s\n", "d", "alpha", "r range", "G [Meval/s]",
                "k(x,y) [M/s]", "ref [Meval/s]", "speedup", "max rel err", "abs/|G0| @r0");
    for (int d = 1; d <= 3; ++d) {
      for (double alpha : {1.1, 1.5, 1.9}) {
        const frach2::DDKernel<> kernel(d, alpha, 1.0);
        const double g0 = std::fabs(frach2::ddKernelG_reference(d, alpha, 0.0));
        double lo = 0.3, hi = 3.0;  // the sign change r0 of G, by bisection
        for (int it = 0; it < 100; ++it) (frach2::ddKernelG_reference(d, alpha, 0.5 * (lo + hi)) < 0 ? lo : hi) = 0.5 * (lo + hi);
        const double r0 = lo;
        for (const Range& range : ranges) {
          std::mt19937_64 rng(12345 + d * 100 + static_cast<int>(alpha * 10));
          std::uniform_real_distribution<double> U(range.lo, range.hi);
          std::normal_distribution<double> N01(0, 1);
          std::vector<double> r(nSamples), x(nSamples * d), y(nSamples * d);
          for (long i = 0; i < nSamples; ++i) {
            r[i] = U(rng);
            // A pair of points at distance r[i] (s = 1) in a random direction.
            double dir[3] = {0, 0, 0}, nrm = 0;
            for (int k = 0; k < d; ++k) {
              dir[k] = N01(rng);
              nrm += dir[k] * dir[k];
            }
            nrm = std::sqrt(nrm);
            for (int k = 0; k < d; ++k) {
              x[i * d + k] = U(rng);
              y[i * d + k] = x[i * d + k] + r[i] * dir[k] / nrm;
            }
          }
          const double tG = bestTime(5, [&] {
            double sum = 0;
            for (long i = 0; i < nSamples; ++i) sum += kernel.G(r[i]);
            return sum;
          });
          const double tK = bestTime(5, [&] {
            double sum = 0;
            for (long i = 0; i < nSamples; ++i) sum += kernel(&x[i * d], &y[i * d]);
            return sum;
          });
          double maxRel = 0, maxAbs = -1;  // -1: no sample near r0
          const long m = std::min(nRef, nSamples);
          const auto t0 = Clock::now();
          std::vector<double> ref(m);
          for (long i = 0; i < m; ++i) ref[i] = frach2::ddKernelG_reference(d, alpha, r[i]);
          const double tRef = seconds(t0);
          for (long i = 0; i < m; ++i) {
            const double err = std::fabs(kernel.G(r[i]) - ref[i]);
            if (std::fabs(r[i] - r0) < 0.15)
              maxAbs = std::max(maxAbs, err / g0);
            else
              maxRel = std::max(maxRel, err / std::fabs(ref[i]));
          }
          char label[32];
          std::snprintf(label, sizeof label, "[%g, %g]", range.lo, range.hi);
          const double rateG = nSamples / tG, rateK = nSamples / tK, rateRef = m / tRef;
          char absText[32] = "            -";
          if (maxAbs >= 0) std::snprintf(absText, sizeof absText, "%13.2e", maxAbs);
          std::printf("  %-3d %-5.1f %-13s %12.1f %12.1f %13.2f %8.0f %12.2e %s\n", d, alpha, label, rateG * 1e-6,
                      rateK * 1e-6, rateRef * 1e-6, rateG / rateRef, maxRel, absText);
        }
      }
    }
    if (!std::is_same<Kokkos::DefaultExecutionSpace, Kokkos::DefaultHostExecutionSpace>::value) {
      const long n = 1L << 24;
      std::printf("# the same in the default execution space (%s), %ld samples per launch\n",
                  Kokkos::DefaultExecutionSpace::name(), n);
      std::printf("# %-3s %-5s %-13s %14s %22s\n", "d", "alpha", "r range", "G [Geval/s]", "max rel diff vs host");
      for (int d = 1; d <= 3; ++d)
        for (double alpha : {1.1, 1.9})
          for (const Range& range : ranges) {
            double rate = 0, diff = 0;
            deviceRate(d, alpha, range.lo, range.hi, n, rate, diff);
            char label[32];
            std::snprintf(label, sizeof label, "[%g, %g]", range.lo, range.hi);
            std::printf("  %-3d %-5.1f %-13s %14.2f %22.2e\n", d, alpha, label, rate * 1e-9, diff);
          }
    }
  }
  Kokkos::finalize();
  return 0;
}
