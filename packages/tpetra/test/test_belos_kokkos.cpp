// Belos on FracH2's Kokkos Views (FracH2_BelosKokkos.hpp), no Tpetra: Belos' own tester of the
// multivector and operator traits, then CG and GMRES on the DD fractional operator against a
// dense solve of the same operator (Eigen), with and without the approximate inverse.
#include "FracH2_BelosKokkos.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_FundamentalSolution.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_ParticleSet.hpp"

#include <BelosBlockGmresSolMgr.hpp>
#include <BelosLinearProblem.hpp>
#include <BelosMVOPTester.hpp>
#include <BelosOutputManager.hpp>
#include <BelosPseudoBlockCGSolMgr.hpp>
#include <Eigen/Dense>
#include <Teuchos_ParameterList.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>

using namespace frach2;

namespace {

using Space = Kokkos::HostSpace;
using Device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
using MV = KokkosMultiVector<Space>;
using OP = KokkosOperator<Space>;
using MVT = Belos::MultiVecTraits<double, MV>;

Teuchos::RCP<Belos::OutputManager<double>> quietOutput() {
  // Errors and Warnings: Belos' tester says on Warnings which check failed.
  return Teuchos::rcp(new Belos::OutputManager<double>(Belos::Errors + Belos::Warnings));
}

// The Case 2 system of frach2 on an nx^2 grid of [-4, 4]^2: -A = -h^2 K (SPD), b = -q.
struct System {
  ParticleSet grid;
  double h = 0;
  std::shared_ptr<const H2Matrix<Device>> K;
  explicit System(int nx, double eps = 1e-10) {
    grid = makeUniformGrid(2, {-4.0, -4.0, 0.0}, {4.0, 4.0, 0.0}, {nx, nx, 1});
    h = grid.spacing;
    const DDKernel<> kernel(2, 1.5, 2.0 * h);
    H2Params hp;
    hp.cheb_points = 10;
    hp.min_gap = 4.0 * 2.0 * h;
    CompressionParams cp;
    cp.eps = eps;
    cp.print_warning = false;
    K = std::make_shared<const H2Matrix<Device>>(
        buildCompressedH2Matrix<Device>(grid.coords.data(), grid.size(), 2, kernel, hp, cp));
  }
  std::int64_t n() const { return grid.size(); }
  Teuchos::RCP<OP> negA() const {
    auto k = K;
    const double vol = h * h;
    return Teuchos::rcp(new KokkosFunctionOperator<Space>(
        [k, vol](const OP::const_view_type& X, const OP::view_type& Y) { k->apply(X, Y, -vol, 0.0); }));
  }
  Teuchos::RCP<MV> rhs() const {
    auto b = Teuchos::rcp(new MV(n(), 1));
    auto v = b->view();
    for (std::int64_t i = 0; i < n(); ++i) v(i, 0) = -case2Source(2, std::hypot(grid.coords[2 * i], grid.coords[2 * i + 1]));
    return b;
  }
  // The operator -A as a dense matrix (its products with the identity), and the solve.
  Eigen::VectorXd denseSolve(const MV& b) const {
    const std::int64_t N = n();
    MV I(N, static_cast<int>(N)), Y(N, static_cast<int>(N));
    for (std::int64_t i = 0; i < N; ++i) I.view()(i, i) = 1.0;
    negA()->apply(I.view(), Y.view());
    Eigen::MatrixXd M(N, N);
    for (std::int64_t j = 0; j < N; ++j)
      for (std::int64_t i = 0; i < N; ++i) M(i, j) = Y.view()(i, j);
    Eigen::VectorXd r(N);
    for (std::int64_t i = 0; i < N; ++i) r(i) = b.view()(i, 0);
    M = 0.5 * (M + M.transpose());  // (symmetric to rounding: pairs are stored once)
    return M.llt().solve(r);
  }
};

double relativeDifference(const MV& x, const Eigen::VectorXd& ref) {
  double d = 0, r = 0;
  for (std::int64_t i = 0; i < x.length(); ++i) {
    d += (x.view()(i, 0) - ref(i)) * (x.view()(i, 0) - ref(i));
    r += ref(i) * ref(i);
  }
  return std::sqrt(d / r);
}

}  // namespace

// Belos' own tester: every MultiVecTraits operation (clones, views that share storage,
// updates, norms, dots, SetBlock with index sets and ranges) and the operator's traits.
TEST(BelosKokkos, BelosTesterAcceptsTheTraits) {
  auto om = quietOutput();
  auto mv = Teuchos::rcp(new MV(137, 5));
  MVT::MvRandom(*mv);
  EXPECT_TRUE((Belos::TestMultiVecTraits<double, MV>(om, mv)));
  System sys(17);
  auto x = Teuchos::rcp(new MV(sys.n(), 3));
  MVT::MvRandom(*x);
  EXPECT_TRUE((Belos::TestOperatorTraits<double, MV, OP>(om, x, sys.negA())));
}

