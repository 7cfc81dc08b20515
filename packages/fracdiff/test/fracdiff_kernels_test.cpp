// Tests of the kernels: the DD kernel (table and reference evaluator) against the mpmath
// references, against independent evaluations (GSL, a dimension-raising identity, the dense
// Case 2 reference solution), and the simple kernels' properties and parameter checks.
#include "FracH2_Kernels.hpp"
#include "FracH2_ParticleSet.hpp"
#include "fracdiff_test_utils.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef FRACH2_HAVE_GSL
#include <gsl/gsl_errno.h>
#include <gsl/gsl_sf_hyperg.h>
#endif

namespace {

using frach2::DDKernel;
using frach2::ddKernelG_reference;
using fracdiff_test::readReferenceCsv;

/// Kokkos must be initialised for the DD table's View.
class KokkosEnvironment : public ::testing::Environment {
 public:
  void SetUp() override { Kokkos::initialize(); }
  void TearDown() override { Kokkos::finalize(); }
};
const auto* const kKokkosEnv = ::testing::AddGlobalTestEnvironment(new KokkosEnvironment);

/// The sign change r0 of G (bisection on the reference evaluator).
double signChange(int d, double alpha) {
  double lo = 0.3, hi = 3.0;
  EXPECT_LT(ddKernelG_reference(d, alpha, lo), 0);
  EXPECT_GT(ddKernelG_reference(d, alpha, hi), 0);
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (ddKernelG_reference(d, alpha, mid) < 0 ? lo : hi) = mid;
  }
  return lo;
}

/// The brief's accuracy criterion: relative relTol away from the sign change, absolute
/// absTol |G(0)| within 0.15 of it (where relative error is meaningless).
::testing::AssertionResult closeToG(double value, double ref, double r, double r0, double g0, double relTol,
                                    double absTol) {
  const double err = std::fabs(value - ref);
  const bool nearRoot = std::fabs(r - r0) < 0.15;
  const bool ok = nearRoot ? err <= absTol * std::fabs(g0) : err <= relTol * std::fabs(ref);
  if (ok) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "r = " << r << ": value " << value << " ref " << ref << " err " << err
                                       << (nearRoot ? " (abs/|G0| " : " (rel ")
                                       << (nearRoot ? err / std::fabs(g0) : err / std::fabs(ref)) << ")";
}

// --- DD kernel against the mpmath references --------------------------------------------------

TEST(DDKernel, TableAndReferenceMatchMpmathG) {
  const auto rows = readReferenceCsv("kernel_G_reference.csv");  // alpha, r, G (d = 2)
  ASSERT_GE(rows.size(), 80u);
  double maxRel[3] = {0, 0, 0};
  int idx = 0;
  for (double alpha : {1.1, 1.5, 1.9}) {
    const DDKernel<> kernel(2, alpha, 1.0);
    const double r0 = signChange(2, alpha), g0 = ddKernelG_reference(2, alpha, 0.0);
    int n = 0;
    for (const auto& row : rows) {
      if (row[0] != alpha) continue;
      ++n;
      const double r = row[1], ref = row[2];
      EXPECT_TRUE(closeToG(kernel.G(r), ref, r, r0, g0, 2e-15, 2e-16)) << "table, alpha " << alpha;
      EXPECT_TRUE(closeToG(ddKernelG_reference(2, alpha, r), ref, r, r0, g0, 2e-15, 2e-16))
          << "reference, alpha " << alpha;
      if (std::fabs(r - r0) >= 0.15) maxRel[idx] = std::max(maxRel[idx], std::fabs(kernel.G(r) - ref) / std::fabs(ref));
    }
    EXPECT_GE(n, 25) << "alpha " << alpha;
    ++idx;
  }
  std::printf("max relative error of the table vs kernel_G_reference.csv: alpha 1.1: %.2e, 1.5: %.2e, 1.9: %.2e\n",
              maxRel[0], maxRel[1], maxRel[2]);
}

TEST(DDKernel, SignChangeMatchesDesign) {
  EXPECT_NEAR(signChange(2, 1.1), 1.2210, 5e-5);
  EXPECT_NEAR(signChange(2, 1.5), 1.1050, 5e-5);
  EXPECT_NEAR(signChange(2, 1.9), 1.0185, 5e-5);
}

