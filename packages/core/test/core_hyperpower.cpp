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

// (built per test: an H2Matrix must not outlive Kokkos::finalize)
Problem problem() { return gridProblem(32); }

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
  return Eigen::BDCSVD<Eigen::MatrixXd>(M).singularValues()(0);
}


// Conjugate gradients (b = 1, to 1e-10) on the dense -h^2 K, preconditioned by P; returns
// the iteration count (-1: none converged in 20,000).
int pcg(const Eigen::MatrixXd& A, const Eigen::MatrixXd* P, const Eigen::VectorXd& b, double tol) {
  Eigen::VectorXd x = Eigen::VectorXd::Zero(b.size());
  Eigen::VectorXd r = b, z = P ? Eigen::VectorXd(*P * r) : r, p = z;
  double rz = r.dot(z);
  for (int k = 1; k <= 20000; ++k) {
    const Eigen::VectorXd Ap = A * p;
    const double a = rz / p.dot(Ap);
    x += a * p;
    r -= a * Ap;
    if (r.norm() < tol * b.norm()) return k;
    z = P ? Eigen::VectorXd(*P * r) : r;
    const double rz2 = r.dot(z);
    p = z + (rz2 / rz) * p;
    rz = rz2;
  }
  return -1;
}

struct HpRun {
  HyperpowerStats st;
  Eigen::MatrixXd Xd;
};
HpRun run(const Problem& p, const HyperpowerParams& hp) {
  std::ostringstream log;
  HyperpowerParams h = hp;
  h.log = &log;
  HpRun r;
  r.Xd = dense(hyperpowerInverse(p.K, -p.h * p.h, h, &r.st));
  std::printf("%s", log.str().c_str());
  return r;
}

/// Order 4, sigma 1e-3, to a residual of 0.05 with iterates at 1e-7 (the block-Jacobi start
/// and time-to-solution tests).
HyperpowerParams order4Params() {
  HyperpowerParams hp;
  hp.order = 4;
  hp.sigma = 1e-3;
  hp.max_iterations = 12;
  hp.tolerance = 0.05;
  hp.iterate_eps = 1e-7;
  hp.final_eps = 1e-7;
  return hp;
}

}  // namespace

// Order 8 (the paper's Table 2 order), sigma 1e-2: the residual estimate matches the dense
// ||At X - I||_2, the iteration stops at the tolerance, X is symmetric and close to the
// dense inverse, and it cuts CG's iterations on -A (sigma = 0) by more than 10x.
TEST(Hyperpower, Order8ConvergesAndPreconditions) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.polynomial = InversePolynomial::Hyperpower;
  hp.order = 8;
  hp.sigma = 1e-2;
  hp.max_iterations = 6;
  hp.tolerance = 0.05;
  hp.iterate_eps = 1e-6;
  hp.final_eps = 1e-5;
  const HpRun r = run(p, hp);
  const Eigen::MatrixXd A0 = -p.h * p.h * p.Kc;
  const Eigen::MatrixXd At = A0 + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const double res = spectralNorm(At * r.Xd - Eigen::MatrixXd::Identity(n, n));
  const Eigen::MatrixXd Ainv = At.inverse();
  const double err = (r.Xd - Ainv).norm() / Ainv.norm();
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
  const int its0 = pcg(A0, nullptr, b, 1e-10), its = pcg(A0, &r.Xd, b, 1e-10), itsExact = pcg(A0, &Ainv, b, 1e-10);
  std::printf("  %zu iterations: dense ||At X - I||_2 %.3e (estimate %.3e), ||X - At^-1||_F rel %.2e; CG %d -> %d "
              "(exact inverse %d)\n", r.st.iterations.size(), res, r.st.final_residual, err, its0, its, itsExact);
  EXPECT_TRUE(r.st.converged);
  EXPECT_LT(res, 0.05);
  EXPECT_NEAR(r.st.final_residual, res, 0.3 * res);
  EXPECT_LT(err, 0.05);
  for (std::size_t i = 1; i < r.st.iterations.size(); ++i)
    EXPECT_LT(r.st.iterations[i].residual, r.st.iterations[i - 1].residual);
  EXPECT_LT((r.Xd - r.Xd.transpose()).norm() / r.Xd.norm(), 1e-12);
  EXPECT_GT(its0, 0);
  EXPECT_GT(its, 0);
  EXPECT_LT(10 * its, its0);
  EXPECT_LT(its, 2 * itsExact);
}

