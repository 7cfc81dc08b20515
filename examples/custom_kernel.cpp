// Example: the H2 operator of your own kernel on your own points, solved with Belos Block GMRES.
//
// FracH2 is not only the fractional Laplacian: any kernel k(x, y) that is smooth away from
// x = y compresses the same way.  Here it is a Matern-3/2 covariance with a nugget (the
// covariance matrix of Gaussian-process regression),
//
//   k(x, y) = (1 + sqrt(3) r / l) exp(-sqrt(3) r / l) + lambda [x = y],   r = |x - y|,
//
// on 3,000 scattered points read from a CSV file (x,y per line).  We build its H2 operator with
// frach2::createKernelOperator (the same factory the fractional system uses), check it against
// the dense product on sampled rows (direct sums of the kernel), and solve K X = B for four
// right-hand sides at once with Belos' Block GMRES.  The solution is checked the same way: the
// residual B - K X on sampled rows, by direct sums, not by the H2 operator, relative to |K| |X|
// (the backward error, which the solver's tolerance and the operator's error bound).  Exit code 0 only if
// both checks pass.
//
//   custom_kernel [points.csv] [l] [lambda]      (defaults examples/data/scattered_points.csv 0.1 0.1)
#include <FracH2_BelosSolve.hpp>
#include <FracH2_KernelOperator.hpp>
#include <FracH2_ParticleSet.hpp>

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <cmath>
#include <iostream>
#include <random>
#include <string>
#include <vector>

// 1. The kernel: a small copyable struct (FracH2_Kernels.hpp describes the concept).  It is
//    called from Kokkos kernels, so it holds plain numbers and its call is KOKKOS_INLINE_FUNCTION.
struct MaternKernel {
  double l, lambda;
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    const double dx = x[0] - y[0], dy = x[1] - y[1];
    const double r2 = dx * dx + dy * dy;
    if (r2 == 0) return 1.0 + lambda;  // the diagonal: the nugget (points are distinct)
    const double a = 1.7320508075688772 * sqrt(r2) / l;
    return (1.0 + a) * exp(-a);
  }
  static constexpr bool is_symmetric = true;              // k(x, y) = k(y, x): stores each pair once
  static constexpr bool is_translation_invariant = true;  // k depends on x - y alone
};