TEST(DDKernel, KummerEvaluatorMatchesMpmath1F1) {
  const auto rows = readReferenceCsv("kernel_1F1_reference.csv");  // alpha, a, b, x, M(a;b;-x)
  ASSERT_GE(rows.size(), 80u);
  for (const auto& row : rows) {
    const double alpha = row[0], a = row[1], b = row[2], x = row[3], ref = row[4];
    const double v = frach2::kummerM_negative_reference(a, b, x);
    // M changes sign at x0 = r0^2: absolute error there, relative elsewhere.
    const double r0 = signChange(2, alpha);
    if (std::fabs(std::sqrt(x) - r0) < 0.15)
      EXPECT_LE(std::fabs(v - ref), 2e-16) << "alpha " << alpha << " x " << x;
    else
      EXPECT_LE(std::fabs(v - ref), 2e-15 * std::fabs(ref)) << "alpha " << alpha << " x " << x;
  }
}

// --- the table against the series evaluator, all dimensions -----------------------------------

TEST(DDKernel, TableMatchesSeriesEvaluatorAllDimensions) {
  std::mt19937_64 rng(2024);
  for (int d = 1; d <= 3; ++d) {
    for (double alpha : {0.3, 0.9, 1.1, 1.5, 1.9, 1.99}) {
      const DDKernel<> kernel(d, alpha, 1.0);
      const double r0 = signChange(d, alpha), g0 = ddKernelG_reference(d, alpha, 0.0);
      EXPECT_LT(g0, 0);
      std::uniform_real_distribution<double> table(0, 8.0), tail(8.0, 40.0), far(40.0, 1e4);
      int failures = 0;
      for (int i = 0; i < 30000 && failures < 5; ++i) {
        const double r = i % 3 == 0 ? table(rng) : i % 3 == 1 ? tail(rng) : (i % 30 == 2 ? far(rng) : table(rng));
        const double ref = ddKernelG_reference(d, alpha, r);
        const auto ok = closeToG(kernel.G(r), ref, r, r0, g0, 2e-15, 2e-16);
        if (!ok) ++failures;
        EXPECT_TRUE(ok) << "d " << d << " alpha " << alpha;
      }
      // Both sides of the table/asymptotic switch at r = 8 and the piece boundaries.
      for (double r : {0.0, 1.0, 2.0, std::sqrt(63.0), std::nextafter(8.0, 0.0), 8.0, std::nextafter(8.0, 9.0)})
        EXPECT_TRUE(closeToG(kernel.G(r), ddKernelG_reference(d, alpha, r), r, r0, g0, 2e-15, 2e-16))
            << "d " << d << " alpha " << alpha;
    }
  }
}

TEST(DDKernel, AsymptoticSeriesMatchesReference) {
  // The series the kernel uses beyond the table (x >= 2^22), checked from x = 64 on.
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {0.5, 1.1, 1.5, 1.9}) {
      const DDKernel<> kernel(d, alpha, 1.0);
      for (double r = 8.0; r < 1e5; r *= 1.07) {
        const double ref = ddKernelG_reference(d, alpha, r);
        EXPECT_NEAR(kernel.asymptotic(r * r), ref, 2e-15 * ref) << "d " << d << " alpha " << alpha << " r " << r;
      }
    }
}

TEST(DDKernel, TailSignAndDecay) {
  // G > 0 beyond the sign change with G ~ g r^-(d+alpha).
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {1.1, 1.5, 1.9}) {
      const DDKernel<> kernel(d, alpha, 1.0);
      const double g100 = kernel.G(100.0), g1000 = kernel.G(1000.0);
      EXPECT_GT(g100, 0);
      EXPECT_NEAR(std::log(g100 / g1000) / std::log(10.0), d + alpha, 1e-3);
      EXPECT_EQ(kernel.G(std::numeric_limits<double>::infinity()), 0.0);
      EXPECT_TRUE(std::isnan(kernel.G(std::nan(""))));
    }
}

// --- independent checks -------------------------------------------------------------------------

