// Smoke test of the patched CUDA Kokkos 3.4.01 (ARCHITECTURE.md §7): initialize on the GPU,
// run RangePolicy / TeamPolicy (with scratch) / reduction kernels on Kokkos::Cuda and
// Kokkos::Serial, a CudaUVMSpace deep_copy (the patched prefetch path) and half_t
// conversions on the device; compare with the host.  Exit code 0 only if all agree.
#include <Kokkos_Core.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>

namespace {

template <class ExecSpace>
double run_kernels(int n) {
  using MemSpace = typename ExecSpace::memory_space;
  Kokkos::View<double*, MemSpace> x("x", n), y("y", n);
  Kokkos::parallel_for(
      "fill", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int i) {
        x(i) = std::sin(0.001 * i);
        y(i) = 1.0 + 0.5 * std::cos(0.002 * i);
      });
  // Team kernel with per-team scratch: y(i) *= mean of x over the team's chunk.
  const int chunk = 128;
  const int nteams = (n + chunk - 1) / chunk;
  using Policy = Kokkos::TeamPolicy<ExecSpace>;
  using Scratch = Kokkos::View<double*, typename ExecSpace::scratch_memory_space,
                               Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
  Policy policy(nteams, Kokkos::AUTO);
  policy.set_scratch_size(0, Kokkos::PerTeam(Scratch::shmem_size(chunk)));
  Kokkos::parallel_for(
      "team", policy, KOKKOS_LAMBDA(const typename Policy::member_type& t) {
        Scratch s(t.team_scratch(0), chunk);
        const int base = t.league_rank() * chunk;
        Kokkos::parallel_for(Kokkos::TeamThreadRange(t, chunk), [&](const int k) {
          s(k) = (base + k < n) ? x(base + k) : 0.0;
        });
        t.team_barrier();
        double mean = 0;
        Kokkos::parallel_reduce(
            Kokkos::TeamThreadRange(t, chunk), [&](const int k, double& acc) { acc += s(k); },
            mean);
        mean /= chunk;
        Kokkos::parallel_for(Kokkos::TeamThreadRange(t, chunk), [&](const int k) {
          if (base + k < n) y(base + k) *= (1.0 + mean);
        });
      });
  double sum = 0;
  Kokkos::parallel_reduce(
      "dot", Kokkos::RangePolicy<ExecSpace>(0, n),
      KOKKOS_LAMBDA(const int i, double& acc) { acc += x(i) * y(i); }, sum);
  return sum;
}

}  // namespace

int main(int argc, char** argv) {
  int failures = 0;
  Kokkos::initialize(argc, argv);
  {
    std::printf("Default execution space: %s\n", Kokkos::DefaultExecutionSpace::name());
    Kokkos::print_configuration(std::cout, false);
    const int n = 1 << 20;
    const double d = run_kernels<Kokkos::DefaultExecutionSpace>(n);
    const double h = run_kernels<Kokkos::Serial>(n);
    const double rel = std::abs(d - h) / std::abs(h);
    std::printf("dot: device %.17g host %.17g rel.diff %.3e\n", d, h, rel);
    if (!(rel <= 1e-12)) ++failures;

#ifdef KOKKOS_ENABLE_CUDA
    // UVM deep_copy (goes through the patched cudaMemPrefetchAsync).
    {
      Kokkos::View<double*, Kokkos::CudaUVMSpace> u("u", 1 << 16);
      Kokkos::View<double*, Kokkos::CudaSpace> v("v", 1 << 16);
      Kokkos::parallel_for(
          "uvm", Kokkos::RangePolicy<Kokkos::Cuda>(0, 1 << 16),
          KOKKOS_LAMBDA(const int i) { v(i) = 2.0 * i; });
      Kokkos::deep_copy(u, v);
      Kokkos::fence();
      double err = 0;
      for (int i = 0; i < (1 << 16); ++i) err += std::abs(u(i) - 2.0 * i);
      std::printf("UVM deep_copy error: %g\n", err);
      if (err != 0) ++failures;
    }
    // half_t conversions on the device (the patched Kokkos_Cuda_Half.hpp).
    {
      Kokkos::View<double[4], Kokkos::CudaSpace> out("out");
      Kokkos::parallel_for(
          "half", Kokkos::RangePolicy<Kokkos::Cuda>(0, 1), KOKKOS_LAMBDA(const int) {
            using Kokkos::Experimental::half_t;
            half_t a = Kokkos::Experimental::cast_to_half(1.5);
            half_t b = Kokkos::Experimental::cast_to_half(3);
            out(0) = Kokkos::Experimental::cast_from_half<double>(a + b);
            out(1) = Kokkos::Experimental::cast_from_half<float>(a * b);
            out(2) = Kokkos::Experimental::cast_from_half<int>(b);
            out(3) = Kokkos::Experimental::cast_from_half<bool>(a) ? 1.0 : 0.0;
          });
      auto h_out = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), out);
      std::printf("half_t: %g %g %g %g (expect 4.5 4.5 3 1)\n", h_out(0), h_out(1),
                  h_out(2), h_out(3));
      if (h_out(0) != 4.5 || h_out(1) != 4.5 || h_out(2) != 3 || h_out(3) != 1) ++failures;
    }
#endif
  }
  Kokkos::finalize();
  std::printf("kokkos_cuda_smoke: %s\n", failures ? "FAILED" : "OK");
  return failures ? EXIT_FAILURE : EXIT_SUCCESS;
}