// Newton-Schulz (order 2) reaches the same residual in more (cheaper) iterations, and the
// residuals follow R_{p+1} = R_p^2: each estimate at most ~ the square of the previous one
// once below 1 (plus the iterate accuracy).
TEST(Hyperpower, NewtonSchulz) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.polynomial = InversePolynomial::Hyperpower;
  hp.order = 2;
  hp.sigma = 1e-1;
  hp.max_iterations = 20;
  hp.tolerance = 0.02;
  hp.iterate_eps = 1e-6;
  hp.final_eps = 1e-6;
  const HpRun r = run(p, hp);
  const Eigen::MatrixXd At = -p.h * p.h * p.Kc + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const double res = spectralNorm(At * r.Xd - Eigen::MatrixXd::Identity(n, n));
  std::printf("  Newton-Schulz: %zu iterations, dense residual %.3e\n", r.st.iterations.size(), res);
  EXPECT_TRUE(r.st.converged);
  EXPECT_LT(res, 0.03);
  for (std::size_t i = 1; i < r.st.iterations.size(); ++i) {
    const double prev = r.st.iterations[i - 1].residual;
    EXPECT_LT(r.st.iterations[i].residual, 1.05 * prev * prev + 1e-3) << "iteration " << i + 1;
  }
}

// Chebyshev residual polynomials (the default) on the interval that holds the spectrum:
// after each iteration the dense ||At X - I||_2 is at most the exact-product bound the
// iteration predicts (plus the iterates' accuracy), and the bottom of the spectrum of At X
// (1 - the residual) is 10x higher than after the paper's hyperpower iterations of the same
// order and number of products per sampled column.
TEST(Hyperpower, ChebyshevBeatsHyperpowerAtEqualCost) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  const Eigen::MatrixXd At = -p.h * p.h * p.Kc + 1e-3 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  for (int its = 1; its <= 2; ++its) {
    HyperpowerParams hp;
    hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
    hp.tolerance = 0.0;
    hp.order = 8;
    hp.sigma = 1e-3;
    hp.max_iterations = its;
    hp.iterate_eps = 1e-6;
    hp.final_eps = 1e-6;
    hp.polynomial = InversePolynomial::Chebyshev;
    const HpRun c = run(p, hp);
    hp.polynomial = InversePolynomial::Hyperpower;
    const HpRun h = run(p, hp);
    const double rc = spectralNorm(At * c.Xd - I), rh = spectralNorm(At * h.Xd - I);
    const auto& last = c.st.iterations.back();
    std::printf("  %d iteration(s) of order 8: dense residual Chebyshev %.4f (bound %.4f on [%.3g, %.3g]), "
                "hyperpower %.4f (columns %lld / %lld)\n", its, rc, last.predicted, last.interval_low,
                last.interval_high, rh, (long long)last.product_columns,
                (long long)h.st.iterations.back().product_columns);
    EXPECT_LT(rc, 1.02 * last.predicted + 1e-3);
    EXPECT_NEAR(c.st.final_residual, rc, 0.1 * rc + 1e-3);
    // 1 - r: the bottom of the spectrum of At X, what CG's iteration count depends on
    EXPECT_GT(1 - rc, 10 * (1 - rh)) << "iterations " << its;
    EXPECT_LT((c.Xd - c.Xd.transpose()).norm() / c.Xd.norm(), 1e-12);
  }
  // First order: a cheap high-degree first step (only At products) lands lower still.
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.polynomial = InversePolynomial::Chebyshev;
  hp.order = 8;
  hp.first_order = 24;
  hp.sigma = 1e-3;
  hp.max_iterations = 1;
  hp.iterate_eps = 1e-6;
  hp.final_eps = 1e-6;
  const HpRun f = run(p, hp);
  const double rf = spectralNorm(At * f.Xd - I);
  std::printf("  first order 24: dense residual %.4f (bound %.4f)\n", rf, f.st.iterations[0].predicted);
  EXPECT_EQ(f.st.iterations[0].order, 24);
  EXPECT_LT(rf, 1.02 * f.st.iterations[0].predicted + 1e-3);
}

