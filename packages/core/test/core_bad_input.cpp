// core_bad_input.cpp -- every bad input gives std::invalid_argument naming the parameter.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "FracH2_H2Build.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

template <class F>
std::string invalidArgumentMessage(F&& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  } catch (...) {
    return "WRONG EXCEPTION TYPE";
  }
  return "NO EXCEPTION";
}

#define EXPECT_INVALID(expr, ...)                                         \
  do {                                                                    \
    const std::string msg = invalidArgumentMessage([&] { (void)(expr); }); \
    for (const char* w : {__VA_ARGS__})                                   \
      EXPECT_NE(msg.find(w), std::string::npos) << "message: " << msg << "\n(missing '" << w << "')"; \
  } while (0)

H2Params params(int m = 4, std::int64_t leaf = 16, double eta = 0.8) {
  H2Params p;
  p.cheb_points = m;
  p.leaf_size = leaf;
  p.eta = eta;
  return p;
}

}  // namespace

TEST(CoreBadInput, Eta) {
  Points P = randomCloud(2, 200, -1, 1);
  TestGaussianKernel k(2, 0.5);
  for (double eta : {0.0, -0.5, std::numeric_limits<double>::quiet_NaN(),
                     std::numeric_limits<double>::infinity()})
    EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(4, 16, eta)), "\"Eta\"", "> 0");
  ClusterTree T(P.x.data(), P.n, 2);
  BlockTreeParams bp;
  bp.eta = 0.0;
  EXPECT_INVALID(BlockTree(T, bp), "\"Eta\"", "expected a finite number > 0");
}

TEST(CoreBadInput, MinimumGap) {
  Points P = randomCloud(2, 200, -1, 1);
  TestGaussianKernel k(2, 0.5);
  for (double gap : {-1e-3, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    H2Params p = params(4, 16);
    p.min_gap = gap;
    EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, p), "\"Minimum gap\"", "expected a finite number >= 0");
  }
}

TEST(CoreBadInput, LeafSize) {
  Points P = randomCloud(2, 200, -1, 1);
  TestGaussianKernel k(2, 0.5);
  for (std::int64_t leaf : {0, -3})
    EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(4, leaf)), "\"Leaf size\"", ">= 1");
}

TEST(CoreBadInput, ChebPoints) {
  Points P = randomCloud(2, 200, -1, 1);
  TestGaussianKernel k(2, 0.5);
  for (int m : {0, -1})
    EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(m)),
                   "\"Chebyshev points per dimension\"", ">= 1");
}

TEST(CoreBadInput, ChebPointsTooLargeForMemory) {
  // m = 300 in 2D: rank 90,000 for the clusters of more than 90,000 points (the two of level
  // 1 of 300,000 points: a 90,000 x 90,000 transfer is 65 GB): refused before allocating,
  // with the estimate and what is available.
  Points P = randomCloud(2, 300000, -1, 1);
  TestGaussianKernel k(2, 0.5);
  EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(300, 64)),
                 "\"Chebyshev points per dimension\" m = 300", "needs an estimated", "available",
                 "MemAvailable");
  // A rank beyond any cluster's size is no error: every node is a point node (its own points
  // as its grid, FracH2_H2Build.hpp), the matrix is the kernel matrix itself.  3D, m = 2000
  // (m^d = 8e9, beyond any int), 100 points.
  Points Q = randomCloud(3, 100, -1, 1);
  TestGaussianKernel k3(3, 0.5);
  auto A = buildH2Matrix<Device>(Q.x.data(), Q.n, 3, k3, params(2000, 16));
  for (std::int64_t t = 0; t < A.clusterTree().numNodes(); ++t) EXPECT_EQ(A.rankHost()[t], A.clusterTree().size(t));
  MV X = randomMV(Q.n, 1, 2), Y("Y", Q.n, 1);
  A.apply(X, Y);
  std::vector<std::int64_t> rows(Q.n);
  for (std::int64_t i = 0; i < Q.n; ++i) rows[i] = i;
  EXPECT_LT(relError(Y, exactRows(k3, Q, X, rows), rows), 1e-13);
  // The estimate itself.
  ClusterTree T(P.x.data(), P.n, 2);
  BlockTree B(T);
  const auto e = estimateH2Memory(T, B, std::vector<double>(T.numNodes(), 100.0), false);
  EXPECT_DOUBLE_EQ(e.basis, 8.0 * 100 * P.n);
  // Dense: every block (non-symmetric), or each symmetric pair once (diagonal blocks + half
  // of the off-diagonal ones), counted here from the block tree.
  double all = 0, diag = 0;
  const std::int64_t lb = ClusterTree::levelBegin(T.leafLevel());
  for (std::int64_t i = 0; i < T.numLeaves(); ++i)
    for (auto b = B.denseRowPtr()[i]; b < B.denseRowPtr()[i + 1]; ++b) {
      const double sz = double(T.size(lb + i)) * double(T.size(B.denseCol()[b]));
      all += sz;
      if (B.denseCol()[b] == lb + i) diag += sz;
    }
  EXPECT_DOUBLE_EQ(e.dense, 8.0 * all);
  const auto es = estimateH2Memory(T, B, std::vector<double>(T.numNodes(), 100.0), true);
  EXPECT_DOUBLE_EQ(es.dense, 8.0 * (diag + 0.5 * (all - diag)));
  EXPECT_DOUBLE_EQ(es.coupling, 0.5 * e.coupling);  // no admissible pair is diagonal
  EXPECT_DOUBLE_EQ(e.coupling, 8.0 * 100 * 100 * B.numCouplingTotal());
  EXPECT_GT(e.total(), e.coupling + e.basis + e.dense + e.transfer);
}