TEST(DDKernel, DimensionRaisingIdentity) {
  // G is the fractional Laplacian of pi^(-d/2) exp(-r^2); the radial operator
  // f -> -(1/(2 pi r)) f' maps the d-dimensional Gaussian to the (d+2)-dimensional one and
  // commutes with the fractional Laplacian, so G_3(r) = -(1/(2 pi r)) G_1'(r).  Checked with a
  // 6th-order central difference of the d = 1 table: independent of how M is evaluated.
  for (double alpha : {1.1, 1.5, 1.9}) {
    const DDKernel<> g1(1, alpha, 1.0), g3(3, alpha, 1.0);
    const double g0 = std::fabs(g3.G(0));
    for (double r = 0.2; r < 9.0; r += 0.1) {
      const double h = 1e-3;
      const double deriv = (45 * (g1.G(r + h) - g1.G(r - h)) - 9 * (g1.G(r + 2 * h) - g1.G(r - 2 * h)) +
                            (g1.G(r + 3 * h) - g1.G(r - 3 * h))) /
                           (60 * h);
      const double expect = -deriv / (2 * M_PI * r);
      EXPECT_NEAR(g3.G(r), expect, 1e-10 * std::max(std::fabs(g3.G(r)), 1e-3 * g0)) << "alpha " << alpha << " r " << r;
    }
  }
}

#ifdef FRACH2_HAVE_GSL
TEST(DDKernel, AgreesWithGslHypergeometric) {
  // GSL's 1F1 loses ~3 digits for 1.5 < r < 10 (ARCHITECTURE.md §4): an independent check at 1e-11.
  gsl_set_error_handler_off();
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {1.1, 1.5, 1.9}) {
      const DDKernel<> kernel(d, alpha, 1.0);
      const double a = 0.5 * (alpha + d), b = 0.5 * d;
      const double pref = -std::pow(2.0, alpha) * std::tgamma(a) / (std::pow(M_PI, 0.5 * d) * std::tgamma(b));
      const double g0 = std::fabs(pref);
      for (double r = 0.0; r < 8.0; r += 0.05) {
        const double gsl = pref * gsl_sf_hyperg_1F1(a, b, -r * r);
        EXPECT_NEAR(kernel.G(r), gsl, 1e-11 * std::max(std::fabs(gsl), 1e-2 * g0)) << "d " << d << " alpha " << alpha
                                                                                  << " r " << r;
      }
    }
}
#endif

TEST(DDKernel, DenseCase2SteadySolutionMatchesReference) {
  // End to end with the particle grid: the dense DD matrix on the nodal 41x41 grid of (-4,4)^2
  // (s = 2h, V = h^2), solved for A u = q, q = exp(-|x|^2/2)/(2 pi); u at the origin is in
  // case2_dense_summary.csv.  -A must be SPD (the Cholesky factorisation must succeed).
  const auto rows = readReferenceCsv("case2_dense_summary.csv");  // grid,alpha,Nx,h,sigma,u_origin,...
  int checked = 0;
  for (const auto& row : rows) {
    if (row[1] != 1.5 || row[2] != 41 || row[3] != 0.2) continue;  // the nodal row (cell rows: h = 8/41)
    const auto ps = frach2::makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {41, 41, 0});
    ASSERT_NEAR(ps.spacing, row[3], 1e-15);
    const double s = 2 * ps.spacing;
    ASSERT_NEAR(s, row[4], 1e-15);
    const DDKernel<> kernel(2, 1.5, s);
    const Eigen::Index n = ps.size();
    Eigen::MatrixXd A(n, n);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index j = 0; j < n; ++j)
        A(i, j) = kernel(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
    Eigen::VectorXd q(n);
    Eigen::Index origin = -1;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double x = ps.coords[2 * i], y = ps.coords[2 * i + 1];
      q[i] = std::exp(-(x * x + y * y) / 2) / (2 * M_PI);
      if (x == 0 && y == 0) origin = i;
    }
    ASSERT_GE(origin, 0) << "the 41x41 nodal grid has a node at the origin";
    const Eigen::LLT<Eigen::MatrixXd> llt(-A);
    ASSERT_EQ(llt.info(), Eigen::Success) << "-A is not positive definite";
    const Eigen::VectorXd u = -llt.solve(q);
    // cond(A) ~ 3e6: the solve is good to ~1e-10.
    EXPECT_NEAR(u[origin], row[5], 1e-8 * std::fabs(row[5]));
    ++checked;
  }
  EXPECT_EQ(checked, 1);
}

// --- kernel call, symmetry, device-style use ------------------------------------------------------

