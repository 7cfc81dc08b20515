// core_hyperpower.cpp -- the hyperpower approximate inverse (FracH2_Hyperpower.hpp) against
// the dense inverse and the dense residual I - At X, and its bad input.
//
// At = -h^2 K + sigma I, K the DD kernel matrix (alpha 1.5, s = 2h) on a 32 x 32 grid
// (N = 1,024): the SPD matrix CG sees in the paper's Case 2.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cstdio>
#include <sstream>

#include "FracH2_H2Build.hpp"
#include "FracH2_Hyperpower.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

struct Problem {
  Points P;
  double h = 0;
  H2Matrix<Device> K;
  Eigen::MatrixXd Kc;  // exact kernel matrix, cluster order
};

Problem gridProblem(int n1) {
  Problem p;
  p.P = uniformGrid(2, -1.0, 1.0, n1);
  p.h = 2.0 / (n1 - 1);
  const DDKernelForTests k(2, 1.5, 2 * p.h);
  H2Params hp;
  hp.cheb_points = 8;
  hp.leaf_size = 32;
  hp.min_gap = 4 * 2 * p.h;
  p.K = buildH2Matrix<Device>(p.P.x.data(), p.P.n, 2, k, hp);
  const auto& perm = p.K.clusterTree().perm();
  p.Kc.resize(p.P.n, p.P.n);
  for (std::int64_t i = 0; i < p.P.n; ++i)
    for (std::int64_t j = 0; j < p.P.n; ++j) p.Kc(i, j) = k(&p.P.x[perm[i] * 2], &p.P.x[perm[j] * 2]);
  return p;
}

const Problem& problem() {
  static const Problem p = gridProblem(32);
  return p;
}

/// X as a dense matrix (cluster order), by applying it to the identity.
Eigen::MatrixXd dense(const H2Matrix<Device>& X) {
  const std::int64_t n = X.numRows();
  MV I("I", n, n), Y("Y", n, n);
  for (std::int64_t i = 0; i < n; ++i) I(i, i) = 1.0;
  X.applyClusterOrder(I, Y);
  Eigen::MatrixXd D(n, n);
  for (std::int64_t j = 0; j < n; ++j)
    for (std::int64_t i = 0; i < n; ++i) D(i, j) = Y(i, j);
  return D;
}

double spectralNorm(const Eigen::MatrixXd& M) {
  return Eigen::JacobiSVD<Eigen::MatrixXd>(M).singularValues()(0);
}

}  // namespace

// Residuals fall as R_{p+1} = R_p^v predicts (until the iterate accuracy), the printed
// estimate matches the dense ||At X - I||_2, and X approaches the dense inverse.
TEST(Hyperpower, ConvergesToTheDenseInverse) {
  const Problem& p = problem();
  const std::int64_t n = p.P.n;
  const double vol = p.h * p.h;
  for (int order : {2, 8}) {
    HyperpowerParams hp;
    hp.order = order;
    hp.sigma = 1e-2;
    hp.max_iterations = order == 2 ? 14 : 4;
    hp.tolerance = 0.05;
    hp.iterate_eps = 1e-7;
    hp.final_eps = 1e-7;
    hp.basis_eps = 1e-12;
    std::ostringstream log;
    hp.log = &log;
    HyperpowerStats st;
    const auto X = hyperpowerInverse(p.K, -vol, hp, &st);
    std::printf("%s", log.str().c_str());
    const Eigen::MatrixXd At = -vol * p.Kc + hp.sigma * Eigen::MatrixXd::Identity(n, n);
    const Eigen::MatrixXd Xd = dense(X);
    const double res = spectralNorm(At * Xd - Eigen::MatrixXd::Identity(n, n));
    const Eigen::MatrixXd Ainv = At.inverse();
    const double err = (Xd - Ainv).norm() / Ainv.norm();
    std::printf("  order %d: %zu iterations, dense ||At X - I||_2 = %.3e (estimate %.3e), ||X - At^-1||_F rel %.3e\n",
                order, st.iterations.size(), res, st.iterations.back().residual, err);
    EXPECT_TRUE(st.converged);
    EXPECT_LT(res, 0.1);
    EXPECT_NEAR(st.iterations.back().residual, res, 0.3 * res);  // the estimate is a good one
    EXPECT_LT(err, 0.05);
    // The first residuals follow 1 - (1 - lambda_min/lambda)^(v^p) from 1: decreasing.
    for (std::size_t i = 1; i < st.iterations.size(); ++i)
      EXPECT_LE(st.iterations[i].residual, st.iterations[i - 1].residual * 1.02);
    // symmetric
    EXPECT_LT((Xd - Xd.transpose()).norm() / Xd.norm(), 1e-12);
  }
}

