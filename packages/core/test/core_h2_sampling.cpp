// core_h2_sampling.cpp -- H^2 construction from products (FracH2_H2Sampling.hpp) against
// independent references: the H^2 matrix itself (rebuild), the exact dense kernel matrix,
// the dense product A*A, and the dense inverse of a small shifted operator.
//
// The DD kernel (alpha 1.5, s = 2h) on a 2D uniform grid, eta 0.8, m = 10.
#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <cstdio>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Sampling.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

using CMV = Kokkos::View<const double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

struct Problem {
  Points P;
  double h = 0;
  H2Matrix<Device> A;  // interpolation, m = 10
  Eigen::MatrixXd Kc;  // the exact kernel matrix in CLUSTER order
};

Problem gridProblem(int n1, int m = 10) {
  Problem p;
  p.P = uniformGrid(2, -1.0, 1.0, n1);
  p.h = 2.0 / (n1 - 1);
  const DDKernelForTests k(2, 1.5, 2 * p.h);
  H2Params hp;
  hp.cheb_points = m;
  hp.eta = 0.8;
  hp.leaf_size = 64;
  hp.min_gap = 4 * 2 * p.h;
  p.A = buildH2Matrix<Device>(p.P.x.data(), p.P.n, 2, k, hp);
  const auto& perm = p.A.clusterTree().perm();
  p.Kc.resize(p.P.n, p.P.n);
  for (std::int64_t i = 0; i < p.P.n; ++i)
    for (std::int64_t j = 0; j < p.P.n; ++j)
      p.Kc(i, j) = k(&p.P.x[perm[i] * 2], &p.P.x[perm[j] * 2]);
  return p;
}

Eigen::MatrixXd toEigen(const CMV& X) {
  Eigen::MatrixXd E(X.extent(0), X.extent(1));
  for (std::size_t j = 0; j < X.extent(1); ++j)
    for (std::size_t i = 0; i < X.extent(0); ++i) E(i, j) = X(i, j);
  return E;
}
void fromEigen(const Eigen::MatrixXd& E, const MV& Y) {
  for (std::size_t j = 0; j < Y.extent(1); ++j)
    for (std::size_t i = 0; i < Y.extent(0); ++i) Y(i, j) = E(i, j);
}

/// ||(X - Ref) W||_F / ||Ref W||_F for 8 random W (cluster order).
double relErrorVs(const H2Matrix<Device>& X, const Eigen::MatrixXd& Ref) {
  const std::int64_t n = X.numRows();
  MV W = randomMV(n, 8, 99);
  MV Y("Y", n, 8);
  X.applyClusterOrder(W, Y);
  const Eigen::MatrixXd R = Ref * toEigen(W);
  return (toEigen(Y) - R).norm() / R.norm();
}

double relErrorVsH2(const H2Matrix<Device>& X, const H2Matrix<Device>& Ref) {
  const std::int64_t n = X.numRows();
  MV W = randomMV(n, 8, 98);
  MV Y("Y", n, 8), R("R", n, 8);
  X.applyClusterOrder(W, Y);
  Ref.applyClusterOrder(W, R);
  return (toEigen(Y) - toEigen(R)).norm() / toEigen(R).norm();
}

int maxRank(const H2Matrix<Device>& A) {
  int r = 0;
  for (int x : A.rankHost()) r = std::max(r, x);
  return r;
}

}  // namespace

// The H^2 matrix rebuilt from its own products, in its own bases, is itself (rounding).
TEST(H2Sampling, RebuildsItselfInItsOwnBases) {
  const Problem p = gridProblem(40);
  const auto Ac = compress(p.A, 1e-6);
  SamplingStats st;
  const auto X = sampleH2InBases(
      Ac, [&](const CMV& Xin, const MV& Y) { Ac.applyClusterOrder(Xin, Y); }, SamplingParams{}, &st);
  const double e = relErrorVsH2(X, Ac);
  std::printf("  rebuild of compress(A, 1e-6): error %.2e, %lld product columns, dense colours %d, estimate %.2e\n", e,
              (long long)st.product_columns, st.dense_colors, st.estimated_error);
  EXPECT_LT(e, 1e-12);
  EXPECT_LT(st.estimated_error, 1e-12);
  EXPECT_GT(st.product_columns, 0);
  EXPECT_LT(st.product_columns, p.P.n);  // fewer columns than the dense identity
}

