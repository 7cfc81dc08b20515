// core_hierarchical_factorization.cpp -- the hierarchical factorization At ~ L L^T
// (FracH2_HierarchicalFactorization.hpp) and the sibling-block apply it is built from, against
// dense matrices: the masked product, the exact inverse when nothing is dropped, positive
// definiteness and CG iterations against block Jacobi on the Case 2 matrix, bad input.
//
// At = -h^2 K + sigma I, K the DD kernel matrix (alpha 1.5, s = 2h) on an n x n grid.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cstdio>

#include "FracH2_H2Build.hpp"
#include "FracH2_HierarchicalFactorization.hpp"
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

Eigen::MatrixXd inverseOf(const HierarchicalFactorization<Device>& F, std::int64_t n) {
  return denseOf([&](const MV& X, const MV& Y) { F.applyClusterOrder(X, Y); }, n);
}

}  // namespace

// applySiblingBlocks(l) equals K's dense matrix with every entry outside the blocks between
// the two children of each cluster of level l set to zero, at every level.
TEST(HierarchicalFactorization, SiblingBlocksAreTheMaskedProduct) {
  const Problem p = gridProblem(24);
  const ClusterTree& T = p.K.clusterTree();
  const std::int64_t n = p.P.n;
  const MV X = randomMV(n, 20, 5);
  Eigen::MatrixXd Xd(n, 20);
  for (int v = 0; v < 20; ++v)
    for (std::int64_t i = 0; i < n; ++i) Xd(i, v) = X(i, v);
  for (int l = 0; l < T.leafLevel(); ++l) {
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n, n);
    for (std::int64_t t = ClusterTree::levelBegin(l); t < ClusterTree::levelBegin(l) + ClusterTree::levelSize(l); ++t) {
      const std::int64_t c1 = 2 * t + 1, c2 = 2 * t + 2;
      if (T.size(c1) == 0 || T.size(c2) == 0) continue;
      M.block(T.begin(c1), T.begin(c2), T.size(c1), T.size(c2)) =
          p.Kd.block(T.begin(c1), T.begin(c2), T.size(c1), T.size(c2));
      M.block(T.begin(c2), T.begin(c1), T.size(c2), T.size(c1)) =
          p.Kd.block(T.begin(c2), T.begin(c1), T.size(c2), T.size(c1));
    }
    MV Y("Y", n, 20);
    p.K.applySiblingBlocks(X, Y, l);
    Eigen::MatrixXd Yd(n, 20);
    for (int v = 0; v < 20; ++v)
      for (std::int64_t i = 0; i < n; ++i) Yd(i, v) = Y(i, v);
    const Eigen::MatrixXd ref = M * Xd;
    const double err = (Yd - ref).norm() / std::max(1e-300, ref.norm());
    std::printf("  level %d: ||K_sib X - masked K X|| / ||.|| = %.2e (||.|| = %.3e)\n", l, err, ref.norm());
    EXPECT_LT(err, 1e-12) << "level " << l;
  }
  // the sibling blocks of all levels and the leaves' diagonal blocks make up K
  MV Y("Y", n, 20), S("S", n, 20);
  for (int l = 0; l < T.leafLevel(); ++l) {
    p.K.applySiblingBlocks(X, S, l);
    for (int v = 0; v < 20; ++v)
      for (std::int64_t i = 0; i < n; ++i) Y(i, v) += S(i, v);
  }
  Eigen::MatrixXd D = p.Kd;
  for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t)
    D.block(T.begin(t), T.begin(t), T.size(t), T.size(t)).setZero();
  Eigen::MatrixXd Yd(n, 20);
  for (int v = 0; v < 20; ++v)
    for (std::int64_t i = 0; i < n; ++i) Yd(i, v) = Y(i, v);
  EXPECT_LT((Yd - D * Xd).norm() / (D * Xd).norm(), 1e-12);
}

// With nothing dropped (tolerance 1e-13, ranks up to the cluster sizes) on a well-conditioned
// At (sigma a tenth of its largest eigenvalue), L L^T is At: the inverse to the resolution of
// the bases' Gram matrices (singular values below ~1e-8 of the largest are rounding there).
TEST(HierarchicalFactorization, ExactWhenNothingIsDropped) {
  const Problem p = gridProblem(24);
  const std::int64_t n = p.P.n;
  const double scale = -p.h * p.h;
  const Eigen::MatrixXd A0 = scale * p.Kd;
  const double lmax = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (A0 + A0.transpose())).eigenvalues().maxCoeff();
  const double sigma = 0.1 * lmax;
  HierarchicalFactorizationParams hp;
  hp.tolerance = 1e-13;
  hp.max_rank = static_cast<int>(n);
  HierarchicalFactorization<Device> F(p.K, scale, sigma, hp);
  const Eigen::MatrixXd At = A0 + sigma * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd Mi = inverseOf(F, n);
  const double err = (Mi * At - Eigen::MatrixXd::Identity(n, n)).norm() / std::sqrt(double(n));
  std::printf("  ||M^-1 At - I||_F / sqrt(N) = %.2e, capped %d, clamped %d, largest scaled value %.3f\n", err,
              F.stats().capped_nodes, F.stats().clamped_values, F.stats().largest_scaled_value);
  EXPECT_LT(err, 1e-6);
  EXPECT_EQ(F.stats().capped_nodes, 0);
  EXPECT_EQ(F.stats().clamped_values, 0);
}

