// core_skeleton_factorization.cpp -- the strong skeletonization factorization At ~ F F^T
// (FracH2_SkeletonFactorization.hpp) against dense matrices: the exact inverse of the H2 matrix
// when nothing is dropped (interpolation bases and compressed ones), positive definiteness and
// CG iterations against block Jacobi on the Case 2 matrix, the input-order apply, bad input.
//
// At = -h^2 K + sigma I, K the DD kernel's H2 matrix (alpha 1.5, s = 2h) on an n x n grid.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <limits>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_SkeletonFactorization.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

struct Problem {
  Points P;
  double h = 0;
  H2Matrix<Device> K;
  Eigen::MatrixXd Kd;  // K itself as a dense matrix (cluster order), from its apply
};

Eigen::MatrixXd denseOf(const std::function<void(const MV&, const MV&)>& op, std::int64_t n) {
  MV I("I", n, n), Y("Y", n, n);
  for (std::int64_t i = 0; i < n; ++i) I(i, i) = 1.0;
  op(I, Y);
  Eigen::MatrixXd D(n, n);
  for (std::int64_t j = 0; j < n; ++j)
    for (std::int64_t i = 0; i < n; ++i) D(i, j) = Y(i, j);
  return D;
}

/// compressEps > 0: K compressed to it (orthonormal nested bases), else the interpolation matrix.
Problem gridProblem(int n1, double compressEps) {
  Problem p;
  p.P = uniformGrid(2, -1.0, 1.0, n1);
  p.h = 2.0 / (n1 - 1);
  const DDKernelForTests k(2, 1.5, 2 * p.h);
  H2Params hp;
  hp.cheb_points = 8;
  hp.leaf_size = 32;
  hp.min_gap = 4 * 2 * p.h;
  p.K = buildH2Matrix<Device>(p.P.x.data(), p.P.n, 2, k, hp);
  if (compressEps > 0) {
    CompressionParams cp;
    cp.eps = compressEps;
    cp.print_warning = false;
    p.K = compress(p.K, cp);
  }
  p.Kd = denseOf([&](const MV& X, const MV& Y) { p.K.applyClusterOrder(X, Y); }, p.P.n);
  return p;
}

int pcg(const Eigen::MatrixXd& A, const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& P,
        const Eigen::VectorXd& b, double tol) {
  Eigen::VectorXd x = Eigen::VectorXd::Zero(b.size()), r = b, z = P(r), p = z;
  double rz = r.dot(z);
  for (int k = 1; k <= 20000; ++k) {
    const Eigen::VectorXd Ap = A * p;
    const double a = rz / p.dot(Ap);
    x += a * p;
    r -= a * Ap;
    if (r.norm() < tol * b.norm()) return k;
    z = P(r);
    const double rz2 = r.dot(z);
    p = z + (rz2 / rz) * p;
    rz = rz2;
  }
  return -1;
}

Eigen::MatrixXd inverseOf(const SkeletonFactorization<Device>& F, std::int64_t n) {
  return denseOf([&](const MV& X, const MV& Y) { F.applyClusterOrder(X, Y); }, n);
}

}  // namespace

// At a tolerance of 1e-14 nothing of K's far field is dropped (the skeletons keep every
// direction of the nested bases, the fill is kept): (F F^T)^{-1} is the inverse of the H2 matrix
// itself, with the interpolation bases and with compressed ones, and unknowns were still
// eliminated below the root (skeletons smaller than their clusters' unknowns).
TEST(SkeletonFactorization, ExactWhenNothingIsDropped) {
  for (double eps : {0.0, 1e-9}) {
    const Problem p = gridProblem(28, eps);
    const std::int64_t n = p.P.n;
    const double scale = -p.h * p.h;
    const Eigen::MatrixXd At = scale * p.Kd;
    SkeletonFactorizationParams sp;
    sp.tolerance = 1e-14;
    SkeletonFactorization<Device> F(p.K, scale, 0.0, sp);
    const Eigen::MatrixXd Mi = inverseOf(F, n);
    const double err = (Mi * At - Eigen::MatrixXd::Identity(n, n)).norm() / std::sqrt(double(n));
    std::printf("  K %s: ||M^-1 At - I||_F / sqrt(N) = %.2e, root %lld of %lld unknowns, repaired %d\n",
                eps > 0 ? "compressed to 1e-9" : "interpolation", err, static_cast<long long>(F.stats().root_unknowns),
                static_cast<long long>(n), F.stats().repaired_pivots);
    // (the interpolation bases are far from orthonormal: their weights lose digits in the Gram matrices)
    EXPECT_LT(err, eps > 0 ? 1e-8 : 1e-6);
    EXPECT_EQ(F.stats().repaired_pivots, 0);
    EXPECT_LT(F.stats().root_unknowns, 4 * n / 5);
  }
}