TEST(Hyperpower, BadInput) {
  const Problem& p = problem();
  const double vol = p.h * p.h;
  auto expectError = [&](HyperpowerParams hp, double scale, const std::string& needle) {
    try {
      hyperpowerInverse(p.K, scale, hp);
      ADD_FAILURE() << "accepted; expected an error naming " << needle;
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  HyperpowerParams hp;
  hp.max_iterations = 1;
  HyperpowerParams b = hp;
  b.order = 1;
  expectError(b, -vol, "Order");
  b = hp;
  b.sigma = -1e-3;
  expectError(b, -vol, "Regularization");
  b = hp;
  b.iterate_eps = 1.5;
  expectError(b, -vol, "Iterate tolerance");
  b = hp;
  b.final_eps = 0;
  expectError(b, -vol, "Final tolerance");
  b = hp;
  b.tolerance = 1;
  expectError(b, -vol, "Residual tolerance");
  b = hp;
  b.block_size = 0;
  expectError(b, -vol, "Sample block size");
  // +h^2 K is negative definite: not an operator CG (or the inverse) can take.
  expectError(hp, +vol, "not positive definite");
  // -h^2 K - 0.5 I's largest eigenvalues are positive but it is indefinite: a negative
  // sigma is refused by name already, so make it indefinite through the scale instead.
  {
    // K + c I with c between K's extreme eigenvalues: shift via sigma of a scaled -K.
    HyperpowerParams s = hp;
    s.sigma = 0.0;
    // -vol*K has eigenvalues in (1e-6, ~4); subtracting is not possible through sigma >= 0,
    // so use +vol*K + sigma I with sigma inside (-lambda_max(vol K), 0) -> mixed signs.
    const Eigen::VectorXd ev = (-vol * p.Kc).selfadjointView<Eigen::Lower>().eigenvalues();
    s.sigma = 0.5 * ev.maxCoeff();
    expectError(s, +vol, "definite");  // "not positive definite" or "indefinite", by the power iteration's sign
  }
}
namespace {
int pcg(const Eigen::MatrixXd& A, const Eigen::MatrixXd* P, const Eigen::VectorXd& b, double tol, Eigen::VectorXd& x) {
  x = Eigen::VectorXd::Zero(b.size());
  Eigen::VectorXd r = b, z = P ? Eigen::VectorXd(*P * r) : r, p = z;
  double rz = r.dot(z);
  for (int k = 1; k <= 20000; ++k) {
    Eigen::VectorXd Ap = A * p;
    const double a = rz / p.dot(Ap);
    x += a * p; r -= a * Ap;
    if (r.norm() < tol * b.norm()) return k;
    z = P ? Eigen::VectorXd(*P * r) : r;
    const double rz2 = r.dot(z);
    p = z + (rz2 / rz) * p; rz = rz2;
  }
  return -1;
}
}
TEST(Hyperpower, DebugPCG) {
  const Problem& p = problem();
  const std::int64_t n = p.P.n;
  const double vol = p.h * p.h;
  const Eigen::MatrixXd A0 = -vol * p.Kc;
  Eigen::VectorXd b = Eigen::VectorXd::Ones(n), x;
  std::printf("no prec: %d its\n", pcg(A0, nullptr, b, 1e-10, x));
  for (double sig : {1e-2, 1e-3, 1e-4}) for (int its : {3, 4, 5}) {
    HyperpowerParams hp; hp.order = 8; hp.sigma = sig; hp.max_iterations = its; hp.iterate_eps = 1e-6; hp.final_eps = 1e-5; hp.basis_eps = 1e-10;
    HyperpowerStats st;
    const auto X = hyperpowerInverse(p.K, -vol, hp, &st);
    const Eigen::MatrixXd Xd = dense(X);
    const Eigen::MatrixXd At = A0 + sig * Eigen::MatrixXd::Identity(n, n);
    Eigen::VectorXd ev = Xd.selfadjointView<Eigen::Lower>().eigenvalues();
    const Eigen::MatrixXd exact = At.inverse();
    std::printf("sigma %.0e its %d: pcg %d its, X min eig %.3e, resid est %.3f, true %.3f, exact-inverse pcg %d\n", sig, its, pcg(A0, &Xd, b, 1e-10, x), ev.minCoeff(), st.iterations.back().residual, spectralNorm(At*Xd - Eigen::MatrixXd::Identity(n,n)), pcg(A0, &exact, b, 1e-10, x));
  }
}