// A view of columns {3, 1} shares the storage: writing through it changes the parent; norms
// and the Gram matrix match a direct computation.
TEST(BelosKokkos, ViewsShareStorageAndReductionsAreExact) {
  MV a(50, 4);
  for (int j = 0; j < 4; ++j)
    for (int i = 0; i < 50; ++i) a.view()(i, j) = std::sin(0.3 * i + j);
  auto v = MVT::CloneViewNonConst(a, std::vector<int>{3, 1});
  EXPECT_FALSE(MVT::HasConstantStride(*v));
  MVT::MvScale(*v, std::vector<double>{2.0, -1.0});
  for (int i = 0; i < 50; ++i) {
    EXPECT_DOUBLE_EQ(a.view()(i, 3), 2.0 * std::sin(0.3 * i + 3));
    EXPECT_DOUBLE_EQ(a.view()(i, 1), -std::sin(0.3 * i + 1));
    EXPECT_DOUBLE_EQ(a.view()(i, 0), std::sin(0.3 * i));
  }
  std::vector<double> nrm(2);
  MVT::MvNorm(*v, nrm, Belos::TwoNorm);
  double s3 = 0, s1 = 0;
  for (int i = 0; i < 50; ++i) {
    s3 += a.view()(i, 3) * a.view()(i, 3);
    s1 += a.view()(i, 1) * a.view()(i, 1);
  }
  EXPECT_NEAR(nrm[0], std::sqrt(s3), 1e-13 * std::sqrt(s3));
  EXPECT_NEAR(nrm[1], std::sqrt(s1), 1e-13 * std::sqrt(s1));
  Teuchos::SerialDenseMatrix<int, double> G(4, 2);
  MVT::MvTransMv(1.0, a, *v, G);
  for (int l = 0; l < 4; ++l) {
    double g = 0;
    for (int i = 0; i < 50; ++i) g += a.view()(i, l) * a.view()(i, 3);
    EXPECT_NEAR(G(l, 0), g, 1e-13 * std::max(1.0, std::fabs(g)));
  }
}

// CG on -A u = -q against the dense solve of the same operator; the approximate inverse as the
// preconditioner cuts the iterations; GMRES gives the same answer.
TEST(BelosKokkos, CgAndGmresMatchTheDenseSolve) {
  System sys(33);  // N = 1,089
  auto b = sys.rhs();
  const Eigen::VectorXd ref = sys.denseSolve(*b);
  auto A = sys.negA();
  Teuchos::ParameterList params;
  params.set("Convergence Tolerance", 1e-12);
  params.set("Maximum Iterations", 10000);
  params.set("Verbosity", static_cast<int>(Belos::Errors));

  auto run = [&](const Teuchos::RCP<OP>& prec, bool gmres, int& iterations) {
    auto x = Teuchos::rcp(new MV(sys.n(), 1));
    auto problem = Teuchos::rcp(new Belos::LinearProblem<double, MV, OP>(A, x, b));
    if (!prec.is_null()) problem->setRightPrec(prec);
    EXPECT_TRUE(problem->setProblem());
    Teuchos::RCP<Belos::SolverManager<double, MV, OP>> solver;
    auto p = Teuchos::rcp(new Teuchos::ParameterList(params));
    if (gmres) {
      p->set("Num Blocks", 300);
      solver = Teuchos::rcp(new Belos::BlockGmresSolMgr<double, MV, OP>(problem, p));
    } else {
      solver = Teuchos::rcp(new Belos::PseudoBlockCGSolMgr<double, MV, OP>(problem, p));
    }
    EXPECT_EQ(solver->solve(), Belos::Converged);
    iterations = solver->getNumIters();
    return relativeDifference(*x, ref);
  };
  // -A is SPD but ill conditioned (the fractional operator without a shift): at a residual of
  // 1e-12 the solves differ from the dense one far more than that (the test prints it); a wrong
  // trait gives O(1).
  const double kAgreement = 1e-6;
  int plain = 0, preconditioned = 0, gmres = 0;
  EXPECT_LT(run(Teuchos::null, false, plain), kAgreement);

  // The approximate inverse of -A + 1e-4 I (the library's defaults, as frach2's Case 2 steady).
  HyperpowerParams ip;
  auto X = std::make_shared<const H2Matrix<Device>>(hyperpowerInverse(*sys.K, -sys.h * sys.h, ip));
  auto M = Teuchos::rcp(new KokkosFunctionOperator<Space>(
      [X](const OP::const_view_type& in, const OP::view_type& out) { X->apply(in, out); }));
  EXPECT_LT(run(M, false, preconditioned), kAgreement);
  EXPECT_LT(run(M, true, gmres), kAgreement);
  EXPECT_LT(preconditioned, plain / 2) << "CG: " << plain << " iterations alone, " << preconditioned
                                       << " with the approximate inverse";
  std::printf("CG on Kokkos Views, N = %lld: %d iterations, %d with the approximate inverse (GMRES %d)\n",
              static_cast<long long>(sys.n()), plain, preconditioned, gmres);
}

// Bad input: clear errors naming what was wrong.
TEST(BelosKokkos, BadInputIsNamed) {
  auto message = [](const std::function<void()>& f) {
    try {
      f();
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("(nothing thrown)");
  };
  EXPECT_NE(message([] { MV(-1, 2); }).find("n = -1"), std::string::npos);
  MV a(10, 2), c(10, 3), d(11, 2);
  EXPECT_NE(message([&] { MV v(a, std::vector<int>{2}); }).find("column index 2"), std::string::npos);
  Teuchos::SerialDenseMatrix<int, double> B(3, 3);
  EXPECT_NE(message([&] { MVT::MvTimesMatAddMv(1.0, a, B, 0.0, c); }).find("B is 3 x 3, expected 2 x 3"),
            std::string::npos);
  EXPECT_NE(message([&] { MVT::MvAddMv(1.0, a, 1.0, a, d); }).find("lengths 10 and 11 differ"), std::string::npos);
  KokkosFunctionOperator<Space> id([](const OP::const_view_type& X, const OP::view_type& Y) { Kokkos::deep_copy(Y, X); });
  EXPECT_NE(message([&] { Belos::OperatorTraits<double, MV, OP>::Apply(id, a, c); }).find("x has 2 columns, y 3"),
            std::string::npos);
  EXPECT_NE(message([&] { Belos::OperatorTraits<double, MV, OP>::Apply(id, a, a, Belos::TRANS); }).find("NOTRANS"),
            std::string::npos);
}