TEST(DDKernel, OperatorScalesBySmoothingLength) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int d = 1; d <= 3; ++d) {
    const double s = 0.3, alpha = 1.5;
    const DDKernel<> kernel(d, alpha, s);
    EXPECT_EQ(kernel.dim(), d);
    EXPECT_EQ(kernel.alpha(), alpha);
    EXPECT_EQ(kernel.smoothingLength(), s);
    for (int i = 0; i < 200; ++i) {
      double x[3], y[3], r2 = 0;
      for (int k = 0; k < d; ++k) {
        x[k] = U(rng);
        y[k] = U(rng);
        r2 += (x[k] - y[k]) * (x[k] - y[k]);
      }
      const double expect = std::pow(s, -alpha - d) * ddKernelG_reference(d, alpha, std::sqrt(r2) / s);
      EXPECT_NEAR(kernel(x, y), expect, 1e-14 * std::pow(s, -alpha - d) * std::fabs(kernel.G(0)));
      EXPECT_EQ(kernel(x, y), kernel(y, x));  // exactly symmetric
    }
  }
}

// Kokkos lambdas live in free functions: nvcc rejects extended lambdas inside a private member
// function, which is what a TEST body is.

/// sum_i k((0.01 i, 0), 0) through a Kokkos reduction on the host execution space.
double reduceOnHost(const DDKernel<>& kernel, int n) {
  double sum = 0;
  Kokkos::parallel_reduce(
      "fracdiff_test_dd_host", Kokkos::RangePolicy<Kokkos::DefaultHostExecutionSpace>(0, n),
      KOKKOS_LAMBDA(int i, double& acc) {
        const double x[2] = {0.01 * i, 0.0}, y[2] = {0.0, 0.0};
        acc += kernel(x, y);
      },
      sum);
  return sum;
}

/// G(r_i) evaluated in the default execution space (the GPU in a CUDA build), copied back.
std::vector<double> evaluateInDefaultSpace(int d, double alpha, const std::vector<double>& r) {
  using Space = Kokkos::DefaultExecutionSpace;
  const DDKernel<Space::memory_space> kernel(d, alpha, 1.0);
  const int n = static_cast<int>(r.size());
  Kokkos::View<double*, Space::memory_space> rv("r", n), gv("g", n);
  auto rh = Kokkos::create_mirror_view(rv);
  for (int i = 0; i < n; ++i) rh(i) = r[i];
  Kokkos::deep_copy(rv, rh);
  Kokkos::parallel_for(
      "fracdiff_test_dd_device", Kokkos::RangePolicy<Space>(0, n),
      KOKKOS_LAMBDA(int i) { gv(i) = kernel.G(rv(i)); });
  auto gh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), gv);
  return std::vector<double>(gh.data(), gh.data() + n);
}

TEST(DDKernel, UsableByValueInKokkosParallelKernels) {
  const DDKernel<> kernel(2, 1.5, 0.5);
  const int n = 1000;
  double expect = 0;
  for (int i = 0; i < n; ++i) {
    const double x[2] = {0.01 * i, 0.0}, y[2] = {0.0, 0.0};
    expect += kernel(x, y);
  }
  EXPECT_DOUBLE_EQ(reduceOnHost(kernel, n), expect);
  static_assert(DDKernel<>::is_symmetric, "DD kernel is symmetric");
}

TEST(DDKernel, DefaultExecutionSpaceMatchesReference) {
  // On a GPU build this runs the table and the asymptotic series in device code (CUDA's pow,
  // sqrt); the accuracy criterion is the same.
  std::vector<double> r;
  for (double x = 0; x < 30; x += 0.0137) r.push_back(x);
  for (double x = 30; x < 1e4; x *= 1.1) r.push_back(x);
  for (int d = 1; d <= 3; ++d)
    for (double alpha : {1.1, 1.5, 1.9}) {
      const auto g = evaluateInDefaultSpace(d, alpha, r);
      const double r0 = signChange(d, alpha), g0 = ddKernelG_reference(d, alpha, 0.0);
      for (std::size_t i = 0; i < r.size(); ++i)
        EXPECT_TRUE(closeToG(g[i], ddKernelG_reference(d, alpha, r[i]), r[i], r0, g0, 2e-15, 2e-16))
            << "d " << d << " alpha " << alpha << " in " << Kokkos::DefaultExecutionSpace::name();
    }
}

