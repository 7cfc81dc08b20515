// h2_gpu_check.hpp -- what the programs of frach2_h2_gpu_check share (h2_gpu_check.cpp lists
// them): the devices they compare, the command-line options, the clock, the timed apply and
// its phase profile, and the device memory's bandwidth probes that the apply times are set
// against.
#pragma once

#include <Kokkos_Core.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "FracH2_H2BlockKernels.hpp"  // detail::applyProfile
#include "FracH2_H2Matrix_def.hpp"

namespace h2_gpu_check {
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
  bool bad_input = false;      // --bad-input: only the device's error checks
  bool inverse = false;        // --inverse: Case 2 steady with the approximate inverse
  double expect_u0 = std::numeric_limits<double>::quiet_NaN();
  std::vector<int> lanes;      // --lanes: team vector lengths to sweep (device, compressed)
  std::vector<int> leaf_lanes; // --leaf-lanes: the leaf kernel's own lanes to sweep (device, compressed)
  int max_nv = 64, max_interp_nv = 64;
  bool profile = false;        // --profile: the compressed apply's phases, fenced (a pass of its own)
  bool lean = false;           // --lean: buildCompressedH2Matrix (frach2's build: never the uncompressed matrix)
  int passes = -1;             // --passes P: CompressionParams::max_refinement_passes (-1: the default)
  bool host_la = false;        // --host-la: CompressionParams::linear_algebra = Host on the device too
  bool batched = false;        // --batched: the batched-GEMM apply against the Kokkos apply
};

/// The options of argv (h2_gpu_check.cpp); what Kokkos reads is left to it.
Options parse(int argc, char** argv);

// The programs (h2_gpu_check.cpp lists them).  Each returns its number of failed expectations.
int interpolationCheck(const Options& o);  // the default
int leanCheck(const Options& o);           // --lean
int inverseCheck(const Options& o);        // --inverse
int badInputChecks(const Options& o);      // --bad-input
int batchedCheck(const Options& o);        // --batched

inline double now() {
  static Kokkos::Timer t;
  return t.seconds();
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0.0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

using HostMV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

// ||a - b||_F / ||b||_F, NaN-propagating (any NaN gives NaN).
inline double relDiff(const HostMV& a, const HostMV& b) {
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

// A pass of applies with the fenced phase clock on (FracH2's detail::applyProfile), printed as ms per
// apply and phase after `label` (the timed medians are taken without it).
template <class Device, class MV>
void printProfiledPass(const frach2::H2Matrix<Device>& C, const MV& X, const MV& Y, int reps, const std::string& label) {
  auto& pr = frach2::detail::applyProfile();
  HostMV unused;
  frach2::detail::applyProfileEnabled() = true;
  (void)timeApply(C, X, Y, 0, unused);  // (warm-up: the clock's first pass)
  pr = frach2::detail::ApplyProfile();
  (void)timeApply(C, X, Y, reps, unused);
  frach2::detail::applyProfileEnabled() = false;
  std::printf("%s phases (fenced, ms per apply over %ld):", label.c_str(), pr.applies);
  for (int p = 0; p < static_cast<int>(frach2::detail::ApplyPhase::Count); ++p)
    std::printf(" %s %.4f;", frach2::detail::ApplyProfile::name(p), 1e3 * pr.seconds[p] / std::max(1L, pr.applies));
  std::printf("\n");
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

// STREAM triad bandwidth of Device's memory: a(i) = b(i) + 3 c(i) over three arrays of 4.5 GiB
// together (24 bytes per i, median of 10 after a warm-up): the rate a streaming kernel can reach,
// the floor of a bandwidth-bound apply.  (readBandwidth's reduction stays far below it on Kokkos
// 3.4's CUDA reduction: that is why this one exists.)
template <class Device>
double triadBandwidth() {
  using exec = typename Device::execution_space;
  const std::int64_t n = 3 * (std::int64_t(1) << 30) / 16;  // 1.5 GiB per array
  Kokkos::View<double*, typename Device::memory_space> a("triad a", n), b("triad b", n), c("triad c", n);
  Kokkos::deep_copy(b, 1.0);
  Kokkos::deep_copy(c, 2.0);
  std::vector<double> ts;
  for (int rep = 0; rep < 11; ++rep) {
    Kokkos::fence();
    const double t0 = now();
    Kokkos::parallel_for(
        "frach2::triad", Kokkos::RangePolicy<exec>(0, n), KOKKOS_LAMBDA(const std::int64_t i) { a(i) = b(i) + 3.0 * c(i); });
    Kokkos::fence();
    if (rep > 0) ts.push_back(now() - t0);
  }
  double wrong = 0;
  Kokkos::parallel_reduce(
      "frach2::triad check", Kokkos::RangePolicy<exec>(0, n),
      KOKKOS_LAMBDA(const std::int64_t i, double& acc) { acc += a(i) != 7.0; }, wrong);
  if (wrong != 0) std::printf("triad probe: %.0f wrong entries\n", wrong);
  return 24.0 * n / median(ts);
}

}  // namespace h2_gpu_check