// A Final tolerance too loose for the conditioning (its recompression adds ~ cond(At) x
// final_eps to At X): the estimate after recompression passes 1, so the iterate at
// Iterate tolerance is returned, with its residual; the dense residual confirms both.
TEST(Hyperpower, FinalToleranceThatSpoilsTheIterateIsRejected) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.order = 8;
  hp.sigma = 1e-2;
  hp.max_iterations = 6;
  hp.tolerance = 0.05;
  hp.iterate_eps = 1e-6;
  hp.final_eps = 0.3;
  const HpRun r = run(p, hp);
  const Eigen::MatrixXd At = -p.h * p.h * p.Kc + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const double res = spectralNorm(At * r.Xd - Eigen::MatrixXd::Identity(n, n));
  std::printf("  final tolerance 0.3: rejected %d, returned residual estimate %.3e, dense %.3e\n",
              int(r.st.final_tolerance_rejected), r.st.final_residual, res);
  EXPECT_TRUE(r.st.final_tolerance_rejected);
  EXPECT_LT(res, 0.05);
  EXPECT_NEAR(r.st.final_residual, res, 0.3 * res);
  EXPECT_EQ(r.st.final_residual, r.st.iterations.back().residual);
}

// A Final tolerance the inverse tolerates (sigma = 1e-2: well conditioned): the recompression
// is accepted, the returned inverse is the smaller one, and its residual (dense) is the
// estimate's and stays below max(0.1, 1.5 x the iterate's).
TEST(Hyperpower, HarmlessFinalRecompressionIsAccepted) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.order = 8;
  hp.sigma = 1e-2;
  hp.max_iterations = 6;
  hp.tolerance = 0.05;
  hp.iterate_eps = 1e-7;
  hp.final_eps = 1e-5;  // (1e-4 gives 0.146 here: ~cond x eps, rejected)
  const HpRun r = run(p, hp);
  const Eigen::MatrixXd At = -p.h * p.h * p.Kc + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const double res = spectralNorm(At * r.Xd - Eigen::MatrixXd::Identity(n, n));
  const double before = r.st.iterations.back().residual;
  std::printf("  final tolerance 1e-5: rejected %d, residual %.3e -> %.3e (dense %.3e), %lld -> %lld bytes\n",
              int(r.st.final_tolerance_rejected), before, r.st.final_residual, res,
              (long long)r.st.iterations.back().bytes, (long long)r.st.memory.totalBytes());
  EXPECT_FALSE(r.st.final_tolerance_rejected);
  EXPECT_LT(r.st.memory.totalBytes(), r.st.iterations.back().bytes);
  EXPECT_LE(r.st.final_residual, std::max(0.1, 1.5 * before));
  EXPECT_NEAR(r.st.final_residual, res, 0.3 * res);
}