// A (interpolation, operator error ~1e-8) rebuilt from its products in the bases of
// compress(A, eps), then compressed to eps: error vs the exact kernel matrix <= ~2 eps,
// ranks <= 1.3x those of compress(A, eps).
TEST(H2Sampling, RebuildsTheOperatorToTolerance) {
  const Problem p = gridProblem(40);
  for (double eps : {1e-4, 1e-6, 1e-8}) {
    const auto Ac = compress(p.A, eps);
    SamplingStats st;
    const auto X = sampleH2InBases(
        Ac, [&](const CMV& Xin, const MV& Y) { p.A.applyClusterOrder(Xin, Y); }, SamplingParams{}, &st);
    const auto Xc = compress(X, eps);
    const double e = relErrorVs(Xc, p.Kc);
    const double eAc = relErrorVs(Ac, p.Kc);
    std::printf("  eps %.0e: sampled+compressed error %.2e (compress alone %.2e), max rank %d vs %d, %lld columns\n", eps,
                e, eAc, maxRank(Xc), maxRank(Ac), (long long)st.product_columns);
    EXPECT_LT(e, 2 * eps + 2e-8);  // + the interpolation error of A itself (m = 10)
    EXPECT_LE(maxRank(Xc), 1.3 * maxRank(Ac));
  }
}

// A * A (not a kernel matrix of the interpolation) from products, against the dense product.
TEST(H2Sampling, ProductOfTwoOperators) {
  const Problem p = gridProblem(40);
  const auto Ac = compress(p.A, 1e-10);
  const std::int64_t n = p.P.n;
  MV T("T", n, 64);
  const auto X = sampleH2InBases(
      Ac,
      [&](const CMV& Xin, const MV& Y) {
        auto t = Kokkos::subview(T, Kokkos::ALL(), std::make_pair(0, int(Xin.extent(1))));
        p.A.applyClusterOrder(Xin, t);
        p.A.applyClusterOrder(t, Y);
      },
      SamplingParams{});
  const Eigen::MatrixXd K2 = p.Kc * p.Kc;
  const double e = relErrorVs(X, K2);
  std::printf("  A*A from products: error vs dense %.2e\n", e);
  // A*A's far field is not exactly in A's bases (near x near paths): a looser bound.
  EXPECT_LT(e, 1e-4);
}

// The dense inverse of the SPD operator -A h^2 + sigma I (N = 1,600): not a kernel
// matrix at all.  In the operator's own bases (orthogonalised, compressed to 1e-13) it is
// carried only to ~1e-3, whatever m (benchmarks/inverse.md):
// the fixed-basis limit, enough for a preconditioner, and what the probes must report.
TEST(H2Sampling, InverseOfSmallOperator) {
  const Problem p = gridProblem(40);
  const double vol = p.h * p.h;
  const std::int64_t n = p.P.n;
  const Eigen::MatrixXd At = -vol * p.Kc + 1e-2 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::MatrixXd Ainv = At.llt().solve(Eigen::MatrixXd::Identity(n, n));
  const auto Ac = compress(p.A, 1e-13);
  SamplingStats st;
  const auto X = sampleH2InBases(
      Ac, [&](const CMV& Xin, const MV& Y) { fromEigen(Ainv * toEigen(Xin), Y); }, SamplingParams{}, &st);
  const double e = relErrorVs(X, Ainv);
  std::printf("  dense inverse (sigma 1e-2) from products: error %.2e (estimate %.2e), %lld columns\n", e,
              st.estimated_error, (long long)st.product_columns);
  EXPECT_LT(e, 3e-3);
  EXPECT_NEAR(st.estimated_error, e, 0.5 * e + 1e-12);  // the probes estimate the error
}