TEST(DDKernel, RejectsBadParameters) {
  const auto message = [](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([] { DDKernel<>(2, 2.5, 1.0); }).find("alpha = 2.5 is outside (0, 2)"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, 0.0, 1.0); }).find("alpha = 0 is outside (0, 2)"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, 2.0, 1.0); }).find("alpha = 2 is outside"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, std::nan(""), 1.0); }).find("alpha = nan"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(4, 1.5, 1.0); }).find("dim = 4 is not 1, 2 or 3"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(0, 1.5, 1.0); }).find("dim = 0"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, 1.5, 0.0); }).find("smoothing_length = 0 must be positive"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, 1.5, -1.0); }).find("smoothing_length = -1"), std::string::npos);
  EXPECT_NE(message([] { DDKernel<>(2, 1.5, INFINITY); }).find("smoothing_length = inf"), std::string::npos);
  EXPECT_THROW(ddKernelG_reference(2, 3.0, 1.0), std::invalid_argument);
  EXPECT_THROW(frach2::kummerM_negative_reference(1.0, 1.0, -1.0), std::invalid_argument);
}

// --- the simple kernels ----------------------------------------------------------------------------

template <class K>
void checkSymmetricPositive(const K& k, int d, double atZero) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> U(-3, 3);
  static_assert(K::is_symmetric, "symmetric");
  EXPECT_EQ(k.dim(), d);
  for (int i = 0; i < 500; ++i) {
    double x[3], y[3];
    for (int j = 0; j < d; ++j) {
      x[j] = U(rng);
      y[j] = U(rng);
    }
    EXPECT_EQ(k(x, y), k(y, x));
    EXPECT_GT(k(x, y), 0);
    EXPECT_LE(k(x, y), atZero);
    EXPECT_DOUBLE_EQ(k(x, x), atZero);
  }
}

TEST(SimpleKernels, ValuesSymmetryPositivity) {
  for (int d = 1; d <= 3; ++d) {
    const frach2::GaussianKernel g(d, 0.7);
    const frach2::ExponentialKernel e(d, 0.7);
    const frach2::InversePowerKernel p(d, 1.5, 0.2);
    checkSymmetricPositive(g, d, 1.0);
    checkSymmetricPositive(e, d, 1.0);
    checkSymmetricPositive(p, d, std::pow(0.2, -1.5));
    const double x[3] = {0.3, 0.3, 0.3}, y[3] = {0.0, 0.0, 0.0};
    const double r2 = 0.09 * d;
    EXPECT_DOUBLE_EQ(g(x, y), std::exp(-r2 / 0.49));
    EXPECT_DOUBLE_EQ(e(x, y), std::exp(-std::sqrt(r2) / 0.7));
    EXPECT_DOUBLE_EQ(p(x, y), std::pow(r2 + 0.04, -0.75));
  }
  // Positive definiteness of the Gaussian Gram matrix on a small grid (smallest eigenvalue > 0).
  const auto ps = frach2::makeUniformGrid(2, {0, 0, 0}, {1, 1, 0}, {6, 6, 0});
  const frach2::GaussianKernel g(2, 0.3);
  Eigen::MatrixXd K(ps.size(), ps.size());
  for (Eigen::Index i = 0; i < K.rows(); ++i)
    for (Eigen::Index j = 0; j < K.cols(); ++j) K(i, j) = g(&ps.coords[2 * i], &ps.coords[2 * j]);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(K, Eigen::EigenvaluesOnly);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0);
}

TEST(SimpleKernels, RejectBadParameters) {
  EXPECT_THROW(frach2::GaussianKernel(0, 1.0), std::invalid_argument);
  EXPECT_THROW(frach2::GaussianKernel(2, 0.0), std::invalid_argument);
  EXPECT_THROW(frach2::ExponentialKernel(2, -1.0), std::invalid_argument);
  EXPECT_THROW(frach2::ExponentialKernel(2, std::nan("")), std::invalid_argument);
  EXPECT_THROW(frach2::InversePowerKernel(2, 1.0, 0.0), std::invalid_argument);
  EXPECT_THROW(frach2::InversePowerKernel(2, -1.0, 0.1), std::invalid_argument);
  try {
    frach2::InversePowerKernel(2, 1.0, -0.5);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("softening = -0.5 must be positive and finite"), std::string::npos)
        << e.what();
  }
}

}  // namespace
