// createKernelOperator (FracH2_KernelOperator.hpp), the one factory of H2 operators: a user's
// own kernel against the dense product (Eigen), automatic m where a tolerance is missed, bad
// input named; shiftedOperator against its definition.  Runs on 1 and 2 ranks.
#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_FractionalSystem.hpp"
#include "FracH2_KernelOperator.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Eigen/Dense>
#include <Teuchos_CommHelpers.hpp>
#include <Teuchos_FancyOStream.hpp>
#include <Teuchos_TimeMonitor.hpp>
#include <Tpetra_Core.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <type_traits>

namespace {
using namespace frach2;

// A kernel the library does not know: 1 / (1 + |x - y|^2 / l^2), a Cauchy kernel, with a
// position-dependent weight so that it is neither translation-invariant nor symmetric.
struct WeightedCauchyKernel {
  double l;
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    const double dx = x[0] - y[0], dy = x[1] - y[1];
    return (1.0 + 0.5 * x[0]) / (1.0 + (dx * dx + dy * dy) / (l * l));
  }
};
struct WrongDimensionKernel {
  KOKKOS_INLINE_FUNCTION int dim() const { return 3; }
  KOKKOS_INLINE_FUNCTION double operator()(const double*, const double*) const { return 1.0; }
};

ParticleSet randomCloud(int n, unsigned seed) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ParticleSet ps;
  ps.dim = 2;
  for (int i = 0; i < n; ++i) {
    ps.coords.push_back(u(g));
    ps.coords.push_back(u(g) * u(g));  // denser near y = 0
    ps.volumes.push_back(0.5 + u(g));  // non-uniform volumes: A = K diag(V)
  }
  ps.spacing = 1.0 / std::sqrt(double(n));
  return ps;
}

// Y = A X for a global dense A (rows of this rank's map).
void denseApply(const Eigen::MatrixXd& A, const multivector_type& X, multivector_type& Y) {
  const auto& map = *X.getMap();
  const int nv = static_cast<int>(X.getNumVectors());
  const auto n = static_cast<int>(A.rows());
  Eigen::MatrixXd local = Eigen::MatrixXd::Zero(n, nv), all(n, nv);
  auto x = X.getLocalViewHost(Tpetra::Access::ReadOnly);
  for (std::size_t i = 0; i < map.getNodeNumElements(); ++i)
    for (int c = 0; c < nv; ++c) local(map.getGlobalElement(i), c) = x(i, c);
  Teuchos::reduceAll(*map.getComm(), Teuchos::REDUCE_SUM, n * nv, local.data(), all.data());
  const Eigen::MatrixXd AX = A * all;
  auto y = Y.getLocalViewHost(Tpetra::Access::OverwriteAll);
  for (std::size_t i = 0; i < map.getNodeNumElements(); ++i)
    for (int c = 0; c < nv; ++c) y(i, c) = AX(map.getGlobalElement(i), c);
}

double relativeDifference(const multivector_type& A, const multivector_type& B) {
  multivector_type d(A, Teuchos::Copy);
  d.update(-1.0, B, 1.0);
  Teuchos::Array<double> nd(A.getNumVectors()), nb(A.getNumVectors());
  d.normInf(nd());
  B.normInf(nb());
  double r = 0;
  for (std::size_t c = 0; c < nd.size(); ++c) r = std::max(r, nd[c] / nb[c]);
  return r;
}

TEST(KernelOperator, AUsersKernelAppliesLikeTheDenseProduct) {
  const ParticleSet ps = randomCloud(700, 3);
  const WeightedCauchyKernel kernel{0.05};
  auto map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  Eigen::MatrixXd A(ps.size(), ps.size());
  for (std::int64_t i = 0; i < ps.size(); ++i)
    for (std::int64_t j = 0; j < ps.size(); ++j) A(i, j) = kernel(&ps.coords[2 * i], &ps.coords[2 * j]) * ps.volumes[j];
  for (const double eps : {0.0, 1e-8}) {
    Teuchos::ParameterList h2;
    h2.set("Leaf size", 32);
    h2.set("Compression tolerance", eps);
    const KernelOperator op = createKernelOperator(map, ps, kernel, kernel.l, h2);
    ASSERT_FALSE(op.A.is_null());
    EXPECT_EQ(op.compressed, eps > 0);
    EXPECT_EQ(op.chebyshevPoints, 10);
    multivector_type X(map, 3), Y(map, 3), Yd(map, 3);
    X.randomize();
    op.A->apply(X, Y);
    denseApply(A, X, Yd);
    const double err = relativeDifference(Y, Yd);
    EXPECT_LT(err, eps > 0 ? 1e-7 : 1e-6) << "eps " << eps;
    EXPECT_GT(op.sampledError, 0.0);
    EXPECT_LT(op.sampledError, eps > 0 ? 2 * eps : 1e-5);
  }
}