// The Case 2 matrix (sigma = 0, cond ~1e6): with the compensation, M^-1 is SPD (symmetric,
// positive eigenvalues, nothing capped) and at tolerance 0.01 cuts CG's iterations to 1e-10 to
// less than a third of block Jacobi's on the same leaves; a looser tolerance gives lower ranks and
// more iterations.  (Without the compensation: printed only.)  Input order = cluster order permuted.
TEST(HierarchicalFactorization, PositiveDefinitePreconditionerOfTheCase2Matrix) {
  const Problem p = gridProblem(40);
  const std::int64_t n = p.P.n;
  const double scale = -p.h * p.h;
  const Eigen::MatrixXd A0 = scale * p.Kd;
  const Eigen::VectorXd b = Eigen::VectorXd::Ones(n);
  // block Jacobi on the leaves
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
  int its[3] = {0, 0, 0};
  int rank[3] = {0, 0, 0};
  const double tols[3] = {0.01, 0.3, 0.01};
  for (int c = 0; c < 3; ++c) {
    HierarchicalFactorizationParams hp;
    hp.tolerance = tols[c];
    hp.compensate = c < 2;
    HierarchicalFactorization<Device> F(p.K, scale, 0.0, hp);
    const Eigen::MatrixXd Mi = inverseOf(F, n);
    const double asym = (Mi - Mi.transpose()).norm() / Mi.norm();
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(0.5 * (Mi + Mi.transpose())).eigenvalues();
    its[c] = pcg(A0, [&](const Eigen::VectorXd& r) { return Eigen::VectorXd(Mi * r); }, b, 1e-10);
    rank[c] = *std::max_element(F.stats().max_rank_per_level.begin(), F.stats().max_rank_per_level.end());
    std::printf("  tolerance %.2f%s: CG %d iterations (block Jacobi %d), max rank %d, %lld product columns, "
                "asymmetry %.1e, eigenvalues of M^-1 in [%.3e, %.3e], %.2f s, %.1f MB\n",
                tols[c], c < 2 ? "" : " (no compensation)", its[c], itsBJ, rank[c], static_cast<long long>(F.stats().product_columns), asym, ev.minCoeff(),
                ev.maxCoeff(), F.stats().seconds_total, F.stats().bytes / 1e6);
    if (c >= 2) continue;
    EXPECT_LT(asym, 1e-12);
    EXPECT_GT(ev.minCoeff(), 0.0);
    EXPECT_GT(its[c], 0);
    EXPECT_EQ(F.stats().clamped_values, 0);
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
  EXPECT_LT(its[0] * 3, itsBJ);
  EXPECT_LT(its[0], its[1]);
  EXPECT_GT(rank[0], rank[1]);
}

TEST(HierarchicalFactorization, BadInput) {
  const Problem p = gridProblem(12);
  const double scale = -p.h * p.h;
  auto expectMessage = [&](const HierarchicalFactorizationParams& hp, const char* what) {
    try {
      HierarchicalFactorization<Device> F(p.K, scale, 0.0, hp);
      ADD_FAILURE() << "no error for " << what;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  HierarchicalFactorizationParams hp;
  hp.tolerance = 0.0;
  expectMessage(hp, "\"Tolerance\"");
  hp.tolerance = 1.0;
  expectMessage(hp, "\"Tolerance\"");
  hp = HierarchicalFactorizationParams();
  hp.max_rank = 0;
  expectMessage(hp, "\"Maximum rank\"");
  hp = HierarchicalFactorizationParams();
  hp.oversampling = 1;
  expectMessage(hp, "\"Oversampling\"");
  // the wrong sign of the scale: a leaf block that is not positive definite, named
  EXPECT_THROW(HierarchicalFactorization<Device>(p.K, -scale, 0.0, HierarchicalFactorizationParams()),
               std::runtime_error);
  HierarchicalFactorization<Device> F(p.K, scale, 0.0, HierarchicalFactorizationParams());
  MV X("X", p.P.n, 2), Y("Y", p.P.n + 1, 2);
  EXPECT_THROW(F.applyClusterOrder(X, Y), std::invalid_argument);
  EXPECT_THROW(F.applyClusterOrder(X, X), std::invalid_argument);
}