// The Case 2 matrix (sigma = 0, cond ~1e4 here): M^-1 = (F F^T)^{-1} is SPD, and cuts CG's
// iterations to 1e-10 to less than a tenth of block Jacobi's on the same leaves; a coarser
// tolerance gives smaller skeletons and more iterations.  Input order = cluster order permuted.
TEST(SkeletonFactorization, PositiveDefinitePreconditionerOfTheCase2Matrix) {
  const Problem p = gridProblem(40, 1e-8);
  const std::int64_t n = p.P.n;
  const double scale = -p.h * p.h;
  const Eigen::MatrixXd A0 = scale * p.Kd;
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
  const ClusterTree& T = p.K.clusterTree();
  std::vector<Eigen::LLT<Eigen::MatrixXd>> bj;
  for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t)
    bj.emplace_back(A0.block(T.begin(t), T.begin(t), T.size(t), T.size(t)));
  auto bjApply = [&](const Eigen::VectorXd& r) {
    Eigen::VectorXd z(r.size());
    std::int64_t k = 0;
    for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t, ++k)
      z.segment(T.begin(t), T.size(t)) = bj[k].solve(r.segment(T.begin(t), T.size(t)));
    return z;
  };
  const int itsBJ = pcg(A0, bjApply, b, 1e-10);
  const double tols[2] = {1e-5, 1e-3};
  int its[2] = {0, 0};
  double meanSkeleton[2] = {0, 0};
  for (int c = 0; c < 2; ++c) {
    SkeletonFactorizationParams sp;
    sp.tolerance = tols[c];
    SkeletonFactorization<Device> F(p.K, scale, 0.0, sp);
    const Eigen::MatrixXd Mi = inverseOf(F, n);
    const double asym = (Mi - Mi.transpose()).norm() / Mi.norm();
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (Mi + Mi.transpose())).eigenvalues();
    its[c] = pcg(A0, [&](const Eigen::VectorXd& r) { return Eigen::VectorXd(Mi * r); }, b, 1e-10);
    for (double m : F.stats().mean_skeleton_per_level) meanSkeleton[c] += m;
    std::printf("  tolerance %g: CG %d iterations (block Jacobi %d), root %lld, fill blocks %lld, repaired %d, "
                "asymmetry %.1e, eigenvalues of M^-1 in [%.3e, %.3e], %.3f s, %.2f MB\n",
                tols[c], its[c], itsBJ, static_cast<long long>(F.stats().root_unknowns),
                static_cast<long long>(F.stats().fill_blocks), F.stats().repaired_pivots, asym, ev.minCoeff(),
                ev.maxCoeff(), F.stats().seconds_total, F.stats().bytes / 1e6);
    EXPECT_LT(asym, 1e-12);
    EXPECT_GT(ev.minCoeff(), 0.0);
    EXPECT_GT(its[c], 0);
    // the input-order apply is the cluster-order one permuted
    const MV X = randomMV(n, 3, 9);
    MV Y("Y", n, 3), Xc("Xc", n, 3), Yc("Yc", n, 3);
    const auto& perm = T.perm();
    for (int v = 0; v < 3; ++v)
      for (std::int64_t i = 0; i < n; ++i) Xc(i, v) = X(perm[i], v);
    F.apply(X, Y);
    F.applyClusterOrder(Xc, Yc);
    double d = 0;
    for (int v = 0; v < 3; ++v)
      for (std::int64_t i = 0; i < n; ++i) d = std::max(d, std::abs(Y(perm[i], v) - Yc(i, v)));
    EXPECT_EQ(d, 0.0);
  }
  EXPECT_LT(its[0] * 10, itsBJ);
  EXPECT_LE(its[0], its[1]);
  EXPECT_GT(meanSkeleton[0], meanSkeleton[1]);
}

TEST(SkeletonFactorization, BadInput) {
  const Problem p = gridProblem(12, 0.0);
  const double scale = -p.h * p.h;
  for (double tol : {0.0, 1.0, -1e-5, std::numeric_limits<double>::quiet_NaN()}) {
    SkeletonFactorizationParams sp;
    sp.tolerance = tol;
    try {
      SkeletonFactorization<Device> F(p.K, scale, 0.0, sp);
      ADD_FAILURE() << "no error for Tolerance = " << tol;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("\"Tolerance\""), std::string::npos) << e.what();
    }
  }
  // the wrong sign of the scale: At negative definite, refused by name
  try {
    SkeletonFactorization<Device> F(p.K, -scale, 0.0, SkeletonFactorizationParams());
    ADD_FAILURE() << "no error for a negative definite At";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("SPD"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SkeletonFactorization<Device>(p.K, std::numeric_limits<double>::infinity(), 0.0,
                                             SkeletonFactorizationParams()),
               std::invalid_argument);
  EXPECT_THROW(SkeletonFactorization<Device>(p.K, scale, -1.0, SkeletonFactorizationParams()), std::invalid_argument);
  SkeletonFactorization<Device> F(p.K, scale, 0.0, SkeletonFactorizationParams());
  MV X("X", p.P.n, 2), Y("Y", p.P.n + 1, 2), Z("Z", p.P.n, 3);
  EXPECT_THROW(F.applyClusterOrder(X, Y), std::invalid_argument);
  EXPECT_THROW(F.apply(X, Z), std::invalid_argument);
}
