// bench_belos_kokkos: Belos CG on FracH2's own Kokkos Views (FracH2_BelosKokkos.hpp), the same source on the host (the Trilinos build: frach2_bench_belos_kokkos) and on the
// GPU (the CUDA engine build with a Teuchos + Belos built from the Trilinos source:
// frach2_belos_gpu_check, scripts/gpu/build-belos.sh).  The vectors, the H2 operator and the
// approximate inverse all live in the default execution space's memory; Belos sees them only
// through the traits.
//
// Case 2 steady (frach2's, benchmarks/inverse.md): particles on the --n-side^2 grid of [-4, 4]^2,
// s = 2h, A = h^2 K compressed to --eps, CG on -A u = -q (q the Gaussian source, from u = 0) to
// --tol or for --iterations (fixed count: the time per iteration at sizes whose solve is long).
// --inverse preconditions with the hyperpower approximate inverse of -A + 1e-4 I built from A's
// copy at 1e-6 (the library's defaults, frach2's "Case 2 steady/Approximate inverse").
//
//   frach2_bench_belos_kokkos [--n-side 161] [--alpha 1.5] [--m 14] [--eps 1e-10] [--inverse]
//                             [--tol 1e-10] [--iterations K] [--expect-u0 V] [Kokkos options]
//
// Prints the phases' times, CG's iterations and time per iteration, u(0) and a SUMMARY line;
// exit 1 if CG misses --tol (without --iterations) or u(0) misses V by more than 1e-6 relative.
#include <Kokkos_Core.hpp>

#include <BelosLinearProblem.hpp>
#include <BelosPseudoBlockCGSolMgr.hpp>
#include <Teuchos_ParameterList.hpp>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

#include "FracH2_BelosKokkos.hpp"
#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_Kernels.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ParticleSet.hpp"