TEST(KernelOperator, AutomaticMRebuildsWhereTheToleranceIsMissed) {
  const ParticleSet ps = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {31, 31, 1});
  const double s = 2 * ps.spacing;
  const DDKernel<> kernel(2, 1.5, s);
  auto map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  Teuchos::ParameterList h2;
  h2.set("Chebyshev points per dimension", 3);
  h2.set("Compression tolerance", 1e-6);
  const KernelOperator fixed = createKernelOperator(map, ps, kernel, s, h2, /*automaticM=*/false);
  ASSERT_GT(fixed.sampledError, kAutomaticMMargin * 1e-6) << "m = 3 should miss 1e-6 (the test's premise)";
  EXPECT_EQ(fixed.chebyshevPoints, 3);
  EXPECT_TRUE(fixed.automaticMNote.empty());
  ASSERT_EQ(fixed.warnings.size(), 1u);
  EXPECT_NE(fixed.warnings[0].find("Compression tolerance"), std::string::npos) << fixed.warnings[0];
  const KernelOperator rebuilt = createKernelOperator(map, ps, kernel, s, h2);
  EXPECT_GT(rebuilt.chebyshevPoints, 3);
  EXPECT_LE(rebuilt.chebyshevPoints, 3 + 2 * kAutomaticMTries);
  EXPECT_LT(rebuilt.sampledError, fixed.sampledError);
  EXPECT_NE(rebuilt.automaticMNote.find("rebuilt with m = " + std::to_string(rebuilt.chebyshevPoints)), std::string::npos)
      << rebuilt.automaticMNote;
  // Warned exactly when the rebuilt operator still misses the tolerance.
  EXPECT_EQ(rebuilt.warnings.empty(), rebuilt.sampledError <= 1e-6) << rebuilt.sampledError;
}