// Iterates far too inaccurate for sigma = 1e-4 (Iterate tolerance 1e-3): the iteration
// diverges.  "Best iterate" returns the earlier iterate with the smallest estimate (< 1: a
// valid preconditioner, checked on the dense residual and by CG), "Error" stops naming sigma.
TEST(Hyperpower, DivergenceReturnsTheBestIterateOrStops) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp;
  hp.start = InverseStart::ScaledIdentity;  // the paper's X_0 (Euclidean residuals below)
  hp.tolerance = 0.0;
  hp.order = 16;
  hp.sigma = 1e-4;
  hp.max_iterations = 8;
  hp.iterate_eps = 1e-3;
  hp.final_eps = hp.iterate_eps;
  const HpRun r = run(p, hp);
  const Eigen::MatrixXd A0 = -p.h * p.h * p.Kc;
  const Eigen::MatrixXd At = A0 + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const double res = spectralNorm(At * r.Xd - Eigen::MatrixXd::Identity(n, n));
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
  const int its0 = pcg(A0, nullptr, b, 1e-10), its = pcg(A0, &r.Xd, b, 1e-10);
  std::printf("  diverged %d after %zu iterations, returned iterate %d (estimate %.3e, dense %.3e); CG %d -> %d\n",
              int(r.st.diverged), r.st.iterations.size(), r.st.returned_iteration, r.st.final_residual, res, its0, its);
  ASSERT_TRUE(r.st.diverged);
  EXPECT_LT(r.st.returned_iteration, static_cast<int>(r.st.iterations.size()));
  EXPECT_EQ(r.st.final_residual, r.st.iterations[r.st.returned_iteration - 1].residual);
  EXPECT_LT(res, 1.0);
  EXPECT_GT(its, 0);
  EXPECT_LT(its, its0);
  HyperpowerParams e = hp;
  e.error_on_divergence = true;
  try {
    hyperpowerInverse(p.K, -p.h * p.h, e);
    ADD_FAILURE() << "On divergence = Error accepted a diverging iteration";
  } catch (const std::runtime_error& ex) {
    EXPECT_NE(std::string(ex.what()).find("diverges"), std::string::npos) << ex.what();
    EXPECT_NE(std::string(ex.what()).find("sigma"), std::string::npos) << ex.what();
  }
}

// Start = Block Jacobi: the iteration runs on B = D^{-1/2} At D^{-1/2} (D: At's diagonal leaf
// blocks, here from the dense At) and returns X = D^{-1/2} X' D^{-1/2}.  Checked on the dense
// matrices: X is symmetric and near At^{-1}; the residual estimate is the D-weighted one,
// ||D^{-1/2} (At X - I) D^{1/2}||_2 = ||B X' - I||_2 (the Euclidean ||At X - I|| may be larger:
// At X - I is not symmetric); it reaches the tolerance in fewer iterations than the scaled
// identity with the same parameters, and preconditions CG as well as the exact inverse does.
// (At: the dense matrix of the H^2 K both inverses are built from.)
TEST(Hyperpower, BlockJacobiStartIsTheIterationOnTheScaledOperator) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp = order4Params();
  hp.start = InverseStart::ScaledIdentity;
  const HpRun si = run(p, hp);
  hp.start = InverseStart::BlockJacobi;
  const HpRun bj = run(p, hp);
  // The H^2 K the inverse was built from (its residual here is below what K's own
  // interpolation error times cond(At) would add against the exact kernel matrix).
  const Eigen::MatrixXd A0 = -p.h * p.h * dense(p.K);
  const Eigen::MatrixXd At = A0 + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  // D^{1/2} and D^{-1/2} from At's diagonal leaf blocks.
  const ClusterTree& T = p.K.clusterTree();
  Eigen::MatrixXd Ds = Eigen::MatrixXd::Zero(n, n), Dis = Eigen::MatrixXd::Zero(n, n);
  for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < ClusterTree::levelEnd(T.leafLevel()); ++t) {
    const std::int64_t b = T.begin(t), m = T.size(t);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(At.block(b, b, m, m));
    const Eigen::MatrixXd& Q = es.eigenvectors();
    Ds.block(b, b, m, m) = Q * es.eigenvalues().cwiseSqrt().asDiagonal() * Q.transpose();
    Dis.block(b, b, m, m) = Q * es.eigenvalues().cwiseSqrt().cwiseInverse().asDiagonal() * Q.transpose();
  }
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  const double resD = spectralNorm(Dis * (At * bj.Xd - I) * Ds), resE = spectralNorm(At * bj.Xd - I);
  const Eigen::MatrixXd Ainv = At.inverse();
  const double err = (bj.Xd - Ainv).norm() / Ainv.norm();
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
  const int its = pcg(A0, &bj.Xd, b, 1e-10), itsExact = pcg(A0, &Ainv, b, 1e-10);
  std::printf("  block Jacobi: %zu iterations (scaled identity %zu), D-weighted residual %.3e (estimate %.3e), "
              "Euclidean %.3e, ||X - At^-1||_F rel %.2e; CG %d (exact inverse %d)\n",
              bj.st.iterations.size(), si.st.iterations.size(), resD, bj.st.final_residual, resE, err, its, itsExact);
  EXPECT_TRUE(bj.st.converged);
  EXPECT_TRUE(si.st.converged);
  EXPECT_LT(bj.st.iterations.size(), si.st.iterations.size());
  EXPECT_LT(resD, 0.05);
  EXPECT_NEAR(bj.st.final_residual, resD, 0.3 * resD);
  EXPECT_LT(err, 0.05);
  EXPECT_LT((bj.Xd - bj.Xd.transpose()).norm() / bj.Xd.norm(), 1e-12);
  EXPECT_GT(its, 0);
  EXPECT_LE(its, itsExact + 3);
}