TEST(H2Sampling, BadInput) {
  const Problem p = gridProblem(20);
  SamplingParams sp;
  sp.block_size = 0;
  const auto Ac = compress(p.A, 1e-6);
  auto M = [&](const CMV& Xin, const MV& Y) { Ac.applyClusterOrder(Xin, Y); };
  try {
    sampleH2InBases(Ac, M, sp);
    FAIL() << "block size 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("Sample block size"), std::string::npos) << e.what();
  }
  // interpolation bases are not orthonormal
  try {
    sampleH2InBases(p.A, M, SamplingParams{});
    FAIL() << "non-orthonormal bases accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("orthonormal"), std::string::npos) << e.what();
  }
}

// ---- sampleH2: bases found from the samples --------------------------------------------

namespace {
template <class F>
H2Matrix<Device> adaptive(const Problem& p, double eps, const F& M, SamplingStats* st = nullptr) {
  SamplingParams sp;
  sp.eps = eps;
  return sampleH2<Device>(p.A.clusterTreePtr(), p.A.blockTreePtr(), M, sp, st);
}
}  // namespace

// A rebuilt from its products with bases found from Gaussian samples: error vs the exact
// kernel matrix <= ~2 eps and ranks <= 1.3x those of compress(A, eps).
TEST(H2SamplingAdaptive, RebuildsTheOperatorToTolerance) {
  const Problem p = gridProblem(40);
  for (double eps : {1e-4, 1e-6, 1e-8}) {
    SamplingStats st;
    const auto X = adaptive(p, eps, [&](const CMV& Xin, const MV& Y) { p.A.applyClusterOrder(Xin, Y); }, &st);
    const auto Xc = compress(X, eps);
    const auto Ac = compress(p.A, eps);
    const double e = relErrorVs(Xc, p.Kc), eraw = relErrorVs(X, p.Kc);
    std::printf("  eps %.0e: sampled error %.2e (compressed %.2e; compress(A) %.2e), max rank %d -> %d vs %d, %lld columns, batches",
                eps, eraw, e, relErrorVs(Ac, p.Kc), maxRank(X), maxRank(Xc), maxRank(Ac), (long long)st.product_columns);
    for (int b : st.batches_per_level) std::printf(" %d", b);
    std::printf("\n");
    EXPECT_LT(e, 2 * eps + 2e-8);
    EXPECT_LE(maxRank(Xc), 1.3 * maxRank(Ac) + 1);
    EXPECT_NEAR(st.estimated_error, eraw, 0.5 * eraw + 2e-8);
  }
}

TEST(H2SamplingAdaptive, ProductAndInverse) {
  const Problem p = gridProblem(40);
  const std::int64_t n = p.P.n;
  {
    MV T("T", n, 64);
    SamplingStats st;
    const auto X = adaptive(p, 1e-7, [&](const CMV& Xin, const MV& Y) {
      auto t = Kokkos::subview(T, Kokkos::ALL(), std::make_pair(0, int(Xin.extent(1))));
      p.A.applyClusterOrder(Xin, t);
      p.A.applyClusterOrder(t, Y);
    }, &st);
    const double e = relErrorVs(X, p.Kc * p.Kc);
    std::printf("  A*A: error %.2e (%lld columns)\n", e, (long long)st.product_columns);
    EXPECT_LT(e, 1e-6);
  }
  const double vol = p.h * p.h;
  for (double sigma : {1e-2, 1e-4}) {
    const Eigen::MatrixXd At = -vol * p.Kc + sigma * Eigen::MatrixXd::Identity(n, n);
    const Eigen::MatrixXd Ainv = At.llt().solve(Eigen::MatrixXd::Identity(n, n));
    for (double eps : {1e-4, 1e-6}) {
      SamplingStats st;
      const auto X = adaptive(p, eps, [&](const CMV& Xin, const MV& Y) { fromEigen(Ainv * toEigen(Xin), Y); }, &st);
      const double e = relErrorVs(X, Ainv);
      std::printf("  inverse sigma %.0e eps %.0e: error %.2e (estimate %.2e), max rank %d, %lld columns\n", sigma, eps, e,
                  st.estimated_error, maxRank(X), (long long)st.product_columns);
      EXPECT_LT(e, 3 * eps);
    }
  }
}