TEST(CoreBadInput, NonFiniteCoordinates) {
  Points P = randomCloud(2, 300, -1, 1);
  TestGaussianKernel k(2, 0.5);
  P.x[2 * 137 + 1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params()), "point 137", "non-finite");
  P.x[2 * 137 + 1] = 0.0;
  P.x[2 * 5] = -std::numeric_limits<double>::infinity();
  EXPECT_INVALID(ClusterTree(P.x.data(), P.n, 2), "point 5", "non-finite");
}

TEST(CoreBadInput, AllPointsIdentical) {
  std::vector<double> x(2 * 100, 0.3);
  TestGaussianKernel k(2, 0.5);
  EXPECT_INVALID(buildH2Matrix<Device>(x.data(), 100, 2, k, params()), "all 100 points are identical");
}

TEST(CoreBadInput, NoPointsAndBadDimension) {
  std::vector<double> x(6, 0.0);
  TestGaussianKernel k(2, 0.5);
  EXPECT_INVALID(buildH2Matrix<Device>(x.data(), 0, 2, k, params()), "N = 0", "N >= 1");
  EXPECT_INVALID(ClusterTree(x.data(), 1, 4), "dimension d = 4", "1, 2 or 3");
  // Kernel of the wrong dimension.
  Points P = randomCloud(3, 100, -1, 1);
  EXPECT_INVALID(buildH2Matrix<Device>(P.x.data(), P.n, 3, k, params()), "kernel dimension 2",
                 "expected 3");
}

TEST(CoreBadInput, ApplyShapes) {
  Points P = randomCloud(2, 300, -1, 1);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params());
  MV X("X", P.n, 2), Y("Y", P.n, 3), Z("Z", P.n - 1, 2);
  EXPECT_INVALID(A.apply(X, Y), "X is 300 x 2", "Y is 300 x 3", "expected both 300 x nv");
  EXPECT_INVALID(A.apply(Z, Z), "expected both 300 x nv");
  EXPECT_INVALID(A.applyClusterOrder(X, Y), "expected both 300 x nv");
  H2Matrix<Device> empty;
  EXPECT_INVALID(empty.apply(X, X), "empty");
}

TEST(CoreBadInput, TeamVectorLength) {
  Points P = randomCloud(2, 300, -1, 1);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params());
  for (int lanes : {0, -1, 3, 12, 64}) {
    const std::string given = "lanes = " + std::to_string(lanes);
    EXPECT_INVALID(A.setTeamVectorLength(lanes), "setTeamVectorLength", given.c_str(), "a power of two in [1, 32]");
  }
  EXPECT_EQ(A.teamVectorLength(), H2Matrix<Device>::kDefaultTeamVectorLength);  // nothing changed
  A.setTeamVectorLength(16);
  EXPECT_EQ(A.teamVectorLength(), 16);
}

// GPU memory: the refusal before allocation names what, the bytes needed and both of the card's
// numbers (free, total); a host-only build has no device to ask (no check, no device error).
TEST(CoreBadInput, DeviceMemoryRefusalNamesBothNumbers) {
  DeviceMemory card;
  card.free = std::int64_t(3) << 30;    // 3 GiB free
  card.total = std::int64_t(80) << 30;  // of 80 GiB
  EXPECT_INVALID(requireDeviceMemoryFits(4.0 * (1 << 30), card, "the test's matrix", "expected fewer points", true),
                 "the test's matrix needs an estimated 4.00 GiB of GPU memory", "only 3.00 GiB of the card's 80.00 GiB",
                 "expected fewer points");
  EXPECT_NO_THROW(requireDeviceMemoryFits(2.0 * (1 << 30), card, "the test's matrix", "expected fewer points"));
  card.free = -1;  // unknown: no check
  EXPECT_NO_THROW(requireDeviceMemoryFits(1e30, card, "the test's matrix", "expected fewer points"));
#ifndef KOKKOS_ENABLE_CUDA
  EXPECT_EQ(deviceMemory().free, -1);
  EXPECT_NO_THROW(requireDeviceMemory(1e30, "anything", "anything"));
  EXPECT_NO_THROW(checkDeviceErrors("anything"));
  static_assert(!isDeviceOnlyMemory<Kokkos::HostSpace>(), "host memory is not device-only");
#endif
}

// A kernel with a NaN at one far pair and one with an infinite self-interaction: a clear
// error naming the kernel, not a silently wrong matrix.
namespace {
struct NanKernel {
  int dim() const { return 2; }
  double operator()(const double* x, const double* y) const {
    const double r2 = (x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]);
    if (x[0] > 0.9 && y[0] < -0.9) return std::numeric_limits<double>::quiet_NaN();
    return std::exp(-r2);
  }
};
struct InfKernel {
  int dim() const { return 2; }
  double operator()(const double* x, const double* y) const {
    const double r2 = (x[0] - y[0]) * (x[0] - y[0]) + (x[1] - y[1]) * (x[1] - y[1]);
    return r2 == 0 ? std::numeric_limits<double>::infinity() : std::exp(-r2);
  }
};
}  // namespace

TEST(CoreBadInput, NonFiniteKernelValues) {
  const Points P = uniformGrid(2, -1.0, 1.0, 24);
  H2Params hp;
  hp.cheb_points = 6;
  for (int which = 0; which < 2; ++which) {
    try {
      if (which == 0)
        buildH2Matrix<Device>(P.x.data(), P.n, 2, NanKernel{}, hp);
      else
        buildH2Matrix<Device>(P.x.data(), P.n, 2, InfKernel{}, hp);
      ADD_FAILURE() << "a non-finite kernel value was accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("non-finite"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("kernel"), std::string::npos) << e.what();
    }
  }
}