// TIME TO SOLUTION: one solve stops at the first usable iterate (the next iteration costs more
// than it could save of one CG solve); a huge number of solves runs as without the rule, to
// the residual tolerance; the CG iterations the rule predicts bound what CG takes with the
// iterate it returns (dense check).
TEST(Hyperpower, TimeToSolutionStopsWhereTheNextIterationDoesNotPay) {
  const Problem p = problem();
  const std::int64_t n = p.P.n;
  HyperpowerParams hp = order4Params();
  const HpRun off = run(p, hp);
  hp.solves = 1000000000;
  hp.cg_iteration_seconds = 1.0;  // (fixed: the outcome must not depend on the machine's speed)
  const HpRun many = run(p, hp);
  hp.solves = 1;
  hp.cg_iteration_seconds = 1e-9;  // one solve, CG nearly free: no iteration pays beyond a usable one
  int agreed = 0;  // (ranks' agreement: every timing and the decision go through it, each iteration)
  hp.agree = [&](double v) {
    ++agreed;
    return v;
  };
  const HpRun one = run(p, hp);
  EXPECT_EQ(agreed, 3 * static_cast<int>(one.st.iterations.size()));
  std::printf("  iterations: rule off %zu, 1e9 solves %zu, one solve %zu (residual %.3f)\n", off.st.iterations.size(),
              many.st.iterations.size(), one.st.iterations.size(), one.st.final_residual);
  EXPECT_FALSE(off.st.stopped_for_time);
  EXPECT_FALSE(many.st.stopped_for_time);
  EXPECT_EQ(many.st.iterations.size(), off.st.iterations.size());
  EXPECT_TRUE(many.st.converged);
  EXPECT_TRUE(one.st.stopped_for_time);
  EXPECT_LT(one.st.iterations.size(), off.st.iterations.size());
  ASSERT_LT(one.st.final_residual, 1.0);
  // The bound the rule used against CG on the dense matrices with the returned iterate.
  const Eigen::MatrixXd A0 = -p.h * p.h * dense(p.K);
  const Eigen::MatrixXd At = A0 + hp.sigma * Eigen::MatrixXd::Identity(n, n);
  const int its = pcg(At, &one.Xd, Eigen::VectorXd::Ones(n), 1e-10);
  const double bound = one.st.iterations.back().cg_iterations;
  std::printf("  one solve: CG on -A + sigma I %d iterations, the rule's bound %.1f\n", its, bound);
  EXPECT_GT(bound, 0.0);
  EXPECT_LE(its, 1.5 * bound + 5);
}

TEST(Hyperpower, BadInput) {
  const Problem p = problem();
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
  {
    HyperpowerParams t = hp;
    t.solves = -1;
    expectError(t, -p.h * p.h, "Time-to-solution solves");
    t.solves = 3;
    t.cg_tolerance = 0;
    expectError(t, -p.h * p.h, "CG tolerance");
  }
  HyperpowerParams b = hp;
  b.order = 1;
  expectError(b, -vol, "Order");
  b = hp;
  b.first_order = 1;
  expectError(b, -vol, "First order");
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
