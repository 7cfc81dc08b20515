// h2_gpu_check: the H^2 engine on the GPU against the same engine on the host
// (ARCHITECTURE.md §7).
//
//   frach2_h2_gpu_check [--n-side 256] [--alpha 1.5] [--m 10] [--eta 0.8] [--leaf 64]
//                       [--reps 20] [--host-reps 3] [--tol 1e-12] [--accuracy-tol 1e-5]
//                       [--seed 1] [--compress-eps 1e-5 (0: none)] [--no-host]
//                       [--lanes 1,4,8,16,32] [--leaf-lanes L,...] [--max-vectors 64] [--max-interp-vectors 64]
//                       [--profile] [--lean [--host-la] [--passes P]]
//                       [--bad-input] [--inverse [--expect-u0 V]] [--batched] [Kokkos options]
//
// One binary, four programs chosen by the command line (the GPU scripts carry and run the one
// prebuilt binary), each in a source of its own; what they share (the options, the clock, the
// timed apply, the bandwidth probes) is h2_gpu_check.hpp:
//   (default)       h2_gpu_check_interpolation.cpp  interpolation build, compression, applies:
//                                                   device vs host
//   --lean          h2_gpu_check_lean.cpp           buildCompressedH2Matrix (frach2's build):
//                                                   device vs host
//   --inverse       h2_gpu_check_inverse.cpp        Case 2 steady with the approximate inverse
//   --bad-input     h2_gpu_check_bad_input.cpp      the device's refusals and error reports
//   --batched       h2_gpu_check_batched.cpp        the batched-GEMM apply (cuBLAS) against the
//                                                   Kokkos apply: equality, times, GFLOP/s
// Each describes its program and the options that only it reads.
//
// Defaults: N = 256^2 = 65,536 points on [-1, 1]^2, h = 2/(n_side-1), smoothing length
// s = 2h (ARCHITECTURE.md §4).  Times are wall-clock seconds with Kokkos::fence() around each
// region; apply times are medians over --reps (device) / --host-reps (host) applies after
// one warm-up apply.
#include <Kokkos_Core.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "h2_gpu_check.hpp"

namespace h2_gpu_check {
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
    else if (std::strcmp(argv[i], "--profile") == 0) o.profile = true;
    else if (std::strcmp(argv[i], "--lean") == 0) o.lean = true;
    else if (std::strcmp(argv[i], "--batched") == 0) o.batched = true;
    else if (std::strcmp(argv[i], "--host-la") == 0) o.host_la = true;
    else if (is("--passes")) o.passes = std::atoi(argv[++i]);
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

}  // namespace h2_gpu_check

int main(int argc, char** argv) {
  using namespace h2_gpu_check;
  int failures = 0;
  bool device_only = false;
  Kokkos::initialize(argc, argv);
  {
    const Options o = parse(argc, argv);
    if (o.bad_input || o.inverse || o.lean || o.batched) {
      failures = o.bad_input ? badInputChecks(o) : o.inverse ? inverseCheck(o) : o.lean ? leanCheck(o) : batchedCheck(o);
      Kokkos::finalize();
      return failures == 0 ? 0 : 1;
    }
    failures = interpolationCheck(o);  // (its Views are freed when it returns, before finalize)
    device_only = !o.host;
  }
  Kokkos::finalize();
  std::printf("h2_gpu_check: %s%s\n", failures ? "FAILED" : "OK", device_only ? " (device only)" : "");
  return failures ? EXIT_FAILURE : EXIT_SUCCESS;
}
