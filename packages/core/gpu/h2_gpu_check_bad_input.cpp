// h2_gpu_check_bad_input.cpp -- frach2_h2_gpu_check --bad-input (h2_gpu_check.cpp): that the
// device refuses what it cannot hold and reports what failed on it.
//
// --bad-input: instead of the check, the device's refusals: the H2 matrix of
// the --n-side grid at --m (e.g. 4096 and 16: ~TB) must be refused before any allocation with
// the bytes it needs and the card's free and total memory, the free memory unchanged; a
// kernel launched with an invalid configuration must be reported by checkDeviceErrors and by
// the next H2Matrix::apply (naming it), and the apply after that must be right again.
#include <Kokkos_Core.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <initializer_list>
#include <string>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ParticleSet.hpp"
#include "h2_gpu_check.hpp"

namespace h2_gpu_check {
namespace {
#ifdef KOKKOS_ENABLE_CUDA
__global__ void noopKernel() {}
#endif

}  // namespace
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

}  // namespace h2_gpu_check