TEST(KernelOperator, BadInputIsNamed) {
  const ParticleSet ps = randomCloud(200, 5);
  auto map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  const WeightedCauchyKernel kernel{0.1};
  auto expectError = [&](const std::function<void()>& f, const std::string& needle) {
    try {
      f();
      ADD_FAILURE() << "no error; expected one naming '" << needle << "'";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  Teuchos::ParameterList h2;
  expectError([&] { createKernelOperator(map, ps, WrongDimensionKernel{}, 1.0, h2); }, "kernel is 3D");
  expectError([&] { createKernelOperator(map, ps, kernel, -1.0, h2); }, "lengthScale");
  Teuchos::ParameterList typo;
  typo.set("Leaf sise", 32);
  expectError([&] { createKernelOperator(map, ps, kernel, 1.0, typo); }, "Leaf sise");
  ParticleSet dup = ps;
  dup.coords[2] = dup.coords[0];
  dup.coords[3] = dup.coords[1];
  expectError([&] { createKernelOperator(map, dup, kernel, 1.0, h2); }, "duplicate");
  ParticleSet nan = ps;
  nan.coords[7] = std::nan("");
  expectError([&] { createKernelOperator(map, nan, kernel, 1.0, h2); }, "finite");
  auto small = Teuchos::rcp(new map_type(ps.size() - 1, 0, Tpetra::getDefaultComm()));
  expectError([&] { createKernelOperator(small, ps, kernel, 1.0, h2); }, "expected the 200 particles");
}

// An application's Teuchos::TimeMonitor summary lists FracH2's phases; describe() says what the
// operator is.
TEST(KernelOperator, TimersAndDescribeReachTheApplication) {
  const ParticleSet ps = randomCloud(400, 11);
  const WeightedCauchyKernel kernel{0.1};
  auto map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  auto calls = [](const char* name) {
    const auto t = Teuchos::TimeMonitor::lookupCounter(name);
    return t.is_null() ? 0 : t->numCalls();
  };
  const int builds = calls("FracH2: H2 build"), applies = calls("FracH2: H2 apply");
  const KernelOperator op = createKernelOperator(map, ps, kernel, kernel.l, Teuchos::ParameterList());
  multivector_type X(map, 1), Y(map, 1);
  X.randomize();
  op.A->apply(X, Y);
  op.A->apply(X, Y);
  EXPECT_EQ(calls("FracH2: H2 build"), builds + 1);
  EXPECT_EQ(calls("FracH2: H2 apply"), applies + 2);
  std::ostringstream summary;
  Teuchos::TimeMonitor::summarize(summary, false, true, false);  // (collective; rank 0 writes)
  if (Tpetra::getDefaultComm()->getRank() == 0)
    EXPECT_NE(summary.str().find("FracH2: H2 apply"), std::string::npos) << summary.str();
  const std::string d = op.A->description();
  EXPECT_NE(d.find("N = 400"), std::string::npos) << d;
  EXPECT_NE(d.find("Chebyshev m = 10"), std::string::npos) << d;
  std::ostringstream os;
  auto out = Teuchos::getFancyOStream(Teuchos::rcpFromRef(os));
  op.A->describe(*out, Teuchos::VERB_MEDIUM);
  EXPECT_NE(os.str().find(" rows, halo "), std::string::npos) << os.str();
  // The approximate inverse (a small grid: uniform volumes)
  const ParticleSet grid = makeUniformGrid(2, {-4, -4, 0}, {4, 4, 0}, {17, 17, 1});
  auto gmap = Teuchos::rcp(new map_type(grid.size(), 0, Tpetra::getDefaultComm()));
  Teuchos::ParameterList p;
  p.set("Preconditioner", std::string("Approximate inverse"));
  p.sublist("Approximate inverse").set("Iterations", 2);
  const int computes = calls("FracH2: approximate inverse compute");
  const FractionalSystem sys = createFractionalSystem(gmap, grid, 1.5, 2 * grid.spacing, p);
  EXPECT_EQ(calls("FracH2: approximate inverse compute"), computes + 1);
  const std::string di = sys.approximateInverse->description();
  EXPECT_NE(di.find("hyperpower iterations"), std::string::npos) << di;
  EXPECT_NE(di.find("N = 289"), std::string::npos) << di;
}

// A translation-invariant user kernel (exp(-|x - y|^2 / l^2)): the library's dense and FFT
// factories give its exact operator; both against a dense Eigen product of the kernel; the FFT
// refuses a kernel that does not declare translation invariance and points that are no grid.
struct GaussianKernel {
  double l;
  static constexpr bool is_translation_invariant = true;
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const {
    const double dx = x[0] - y[0], dy = x[1] - y[1];
    return std::exp(-(dx * dx + dy * dy) / (l * l));
  }
};
TEST(KernelOperator, DenseAndFFTFactoriesGiveTheExactOperator) {
  const ParticleSet grid = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {13, 13, 1});
  const GaussianKernel kernel{0.4};
  auto map = Teuchos::rcp(new map_type(grid.size(), 0, Tpetra::getDefaultComm()));
  Eigen::MatrixXd A(grid.size(), grid.size());
  for (std::int64_t i = 0; i < grid.size(); ++i)
    for (std::int64_t j = 0; j < grid.size(); ++j)
      A(i, j) = kernel(&grid.coords[2 * i], &grid.coords[2 * j]) * grid.volumes[j];
  multivector_type X(map, 3), Y(map, 3), Yd(map, 3), Yf(map, 3);
  X.randomize();
  denseApply(A, X, Y);
  createDenseKernelOperator(map, grid, kernel)->apply(X, Yd);
  createFFTKernelOperator(map, grid, kernel)->apply(X, Yf);
  EXPECT_LT(relativeDifference(Yd, Y), 1e-14);
  EXPECT_LT(relativeDifference(Yf, Y), 1e-13);
  auto expectError = [](auto&& f, const std::string& text) {
    try {
      f();
      ADD_FAILURE() << "no exception (expected one naming: " << text << ")";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  expectError([&] { createFFTKernelOperator(map, grid, WeightedCauchyKernel{0.4}); }, "not translation invariant");
  const ParticleSet cloud = randomCloud(169, 5);
  expectError([&] { createFFTKernelOperator(map, cloud, kernel); }, "uniform grid");
  expectError([&] { createDenseKernelOperator(map, cloud, WrongDimensionKernel{}); }, "the kernel is 3D");
}

// An application's kernel reaches the library's compiled build behind AnyKernel
// (FracH2_KernelTraits.hpp): symmetric or not, its traits kept.  The same Gaussian declared
// symmetric and translation invariant, symmetric only, and neither: each applies like the dense
// product; the symmetric ones store half the coupling pairs, the translation-invariant one shares
// its congruent dense blocks (on a grid nearly the whole near field).
struct SymmetricGaussianKernel : GaussianKernel {
  static constexpr bool is_symmetric = true;
};
struct SymmetricOnlyGaussianKernel {
  GaussianKernel g;
  static constexpr bool is_symmetric = true;
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const { return g(x, y); }
};
struct PlainGaussianKernel {
  GaussianKernel g;
  KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
  KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const { return g(x, y); }
};
TEST(KernelOperator, AnApplicationsKernelKeepsItsTraitsThroughTheCompiledBuild) {
  static_assert(std::is_same<AnyKernelFor<SymmetricGaussianKernel>, AnyKernel<true>>::value, "");
  static_assert(std::is_same<AnyKernelFor<PlainGaussianKernel>, AnyKernel<false>>::value, "");
  EXPECT_TRUE(AnyKernel<true>(SymmetricGaussianKernel{{0.3}}).translationInvariant());
  EXPECT_FALSE(AnyKernel<true>(SymmetricOnlyGaussianKernel{{0.3}}).translationInvariant());
  const ParticleSet grid = makeUniformGrid(2, {-1, -1, 0}, {1, 1, 0}, {33, 33, 1});
  auto map = Teuchos::rcp(new map_type(grid.size(), 0, Tpetra::getDefaultComm()));
  const GaussianKernel g{0.3};
  Eigen::MatrixXd A(grid.size(), grid.size());
  for (std::int64_t i = 0; i < grid.size(); ++i)
    for (std::int64_t j = 0; j < grid.size(); ++j) A(i, j) = g(&grid.coords[2 * i], &grid.coords[2 * j]) * grid.volumes[j];
  multivector_type X(map, 2), Yd(map, 2);
  X.randomize();
  denseApply(A, X, Yd);
  Teuchos::ParameterList h2;
  h2.set("Leaf size", 32);
  h2.set("Compression tolerance", 1e-8);
  auto run = [&](const auto& kernel) {
    const KernelOperator op = createKernelOperator(map, grid, kernel, 0.0, h2);
    multivector_type Y(map, 2);
    op.A->apply(X, Y);
    EXPECT_LT(relativeDifference(Y, Yd), 1e-7);
    EXPECT_TRUE(op.warnings.empty());
    return op.A->part().memoryStats();
  };
  const H2MemoryStats both = run(SymmetricGaussianKernel{{0.3}});
  const H2MemoryStats symmetricOnly = run(SymmetricOnlyGaussianKernel{g});
  const H2MemoryStats plain = run(PlainGaussianKernel{g});
  // (the storage of a whole matrix: on several ranks a part shares its blocks only within itself)
  if (map->getComm()->getSize() > 1) return;
  EXPECT_LT(both.dense_bytes * 10, symmetricOnly.dense_bytes) << "congruent dense blocks not shared";
  EXPECT_LT(symmetricOnly.coupling_bytes, plain.coupling_bytes * 0.7) << "symmetric pairs not stored once";
  EXPECT_LT(symmetricOnly.dense_bytes, plain.dense_bytes * 0.7);
}

TEST(ShiftedOperator, IsCTimesTheOperatorPlusTheShift) {
  const ParticleSet ps = randomCloud(300, 9);
  const WeightedCauchyKernel kernel{0.1};
  auto map = Teuchos::rcp(new map_type(ps.size(), 0, Tpetra::getDefaultComm()));
  const KernelOperator op = createKernelOperator(map, ps, kernel, kernel.l, Teuchos::ParameterList());
  const auto M = shiftedOperator(op.A, -2.0, 7.0);
  multivector_type X(map, 2), AX(map, 2), Y(map, 2), expected(map, 2);
  X.randomize();
  op.A->apply(X, AX);
  Y.randomize();
  expected.update(0.5 * -2.0, AX, 0.5 * 7.0, X, 0.0);
  expected.update(3.0, Y, 1.0);  // beta Y + alpha (c A X + shift X), alpha = 0.5, beta = 3
  M->apply(X, Y, Teuchos::NO_TRANS, 0.5, 3.0);
  EXPECT_LT(relativeDifference(Y, expected), 1e-14);
  EXPECT_THROW(shiftedOperator(op.A, std::nan(""), 1.0), std::invalid_argument);
  EXPECT_THROW(shiftedOperator(Teuchos::null, 1.0, 1.0), std::invalid_argument);
}

}  // namespace