int main(int argc, char** argv) {
  Tpetra::ScopeGuard guard(&argc, &argv);
  int status = 0;
  try {
    using namespace frach2;
    auto comm = Tpetra::getDefaultComm();
    const bool root = comm->getRank() == 0;
    const std::string path = argc > 1 ? argv[1] : "examples/data/scattered_points.csv";
    const MaternKernel kernel{argc > 2 ? std::stod(argv[2]) : 0.1, argc > 3 ? std::stod(argv[3]) : 0.1};
    if (!(kernel.l > 0) || !(kernel.lambda > 0))
      throw std::invalid_argument("l and lambda must be positive");

    // 2. The points (every rank reads them; volume 1 each, so A = K), and a map of their rows.
    const ParticleSet points = readParticleCsv(path, 2, 1.0);
    const long long n = points.size();
    auto map = Teuchos::rcp(new map_type(n, 0, comm));

    // 3. The H2 operator, compressed to 1e-8.  "Minimum gap" is in units of the length scale we
    //    pass (l); the DD kernel needs 4 smoothing lengths, a smooth kernel like this one none.
    Teuchos::ParameterList h2;
    h2.set("Compression tolerance", 1e-8);
    h2.set("Minimum gap", 0.0);
    const KernelOperator K = createKernelOperator(map, points, kernel, kernel.l, h2);
    for (const auto& w : K.warnings)
      if (root) std::cout << "warning: " << w << "\n";
    if (root)
      std::cout << "Matern-3/2 kernel (l = " << kernel.l << ", lambda = " << kernel.lambda << ") on " << n
                << " points from " << path << ":\nH2 operator in " << K.seconds << " s, "
                << K.A->part().memoryStats().totalBytes() / 1e6 << " MB (dense: " << 8e-6 * n * n
                << " MB), measured error " << K.sampledError << "\n";

    // 4. Four right-hand sides, and the direct sums the checks use: row i of K times a vector.
    const int nrhs = 4;
    auto B = Teuchos::rcp(new multivector_type(map, nrhs));
    B->randomize();
    auto gathered = [&](const multivector_type& V) {  // every rank: all n x nrhs entries
      std::vector<double> local(static_cast<std::size_t>(n) * nrhs, 0.0), all(local.size());
      auto v = V.getLocalViewHost(Tpetra::Access::ReadOnly);
      for (std::size_t i = 0; i < map->getNodeNumElements(); ++i)
        for (int c = 0; c < nrhs; ++c) local[map->getGlobalElement(i) * nrhs + c] = v(i, c);
      Teuchos::reduceAll(*comm, Teuchos::REDUCE_SUM, static_cast<int>(local.size()), local.data(), all.data());
      return all;
    };
    std::mt19937 rng(42);
    std::vector<long long> rows(64);
    for (auto& r : rows) r = std::uniform_int_distribution<long long>(0, n - 1)(rng);
    // max over the sampled rows of |sum_j k(x_i, x_j) v_j - w_i|, relative to max |sum_j k v_j|
    // (the product's error) or, backward = true, to max sum_j |k(x_i, x_j) v_j| (the residual's
    // backward error: what the solver's tolerance and the operator's error bound).
    auto relativeRowError = [&](const std::vector<double>& v, const std::vector<double>& w, bool backward) {
      double err = 0, ref = 0;
      for (long long i : rows)
        for (int c = 0; c < nrhs; ++c) {
          double sum = 0, abs = 0;
          for (long long j = 0; j < n; ++j) {
            const double t = kernel(&points.coords[2 * i], &points.coords[2 * j]) * v[j * nrhs + c];
            sum += t;
            abs += std::fabs(t);
          }
          err = std::max(err, std::fabs(sum - w[i * nrhs + c]));
          ref = std::max(ref, backward ? abs : std::fabs(sum));
        }
      return err / ref;
    };

    // 5. Check the operator: K B by H2 against direct sums on 64 rows.
    auto KB = Teuchos::rcp(new multivector_type(map, nrhs));
    K.A->apply(*B, *KB);
    const double applyError = relativeRowError(gathered(*B), gathered(*KB), false);

    // 6. Solve K X = B with Block GMRES (all four columns in one Krylov block).
    Teuchos::ParameterList belos;
    belos.set("Block Size", nrhs);
    belos.set("Num Blocks", 200);
    belos.set("Maximum Iterations", 2000);
    belos.set("Convergence Tolerance", 1e-8);
    auto X = Teuchos::rcp(new multivector_type(map, nrhs));
    const SolveResult solve = solveWithBelos(K.A, Teuchos::null, B, X, "Block GMRES", belos);

    // 7. Check the solution by direct sums: K X = B on the sampled rows.
    const double residual = relativeRowError(gathered(*X), gathered(*B), true);
    const bool ok = applyError <= 1e-7 && solve.converged && residual <= 1e-7;
    if (root)
      std::cout << "H2 product against direct sums on 64 rows: " << applyError << " (expected <= 1e-7)\n"
                << "Block GMRES, " << nrhs << " right-hand sides: " << (solve.converged ? "converged" : "did NOT converge")
                << " in " << solve.iterations << " iterations\n"
                << "residual |B - K X| / (|K| |X|) by direct sums on 64 rows: " << residual << " (expected <= 1e-7)\n"
                << (ok ? "custom_kernel: passed\n" : "custom_kernel: FAILED\n");
    status = ok ? 0 : 1;
  } catch (const std::exception& e) {
    std::cerr << "custom_kernel: error: " << e.what() << "\n";
    status = 1;
  }
  return status;
}