namespace {

#ifdef KOKKOS_ENABLE_CUDA
using Device = Kokkos::Device<Kokkos::Cuda, Kokkos::CudaSpace>;
#else
using Device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
#endif
using Space = Device::memory_space;
using MV = frach2::KokkosMultiVector<Space>;
using OP = frach2::KokkosOperator<Space>;

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Options {
  int n_side = 161;
  double alpha = 1.5;
  int m = 14;
  double eps = 1e-10;
  bool inverse = false;
  double tol = 1e-10;
  int iterations = 0;  // > 0: a fixed count
  double expect_u0 = std::numeric_limits<double>::quiet_NaN();
};

Options parse(int argc, char** argv) {
  Options o;
  auto value = [&](int& i) -> const char* {
    if (i + 1 >= argc) throw std::invalid_argument(std::string(argv[i]) + ": a value is expected after it");
    return argv[++i];
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--n-side") o.n_side = std::atoi(value(i));
    else if (a == "--alpha") o.alpha = std::atof(value(i));
    else if (a == "--m") o.m = std::atoi(value(i));
    else if (a == "--eps") o.eps = std::atof(value(i));
    else if (a == "--inverse") o.inverse = true;
    else if (a == "--tol") o.tol = std::atof(value(i));
    else if (a == "--iterations") o.iterations = std::atoi(value(i));
    else if (a == "--expect-u0") o.expect_u0 = std::atof(value(i));
    else if (a.rfind("--kokkos", 0) == 0) continue;  // Kokkos' own options
    else
      throw std::invalid_argument("unknown option '" + a +
                                  "' (expected --n-side, --alpha, --m, --eps, --inverse, --tol, --iterations, "
                                  "--expect-u0)");
  }
  if (o.n_side < 3) throw std::invalid_argument("--n-side " + std::to_string(o.n_side) + ": expected >= 3");
  if (!(o.eps > 0 && o.eps < 1)) throw std::invalid_argument("--eps: expected a value in (0, 1)");
  if (o.iterations < 0) throw std::invalid_argument("--iterations: expected >= 0");
  return o;
}

int run(const Options& o) {
  const double L = 4.0;
  const frach2::ParticleSet grid = frach2::makeUniformGrid(2, {-L, -L, 0.0}, {L, L, 0.0}, {o.n_side, o.n_side, 1});
  const std::int64_t n = grid.size();
  const double h = grid.spacing, s = 2.0 * h, vol = h * h;
  std::printf("bench_belos_kokkos: %s; Case 2 steady, N = %lld (%d^2 grid on [-4,4]^2), alpha %.3g, s = 2h, m %d, "
              "eps %.1e%s\n",
              Device::execution_space::name(), static_cast<long long>(n), o.n_side, o.alpha, o.m, o.eps,
              o.inverse ? ", approximate inverse" : "");
  const frach2::DDKernel<Space> kernel(2, o.alpha, s);
  frach2::H2Params hp;
  hp.cheb_points = o.m;
  hp.min_gap = 4.0 * s;  // frach2's "Minimum gap" default (in smoothing lengths)
  frach2::CompressionParams cp;
  cp.eps = o.eps;
  cp.print_warning = false;
  double t0 = now();
  auto A = std::make_shared<const frach2::H2Matrix<Device>>(
      frach2::buildCompressedH2Matrix<Device>(grid.coords.data(), n, 2, kernel, hp, cp));
  Kokkos::fence();
  const double t_form = now() - t0;
  std::printf("[belos] operator: %.3f s, %.1f MiB\n", t_form, A->memoryStats().totalBytes() / 1048576.0);

  double t_inv = 0;
  std::shared_ptr<const frach2::H2Matrix<Device>> X;
  if (o.inverse) {
    cp.eps = 1e-6;  // the products' copy (frach2's "Operator tolerance")
    t0 = now();
    const auto Kp = frach2::buildCompressedH2Matrix<Device>(grid.coords.data(), n, 2, kernel, hp, cp);
    frach2::HyperpowerParams ip;
    X = std::make_shared<const frach2::H2Matrix<Device>>(frach2::hyperpowerInverse<Device>(Kp, -vol, ip));
    Kokkos::fence();
    t_inv = now() - t0;
    std::printf("[belos] approximate inverse (with its 1e-6 copy of A): %.3f s, %.1f MiB\n", t_inv,
                X->memoryStats().totalBytes() / 1048576.0);
  }

  auto negA = Teuchos::rcp(new frach2::KokkosFunctionOperator<Space>(
      [A, vol](const OP::const_view_type& in, const OP::view_type& out) { A->apply(in, out, -vol, 0.0); }));
  auto b = Teuchos::rcp(new MV(n, 1)), u = Teuchos::rcp(new MV(n, 1));
  {
    auto bh = Kokkos::create_mirror_view(b->view());
    for (std::int64_t i = 0; i < n; ++i) bh(i, 0) = -frach2::case2Source(2, std::hypot(grid.coords[2 * i], grid.coords[2 * i + 1]));
    Kokkos::deep_copy(b->view(), bh);
  }
  auto problem = Teuchos::rcp(new Belos::LinearProblem<double, MV, OP>(negA, u, b));
  if (X)
    problem->setRightPrec(Teuchos::rcp(new frach2::KokkosFunctionOperator<Space>(
        [X](const OP::const_view_type& in, const OP::view_type& out) { X->apply(in, out); })));
  if (!problem->setProblem()) throw std::runtime_error("Belos::LinearProblem::setProblem failed");
  auto params = Teuchos::rcp(new Teuchos::ParameterList);
  params->set("Convergence Tolerance", o.iterations > 0 ? 1e-300 : o.tol);
  params->set("Maximum Iterations", o.iterations > 0 ? o.iterations : 20000);
  params->set("Verbosity", static_cast<int>(Belos::Errors + Belos::Warnings));
  Belos::PseudoBlockCGSolMgr<double, MV, OP> solver(problem, params);
  Kokkos::fence();
  t0 = now();
  const Belos::ReturnType ret = solver.solve();
  Kokkos::fence();
  const double t_cg = now() - t0;
  frach2::checkDeviceErrors("bench_belos_kokkos: Belos CG");
  const int its = solver.getNumIters();
  const double achieved = solver.achievedTol();
  auto uh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), u->view());
  const std::int64_t origin = std::int64_t(o.n_side / 2) * o.n_side + o.n_side / 2;
  const double u0 = uh(origin, 0);
  std::printf("[belos] CG (Belos PseudoBlockCG): %d iterations, achieved %.3e, %.3f s (%.3f ms per iteration), "
              "u(0) = %.10f\n",
              its, achieved, t_cg, 1e3 * t_cg / std::max(1, its), u0);
  int failures = 0;
  if (o.iterations == 0 && ret != Belos::Converged) {
    std::printf("[belos] FAIL: CG did not reach %.1e\n", o.tol);
    ++failures;
  }
  if (std::isfinite(o.expect_u0)) {
    const double rel = std::abs(u0 - o.expect_u0) / std::abs(o.expect_u0);
    std::printf("[belos] u(0) against %.10f: %.3g relative: %s\n", o.expect_u0, rel, rel <= 1e-6 ? "OK" : "FAIL");
    if (!(rel <= 1e-6)) ++failures;
  }
  std::printf("\nSUMMARY belos %s N %lld | operator %.1e %.3f s | inverse %.3f s | CG %d iterations %.3f s "
              "(%.3f ms each) | u(0) %.10f\n",
              Device::execution_space::name(), static_cast<long long>(n), o.eps, t_form, t_inv, its, t_cg,
              1e3 * t_cg / std::max(1, its), u0);
  std::printf("bench_belos_kokkos: %s\n", failures == 0 ? "OK" : "FAILED");
  return failures;
}

}  // namespace

int main(int argc, char** argv) {
  int failures = 1;
  Kokkos::initialize(argc, argv);
  try {
    failures = run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_belos_kokkos: %s\n", e.what());
  }
  Kokkos::finalize();
  return failures == 0 ? 0 : 1;
}
