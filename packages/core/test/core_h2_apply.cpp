// core_h2_apply.cpp -- apply semantics: multi-vector == column by column, alpha/beta
// (Tpetra: beta == 0 overwrites NaN), input vs cluster order, aliasing, dense-only
// matrices, non-symmetric kernels, memory accounting, structure report.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Slice.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

H2Params params(int m, std::int64_t leaf = 32, double eta = 0.8) {
  H2Params p;
  p.cheb_points = m;
  p.leaf_size = leaf;
  p.eta = eta;
  return p;
}

double maxAbsDiff(const MV& a, const MV& b) {
  double m = 0.0;
  for (std::size_t v = 0; v < a.extent(1); ++v)
    for (std::size_t i = 0; i < a.extent(0); ++i) m = std::max(m, std::fabs(a(i, v) - b(i, v)));
  return m;
}
double maxAbs(const MV& a) {
  double m = 0.0;
  for (std::size_t v = 0; v < a.extent(1); ++v)
    for (std::size_t i = 0; i < a.extent(0); ++i) m = std::max(m, std::fabs(a(i, v)));
  return m;
}

}  // namespace

TEST(CoreH2Apply, SmallExactAgainstDense) {
  // N = 3000 random points, Gaussian kernel, all rows compared.
  Points P = randomCloud(2, 3000, -1, 1, 5);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(10));
  MV X = randomMV(P.n, 2), Y("Y", P.n, 2);
  A.apply(X, Y);
  std::vector<std::int64_t> rows(P.n);
  for (std::int64_t i = 0; i < P.n; ++i) rows[i] = i;
  const double err = relError(Y, exactRows(k, P, X, rows), rows);
  std::printf("random 2D N=3000 Gaussian m=10: rel error %.3e (coupling blocks %lld)\n", err,
              (long long)A.blockTree().numCouplingTotal());
  EXPECT_LT(err, 1e-6);
  EXPECT_GT(A.blockTree().numCouplingTotal(), 0);
}

// The host single-vector block kernel (four rows per pass, vector lanes, a scalar tail,
// the transposed product of a symmetric pair in the same pass) against the naive sums,
// for block shapes that exercise every tail: rows not a multiple of 4, columns not a
// multiple of the vector width, single rows and columns.
TEST(CoreH2Apply, HostSingleVectorBlockKernel) {
  std::uint64_t seed = 12345;
  auto rnd = [&seed]() {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  for (int nr : {1, 3, 4, 5, 7, 64, 100})
    for (int nc : {1, 2, 3, 5, 8, 63, 100}) {
      std::vector<double> M(std::size_t(nr) * nc), xc(nc), xr(nr), y(nr), w(nc, 7.0), y2(nr);
      for (auto& v : M) v = rnd();
      for (auto& v : xc) v = rnd();
      for (auto& v : xr) v = rnd();
      for (auto& v : y) v = rnd();
      y2 = y;
      std::vector<double> yref(y), wref(nc, 0.0);
      for (int a = 0; a < nr; ++a)
        for (int j = 0; j < nc; ++j) {
          yref[a] += M[std::size_t(a) * nc + j] * xc[j];
          wref[j] += M[std::size_t(a) * nc + j] * xr[a];
        }
      detail::blockProduct1<true>(M.data(), nr, nc, xc.data(), y.data(), xr.data(), w.data());
      detail::blockProduct1<false>(M.data(), nr, nc, xc.data(), y2.data());
      for (int a = 0; a < nr; ++a) {
        ASSERT_NEAR(y[a], yref[a], 1e-13) << nr << "x" << nc << " row " << a;
        ASSERT_NEAR(y2[a], yref[a], 1e-13) << nr << "x" << nc << " row " << a << " (direct only)";
      }
      for (int j = 0; j < nc; ++j) ASSERT_NEAR(w[j], wref[j], 1e-13) << nr << "x" << nc << " column " << j;
    }
}

// The host many-vector kernel for CPUs with AVX2/FMA (run-time dispatch) against the naive
// sums: the stored block and its transpose read in place (strides), rows not a multiple of
// four, any column count.  Skipped where the CPU (or FRACH2_HOST_ISA=generic) says no.
TEST(CoreH2Apply, HostAvx2MultiVectorKernel) {
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  if (!detail::hostHasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU (or FRACH2_HOST_ISA=generic)";
  constexpr int K = detail::kVecBlock;
  std::uint64_t seed = 777;
  auto rnd = [&seed]() {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  for (const bool transposed : {false, true})
    for (int nr : {1, 3, 4, 5, 7, 64, 100})
      for (int nc : {1, 2, 5, 63, 100}) {
        // M(a, j) = B[a*nc + j] (stored block nr x nc) or B[j*nr + a] (stored nc x nr, read transposed).
        std::vector<double> B(std::size_t(nr) * nc), XT(std::size_t(nc) * K);
        for (auto& v : B) v = rnd();
        for (auto& v : XT) v = rnd();
        const std::ptrdiff_t ldo = nr + 3;
        std::vector<double> out(std::size_t(ldo) * K);
        for (auto& v : out) v = rnd();
        std::vector<double> ref(out);
        for (int a = 0; a < nr; ++a)
          for (int q = 0; q < K; ++q)
            for (int j = 0; j < nc; ++j)
              ref[a + q * ldo] += (transposed ? B[std::size_t(j) * nr + a] : B[std::size_t(a) * nc + j]) * XT[j * K + q];
        detail::blockTimesVectors8Avx2(B.data(), transposed ? 1 : nc, transposed ? nr : 1, nr, nc, XT.data(),
                                       out.data(), ldo);
        for (std::size_t i = 0; i < out.size(); ++i)
          ASSERT_NEAR(out[i], ref[i], 1e-13) << nr << "x" << nc << (transposed ? " transposed" : "") << " entry " << i;
      }
#else
  GTEST_SKIP() << "no run-time ISA dispatch in this build";
#endif
}

// The row-major panel kernels of the host many-vector apply (AVX2, and AVX-512 where the
// CPU has it) against the naive sums: 1-5 panels (the 512-bit kernel's 4-, 2- and 1-panel
// paths), the stored block and its transpose, rows not a multiple of four, padded rows.
TEST(CoreH2Apply, HostPanelKernels) {
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  if (!detail::hostHasAvx2Fma()) GTEST_SKIP() << "no AVX2/FMA on this CPU (or FRACH2_HOST_ISA=generic)";
  constexpr int K = detail::kVecBlock;
  std::uint64_t seed = 4242;
  auto rnd = [&seed]() {
    seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(seed >> 11) / double(1ULL << 53) - 0.5;
  };
  int checked512 = 0;
  for (const bool wide : {false, true}) {
    if (wide && !detail::hostHasAvx512()) continue;
    for (const bool transposed : {false, true})
      for (int np : {1, 2, 3, 4, 5})
        for (int nr : {1, 3, 4, 6, 45})
          for (int nc : {1, 7, 44}) {
            const std::ptrdiff_t xld = np * K + 8, old = np * K + 16;  // padded row strides
            std::vector<double> B(std::size_t(nr) * nc), XP(std::size_t(nc) * xld), OP(std::size_t(nr) * old);
            for (auto& v : B) v = rnd();
            for (auto& v : XP) v = rnd();
            for (auto& v : OP) v = rnd();
            std::vector<double> ref(OP);
            for (int a = 0; a < nr; ++a)
              for (int q = 0; q < np * K; ++q)
                for (int j = 0; j < nc; ++j)
                  ref[a * old + q] += (transposed ? B[std::size_t(j) * nr + a] : B[std::size_t(a) * nc + j]) *
                                      XP[j * xld + q];
            const std::ptrdiff_t rs = transposed ? 1 : nc, cs = transposed ? nr : 1;
            if (wide)
              detail::blockTimesPanelsAvx512(B.data(), rs, cs, nr, nc, XP.data(), xld, OP.data(), old, np);
            else
              detail::blockTimesPanelsAvx2(B.data(), rs, cs, nr, nc, XP.data(), xld, OP.data(), old, np);
            checked512 += wide;
            for (std::size_t i = 0; i < OP.size(); ++i)
              ASSERT_NEAR(OP[i], ref[i], 1e-12) << (wide ? "avx512 " : "avx2 ") << np << " panels, " << nr << "x"
                                                << nc << (transposed ? " transposed" : "") << " entry " << i;
          }
  }
  if (detail::hostHasAvx512()) EXPECT_GT(checked512, 0);
  // The one-vector kernel (the host apply of one vector), both orientations, against naive sums;
  // sizes across its 4-row, 16- and 4-output and scalar remainders, strided blocks (rs > nc).
  for (const bool transposed : {false, true})
    for (int nr : {1, 3, 4, 7, 16, 21, 45, 64})
      for (int nc : {1, 3, 5, 44, 64}) {
        const std::ptrdiff_t pad = 3, rs = transposed ? 1 : nc + pad, cs = transposed ? nr + pad : 1;
        std::vector<double> B(std::size_t(std::max<std::ptrdiff_t>(nr * rs, nc * cs)) + 8), x(nc), y(nr);
        for (auto& v : B) v = rnd();
        for (auto& v : x) v = rnd();
        for (auto& v : y) v = rnd();
        std::vector<double> ref(y);
        for (int a = 0; a < nr; ++a)
          for (int j = 0; j < nc; ++j) ref[a] += B[a * rs + j * cs] * x[j];
        detail::blockTimesVectorAvx2(B.data(), rs, cs, nr, nc, x.data(), y.data());
        for (int a = 0; a < nr; ++a)
          ASSERT_NEAR(y[a], ref[a], 1e-12) << "one vector, " << nr << "x" << nc << (transposed ? " transposed" : "")
                                           << " row " << a;
      }
#else
  GTEST_SKIP() << "no run-time ISA dispatch in this build";
#endif
}

TEST(CoreH2Apply, MultiVectorEqualsColumnByColumn) {
  Points P = uniformGrid(2, -1, 1, 45);
  TestGaussianKernel k(2, 0.3);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(6));
  // nv = 43 and 19: with AVX2/FMA and more than one host thread, column ranges of whole
  // 8-vector blocks on host threads (FracH2_H2ApplyHost.hpp; 43 = 24 + 19, 19 = 16 + 3: a
  // range with a remainder and one of 3 vectors), else blocks of 8 vectors by the Kokkos
  // host kernels + the rest by the few-vector paths; nv = 11 (one block of 8 by the Kokkos
  // host multi-vector kernel + 3); nv = 5 (few-vector paths only, after larger applies:
  // reused work arrays).  The columns by the single-vector kernels: a second method.
  for (int nv : {43, 19, 11, 5}) {
    MV X = randomMV(P.n, nv, 9), Y("Y", P.n, nv);
    A.apply(X, Y);
    const double scale = maxAbs(Y);
    ASSERT_GT(scale, 0.0);
    for (int v = 0; v < nv; ++v) {
      MV x1("x1", P.n, 1), y1("y1", P.n, 1);
      for (std::int64_t i = 0; i < P.n; ++i) x1(i, 0) = X(i, v);
      A.apply(x1, y1);
      for (std::int64_t i = 0; i < P.n; ++i)
        ASSERT_NEAR(Y(i, v), y1(i, 0), 1e-13 * scale) << "nv " << nv << " column " << v << " row " << i;
    }
    // Cluster-order variant with many vectors, too.
    MV Xc("Xc", P.n, nv), Yc("Yc", P.n, nv);
    const auto& perm = A.clusterTree().perm();
    for (int v = 0; v < nv; ++v)
      for (std::int64_t c = 0; c < P.n; ++c) Xc(c, v) = X(perm[c], v);
    A.applyClusterOrder(Xc, Yc);
    for (int v = 0; v < nv; ++v)
      for (std::int64_t c = 0; c < P.n; ++c) ASSERT_EQ(Yc(c, v), Y(perm[c], v));
  }
}

// Many vectors (>= 8: the host block kernels, AVX2/FMA where the CPU has it, sweeps
// included) on the shapes the test above does not reach: rank 4 below the leaf size (the
// scratch of the transposed vectors sized by the leaves), a rank not a multiple of 4, a
// non-symmetric kernel (no pairs stored once), and a matrix of dense blocks only.
TEST(CoreH2Apply, MultiVectorOtherShapes) {
  Points P = randomCloud(2, 1500, -1, 1, 4);
  TestGaussianKernel k(2, 0.3);
  TestNonsymKernel kn(2);
  Points few = randomCloud(2, 20, -1, 1, 5);
  struct Case {
    const char* what;
    H2Matrix<Device> A;
    std::int64_t n;
  };
  std::vector<Case> cases;
  cases.push_back({"rank 4 < leaf 32", buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(2)), P.n});
  cases.push_back({"rank 25, leaf 20", buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(5, 20)), P.n});
  cases.push_back({"non-symmetric", buildH2Matrix<Device>(P.x.data(), P.n, 2, kn, params(6)), P.n});
  cases.push_back({"dense only", buildH2Matrix<Device>(few.x.data(), few.n, 2, k, params(4)), few.n});
  for (const auto& c : cases)
    for (int nv : {8, 13, 37}) {  // 37: the host-thread path where it applies (see above)
      MV X = randomMV(c.n, nv, 17), Y("Y", c.n, nv);
      c.A.apply(X, Y);
      const double scale = maxAbs(Y);
      ASSERT_GT(scale, 0.0) << c.what;
      for (int v = 0; v < nv; ++v) {
        MV x1("x1", c.n, 1), y1("y1", c.n, 1);
        for (std::int64_t i = 0; i < c.n; ++i) x1(i, 0) = X(i, v);
        c.A.apply(x1, y1);
        for (std::int64_t i = 0; i < c.n; ++i)
          ASSERT_NEAR(Y(i, v), y1(i, 0), 1e-13 * scale) << c.what << ", nv " << nv << " column " << v << " row " << i;
      }
    }
}

TEST(CoreH2Apply, AlphaBetaSemantics) {
  Points P = randomCloud(3, 1500, -1, 1, 4);
  TestGaussianKernel k(3, 0.7);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 3, k, params(4));
  const int nv = 3;
  MV X = randomMV(P.n, nv, 1), KX("KX", P.n, nv);
  A.apply(X, KX);  // defaults: alpha 1, beta 0
  const double scale = maxAbs(KX);
  ASSERT_GT(scale, 0.0);
  // General alpha, beta.
  MV Y0 = randomMV(P.n, nv, 2), Y("Y", P.n, nv);
  Kokkos::deep_copy(Y, Y0);
  A.apply(X, Y, 2.5, -0.5);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < P.n; ++i)
      ASSERT_NEAR(Y(i, v), -0.5 * Y0(i, v) + 2.5 * KX(i, v), 1e-13 * scale);
  // beta == 0 overwrites NaN and Inf.
  Kokkos::deep_copy(Y, std::numeric_limits<double>::quiet_NaN());
  Y(0, 0) = std::numeric_limits<double>::infinity();
  A.apply(X, Y, -3.0, 0.0);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < P.n; ++i) {
      ASSERT_TRUE(std::isfinite(Y(i, v)));
      ASSERT_NEAR(Y(i, v), -3.0 * KX(i, v), 1e-13 * scale);
    }
  // alpha == 0: Y = beta Y, X not read (NaN in X does not leak).
  MV Xnan("Xnan", P.n, nv);
  Kokkos::deep_copy(Xnan, std::numeric_limits<double>::quiet_NaN());
  Kokkos::deep_copy(Y, Y0);
  A.apply(Xnan, Y, 0.0, 2.0);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < P.n; ++i) ASSERT_EQ(Y(i, v), 2.0 * Y0(i, v));
  // alpha == 0 and beta == 0: zeros even over NaN.
  Kokkos::deep_copy(Y, std::numeric_limits<double>::quiet_NaN());
  A.apply(X, Y, 0.0, 0.0);
  EXPECT_EQ(maxAbs(Y), 0.0);
  // beta == 1 accumulates.
  Kokkos::deep_copy(Y, KX);
  A.apply(X, Y, 1.0, 1.0);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < P.n; ++i) ASSERT_NEAR(Y(i, v), 2.0 * KX(i, v), 1e-13 * scale);
}

TEST(CoreH2Apply, ClusterOrderAndAliasing) {
  Points P = clusteredCloud(2, 2000, 8);
  TestGaussianKernel k(2, 0.2);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(6, 16));
  const int nv = 2;
  MV X = randomMV(P.n, nv, 3), Y("Y", P.n, nv);
  A.apply(X, Y);
  const auto& perm = A.clusterTree().perm();
  MV Xc("Xc", P.n, nv), Yc("Yc", P.n, nv);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t c = 0; c < P.n; ++c) Xc(c, v) = X(perm[c], v);
  A.applyClusterOrder(Xc, Yc);
  for (int v = 0; v < nv; ++v)
    for (std::int64_t c = 0; c < P.n; ++c) ASSERT_EQ(Yc(c, v), Y(perm[c], v));
  // In place: X and Y the same View.
  MV Z("Z", P.n, nv);
  Kokkos::deep_copy(Z, X);
  A.apply(Z, Z);
  EXPECT_EQ(maxAbsDiff(Z, Y), 0.0);
  Kokkos::deep_copy(Z, Xc);
  A.applyClusterOrder(Z, Z, 1.0, 0.0);
  EXPECT_EQ(maxAbsDiff(Z, Yc), 0.0);
}

TEST(CoreH2Apply, SmallerThanOneLeafIsDense) {
  Points P = randomCloud(2, 50, -1, 1, 12);
  TestGaussianKernel k(2, 0.5);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(10, 64));
  EXPECT_EQ(A.clusterTree().numLevels(), 1);
  EXPECT_EQ(A.blockTree().numCouplingTotal(), 0);
  EXPECT_EQ(A.topCouplingLevel(), -1);
  MV X = randomMV(P.n, 1), Y("Y", P.n, 1);
  A.apply(X, Y);
  std::vector<std::int64_t> rows(P.n);
  for (std::int64_t i = 0; i < P.n; ++i) rows[i] = i;
  EXPECT_LT(relError(Y, exactRows(k, P, X, rows), rows), 1e-14);
  // One point.
  Points one = randomCloud(3, 1, -1, 1);
  TestGaussianKernel k3(3, 0.5);
  auto B = buildH2Matrix<Device>(one.x.data(), 1, 3, k3, params(3));
  MV x1("x", 1, 1), y1("y", 1, 1);
  x1(0, 0) = 2.0;
  B.apply(x1, y1);
  EXPECT_DOUBLE_EQ(y1(0, 0), 2.0);
}

TEST(CoreH2Apply, NonSymmetricKernel) {
  Points P = randomCloud(2, 2500, -1, 1, 21);
  TestNonsymKernel k(2);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(8, 32, 0.8));
  EXPECT_FALSE(A.isSymmetric());
  MV X = randomMV(P.n, 1, 5), Y("Y", P.n, 1);
  A.apply(X, Y);
  std::vector<std::int64_t> rows(P.n);
  for (std::int64_t i = 0; i < P.n; ++i) rows[i] = i;
  const double err = relError(Y, exactRows(k, P, X, rows), rows);
  std::printf("non-symmetric kernel, random 2D N=2500, m=8: rel error %.3e\n", err);
  EXPECT_LT(err, 1e-6);
  // The coupling blocks are not transposes of each other here: S_ts != S_st^T somewhere.
  const auto& B = A.blockTree();
  int l = A.topCouplingLevel();
  ASSERT_GE(l, 0);
  auto S = A.coupling(l);
  const auto& off = A.couplingOffsetHost(l);
  const auto& ptr = B.couplingRowPtr(l);
  const auto& col = B.couplingCol(l);
  const std::int64_t t = ClusterTree::levelBegin(l);
  ASSERT_GT(ptr[1], ptr[0]);
  const std::int64_t s = col[ptr[0]];
  std::int64_t mb = -1;
  for (auto b = ptr[s - t]; b < ptr[s - t + 1]; ++b)
    if (col[b] == t) mb = b;
  ASSERT_GE(mb, 0);
  const int r = A.rankHost()[t];
  double asym = 0.0;
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < r; ++j)
      asym = std::max(asym, std::fabs(S(off[ptr[0]] + i * r + j) - S(off[mb] + j * r + i)));
  EXPECT_GT(asym, 1e-3);
}

// POINT NODES (FracH2_H2Build.hpp): a cluster with |t| <= m^d points has its own points as
// its grid (rank |t|, U_t = I at a leaf).  (1) m^d above every cluster's size: every node is a
// point node, so both builds are the kernel matrix itself (an independent check: the direct
// sum); (2) 2D, leaves of 64 points, m = 10 (rank 100): the leaves are point nodes, their
// parents (128 points) interpolate at the Chebyshev grid, and the product is as accurate as
// the interpolation; the ranks and the basis bytes are those of the rule.
TEST(CoreH2Apply, PointNodesAreExactAndNoLargerThanTheirClusters) {
  {
    Points P = randomCloud(1, 600, -1, 1, 33);
    TestGaussianKernel k(1, 0.3);
    const int m = 700;  // rank 700 > 600 points: every node, the root included, is a point node
    auto A = buildH2Matrix<Device>(P.x.data(), P.n, 1, k, params(m, 16, 0.8));
    ASSERT_GT(A.blockTree().numCouplingTotal(), 0);
    const auto& T = A.clusterTree();
    for (std::int64_t t = 0; t < T.numNodes(); ++t) ASSERT_EQ(A.rankHost()[t], T.size(t)) << "node " << t;
    MV X = randomMV(P.n, 2, 3), Y("Y", P.n, 2);
    A.apply(X, Y);
    std::vector<std::int64_t> rows(P.n);
    for (std::int64_t i = 0; i < P.n; ++i) rows[i] = i;
    const double err = relError(Y, exactRows(k, P, X, rows), rows);
    std::printf("point nodes everywhere (1D, N = 600, m = 700): interpolation build rel error %.3e\n", err);
    EXPECT_LT(err, 1e-13);
    CompressionParams cp;
    cp.eps = 1e-10;
    CompressionStats cs;
    auto C = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 1, k, params(m, 16, 0.8), cp, &cs);
    MV Yc("Yc", P.n, 2);
    C.apply(X, Yc);
    const double errc = relError(Yc, exactRows(k, P, X, rows), rows);
    std::printf("  lean compressed build to 1e-10: rel error %.3e\n", errc);
    EXPECT_LT(errc, 2e-10);
    EXPECT_TRUE(cs.warning.empty()) << cs.warning;
  }
  {
    Points P = uniformGrid(2, -1, 1, 64);  // 4,096 points, leaves of 64
    TestGaussianKernel k(2, 0.5);
    const int m = 10;  // rank 100
    auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, params(m, 64, 0.8));
    const auto& T = A.clusterTree();
    std::int64_t basis = 0;
    for (std::int64_t t = 0; t < T.numNodes(); ++t) {
      const std::int64_t expect = T.size(t) <= 100 ? T.size(t) : 100;
      ASSERT_EQ(A.rankHost()[t], expect) << "node " << t;
      if (T.isLeaf(t)) basis += T.size(t) * expect;
    }
    EXPECT_EQ(T.size(ClusterTree::levelBegin(T.leafLevel())), 64);
    EXPECT_EQ(A.memoryStats().basis_bytes, basis * 8);
    MV X = randomMV(P.n, 1, 4), Y("Y", P.n, 1);
    A.apply(X, Y);
    std::vector<std::int64_t> rows(P.n);
    for (std::int64_t i = 0; i < P.n; ++i) rows[i] = i;
    const double err = relError(Y, exactRows(k, P, X, rows), rows);
    std::printf("2D grid N = 4096, leaf 64, m = 10 (point leaves, interpolating parents): rel error %.3e\n", err);
    EXPECT_LT(err, 1e-6);  // as SmallExactAgainstDense (m = 10)
  }
}

TEST(CoreH2Apply, MemoryAndStructure) {
  Points P = uniformGrid(2, -1, 1, 64);  // 4096 points
  TestGaussianKernel k(2, 0.5);
  const int m = 5;
  H2Params hp = params(m, 64);
  hp.share_congruent_dense = false;  // the pair storage (sharing: CongruentDenseBlocksShareStorage)
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, hp);
  const auto& T = A.clusterTree();
  const auto& B = A.blockTree();
  const std::int64_t r = m * m;
  const auto mem = A.memoryStats();
  EXPECT_EQ(mem.basis_bytes, P.n * r * 8);
  EXPECT_EQ(mem.transfer_bytes, (T.numNodes() - 1) * r * r * 8);
  // Symmetric kernel: each coupling pair (t, s), s >= t, stored once.
  std::int64_t cplOnce = 0;
  for (int l = 0; l < T.numLevels(); ++l)
    for (std::int64_t i = 0; i < ClusterTree::levelSize(l); ++i)
      for (auto b = B.couplingRowPtr(l)[i]; b < B.couplingRowPtr(l)[i + 1]; ++b)
        cplOnce += B.couplingCol(l)[b] >= ClusterTree::levelBegin(l) + i;
  EXPECT_EQ(2 * cplOnce, B.numCouplingTotal());  // admissible pairs are never diagonal
  EXPECT_EQ(mem.coupling_bytes, cplOnce * r * r * 8);
  // Symmetric kernel: each dense pair (t, s), s >= t, stored once.
  std::int64_t dense = 0, all = 0;
  const auto& dp = B.denseRowPtr();
  const std::int64_t lb = ClusterTree::levelBegin(T.leafLevel());
  for (std::size_t i = 0; i + 1 < dp.size(); ++i)
    for (auto b = dp[i]; b < dp[i + 1]; ++b) {
      const std::int64_t sz = T.size(lb + i) * T.size(B.denseCol()[b]);
      all += sz;
      if (B.denseCol()[b] >= lb + std::int64_t(i)) dense += sz;
    }
  EXPECT_EQ(mem.dense_bytes, dense * 8);
  EXPECT_LT(mem.dense_bytes, 0.6 * all * 8);
  // A non-symmetric kernel stores every block.
  {
    TestNonsymKernel ks(2);
    auto N = buildH2Matrix<Device>(P.x.data(), P.n, 2, ks, params(m, 64));
    EXPECT_EQ(N.memoryStats().dense_bytes, all * 8);
    EXPECT_EQ(N.memoryStats().coupling_bytes, B.numCouplingTotal() * r * r * 8);
  }
  EXPECT_EQ(mem.totalBytes(), mem.dense_bytes + mem.lowRankBytes());
  EXPECT_GT(mem.index_bytes, 0);
  const auto s = A.structure();
  EXPECT_EQ(s.num_points, P.n);
  EXPECT_EQ(s.num_levels, T.numLevels());
  EXPECT_EQ(s.num_leaves, 64);
  EXPECT_EQ(s.cheb_points, m);
  EXPECT_EQ(s.max_rank_per_level[3], r);
  EXPECT_EQ(s.num_coupling_blocks, B.numCouplingTotal());
  EXPECT_EQ(s.dense_blocks_per_level.back(), B.numDense());
  EXPECT_TRUE(s.symmetric);
  const std::string js = s.json();
  EXPECT_NE(js.find("\"coupling_blocks_per_level\":["), std::string::npos);
  EXPECT_NE(js.find("\"coupling_bytes\":" + std::to_string(mem.coupling_bytes)), std::string::npos);
  std::printf("%s%s\n", s.summary().c_str(), js.c_str());
}

// Congruent dense blocks share storage (H2Params::share_congruent_dense, the default): on a
// grid whose median splits would cut columns (81 x 81: leaves of 10 x 5 and 11 x 5 grid
// points), nearly every leaf is a whole rectangle and nearly all dense blocks are translates
// of a few; the apply equals the unshared one and the exact dense product, in one vector
// and many, and the dense storage shrinks.  A kernel that is not translation-invariant, and
// share_congruent_dense = false, keep one storage per symmetric pair.
TEST(CoreH2Apply, CongruentDenseBlocksShareStorage) {
  Points P = uniformGrid(2, -1, 1, 81);
  TestGaussianKernel k(2, 0.5);
  H2Params shared = params(10, 64), plain = shared;
  plain.share_congruent_dense = false;
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, shared);
  auto B = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, plain);
  const auto sa = A.structure(), sb = B.structure();
  std::printf("81 x 81 grid: %lld dense blocks, stored %lld shared / %lld plain, dense %.2f / %.2f MB\n",
              (long long)sa.num_dense_blocks, (long long)sa.num_dense_stored_blocks,
              (long long)sb.num_dense_stored_blocks, sa.memory.dense_bytes / 1e6, sb.memory.dense_bytes / 1e6);
  EXPECT_EQ(sa.num_dense_blocks, sb.num_dense_blocks);
  EXPECT_LT(sa.num_dense_stored_blocks * 5, sb.num_dense_stored_blocks);
  EXPECT_LT(sa.memory.dense_bytes * 5, sb.memory.dense_bytes);
  // Leaves: whole rectangles of grid points (distinct x times distinct y = size) but where
  // the leaf-size bound forbade moving a split (the 11 x 6 corner would hold 66 > 64).
  {
    const ClusterTree& T = A.clusterTree();
    std::int64_t rect = 0;
    for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t) {
      std::vector<double> xs, ys;
      for (std::int64_t c = T.begin(t); c < T.end(t); ++c) {
        xs.push_back(T.clusterCoords()[2 * c]);
        ys.push_back(T.clusterCoords()[2 * c + 1]);
      }
      for (auto* v : {&xs, &ys}) {
        std::sort(v->begin(), v->end());
        v->erase(std::unique(v->begin(), v->end()), v->end());
      }
      rect += static_cast<std::int64_t>(xs.size() * ys.size()) == T.size(t);
    }
    EXPECT_GT(rect * 10, 9 * T.numLeaves()) << rect << " of " << T.numLeaves() << " leaves are rectangles";
  }
  // The one-vector host apply multiplies the shared blocks by classes (each class's pairs as one
  // panel product), the unshared matrix pair by pair: the products below compare the two paths.
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  if (detail::hostHasAvx2Fma()) {
    EXPECT_GT(A.hostNearFieldClasses(), 0);
    EXPECT_LE(A.hostNearFieldClasses() * 4, sa.num_dense_blocks);
    EXPECT_EQ(B.hostNearFieldClasses(), 0) << "no block shared: pair by pair";
    std::printf("one-vector near field: %lld classes for %lld dense blocks\n", (long long)A.hostNearFieldClasses(),
                (long long)sa.num_dense_blocks);
  }
#endif
  std::vector<std::int64_t> rows;
  for (std::int64_t i = 0; i < P.n; i += 37) rows.push_back(i);
  for (int nv : {1, 3, 20}) {
    MV X = randomMV(P.n, nv, 29), YA("YA", P.n, nv), YB("YB", P.n, nv);
    A.apply(X, YA);
    B.apply(X, YB);
    EXPECT_LE(maxAbsDiff(YA, YB), 1e-13 * maxAbs(YB)) << nv << " vectors";
    EXPECT_LT(relError(YA, exactRows(k, P, X, rows), rows), 1e-6) << nv << " vectors";
  }
  // Not translation-invariant: no sharing.
  TestNonsymKernel kn(2);
  auto N = buildH2Matrix<Device>(P.x.data(), P.n, 2, kn, shared);
  EXPECT_EQ(N.structure().num_dense_stored_blocks, N.blockTree().numDense());
  // Scattered points: nothing congruent, every pair stored.
  Points R = randomCloud(2, 4000, -1, 1, 8);
  auto C = buildH2Matrix<Device>(R.x.data(), R.n, 2, k, shared);
  auto D = buildH2Matrix<Device>(R.x.data(), R.n, 2, k, plain);
  EXPECT_EQ(C.structure().num_dense_stored_blocks, D.structure().num_dense_stored_blocks);
  EXPECT_EQ(C.hostNearFieldClasses(), 0);
}

// A distributed matrix's parts (sliceH2Matrix), applied in one process: each part's apply
// reads only its own points and its haloPoints() (the other rows of its input are NaN here),
// and its exchange brings in the haloNodes()' x^ from their owners (taken from a first pass
// of every part).  Each part's rows equal the whole matrix's to rounding, for 1-4 parts, a
// symmetric grid kernel (congruent dense blocks, compressed: variable ranks) and a
// non-symmetric one, in 1, 3 and 70 vectors (the host's one- and many-vector paths); the
// parts' storage adds up to the whole's plus the blocks along the boundaries.
namespace {

void checkSlices(const H2Matrix<Device>& A, int parts, int nv, const char* what) {
  const ClusterTree& T = A.clusterTree();
  const std::int64_t n = A.numRows();
  const TreePartition part = partitionTree(T, parts);
  MV Xc = randomMV(n, nv, 41), Zref("Zref", n, nv);
  A.applyClusterOrder(Xc, Zref);
  std::vector<H2Matrix<Device>> P;
  for (int r = 0; r < parts; ++r) P.push_back(sliceH2Matrix(A, part, r));
  // The input each part sees: its points and (withHalo) its halo, NaN elsewhere.
  auto copyRows = [&](MV& X, const std::vector<std::int64_t>& rows) {
    for (std::int64_t c : rows)
      for (int v = 0; v < nv; ++v) X(c, v) = Xc(c, v);
  };
  auto inputOf = [&](int r, bool withHalo) {
    MV X("Xr", n, nv);
    Kokkos::deep_copy(X, std::numeric_limits<double>::quiet_NaN());
    std::vector<std::int64_t> rows;
    for (std::int64_t c = part.point_begin[r]; c < part.point_begin[r + 1]; ++c) rows.push_back(c);
    copyRows(X, rows);
    if (withHalo) copyRows(X, P[r].haloPoints());
    return X;
  };
  // Pass 1: every part's x^ after its upsweep (the halo points in the input from the start).
  std::vector<MV> hats(parts);
  for (int r = 0; r < parts; ++r) {
    MV Z("Z", n, nv);
    H2Matrix<Device>::HatExchange ex;
    ex.receive = [&](const MV& xhat, int) {
      hats[r] = MV("hat", xhat.extent(0), nv);
      Kokkos::deep_copy(hats[r], Kokkos::subview(xhat, Kokkos::ALL(), std::make_pair(0, nv)));
    };
    P[r].multiplyClusterOrder(inputOf(r, true), Z, ex);
  }
  // Pass 2: the halo's x^ from the owners; each part's rows against the whole matrix's.
  const double scale = maxAbs(Zref);
  std::int64_t halo_values = 0;
  for (int r = 0; r < parts; ++r) {
    MV Z("Z", n, nv);
    const auto hoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.hatOffset());
    const auto& rank = A.rankHost();
    // (the halo points written into the input when the apply asks for them, x^ posted first)
    MV X = inputOf(r, false);
    H2Matrix<Device>::HatExchange ex;
    int haloCalls = 0, postCalls = 0;
    ex.halo_points = [&]() {
      ++haloCalls;
      copyRows(X, P[r].haloPoints());
    };
    ex.post = [&](const MV&, int k) {
      EXPECT_EQ(k, nv);
      ++postCalls;
    };
    ex.receive = [&](const MV& xhat, int k) {
      ASSERT_EQ(k, nv);
      EXPECT_EQ(haloCalls, 1);  // (the host apply: after post, during its dense near field)
      EXPECT_EQ(postCalls, 1);
      for (std::int64_t t : P[r].haloNodes()) {
        const int owner = part.ownerOf(t);
        ASSERT_GE(owner, 0);
        ASSERT_NE(owner, r);
        for (std::int64_t a = hoff(t); a < hoff(t) + rank[t]; ++a)
          for (int v = 0; v < nv; ++v) xhat(a, v) = hats[owner](a, v);
        halo_values += rank[t];
      }
    };
    P[r].multiplyClusterOrder(X, Z, ex);
    double err = 0;
    for (std::int64_t c = part.point_begin[r]; c < part.point_begin[r + 1]; ++c)
      for (int v = 0; v < nv; ++v) err = std::max(err, std::fabs(Z(c, v) - Zref(c, v)));
    EXPECT_LE(err, 1e-13 * scale) << what << ": part " << r << " of " << parts << ", " << nv << " vectors";
    if (parts == 1) {
      EXPECT_TRUE(P[r].haloNodes().empty());
      EXPECT_TRUE(P[r].haloPoints().empty());
    } else if (A.topCouplingLevel() >= 0) {
      EXPECT_FALSE(P[r].haloNodes().empty()) << what;
    }
  }
  std::int64_t bytes = 0;
  for (const auto& p : P) bytes += p.memoryStats().dense_bytes + p.memoryStats().coupling_bytes +
                                   p.memoryStats().basis_bytes + p.memoryStats().transfer_bytes;
  const auto m = A.memoryStats();
  const std::int64_t whole = m.dense_bytes + m.coupling_bytes + m.basis_bytes + m.transfer_bytes;
  std::printf("%s, %d parts (split level %d), %d vectors: stored %.3f MB in all (whole %.3f MB), halo x^ %lld values\n",
              what, parts, part.level, nv, bytes / 1e6, whole / 1e6, (long long)halo_values);
  EXPECT_GE(bytes, parts == 1 ? whole : 0);
  if (parts == 1) EXPECT_EQ(bytes, whole);
  EXPECT_LE(bytes, 2 * whole) << what;
}

}  // namespace

TEST(CoreH2Apply, SlicedPartsGiveTheWholeProduct) {
  Points G = uniformGrid(2, -1, 1, 72);
  TestDDKernel dd(2, 1.5, 2.0 * 2.0 / 71);
  H2Params pg = params(8, 32);
  auto Ag = compress(buildH2Matrix<Device>(G.x.data(), G.n, 2, dd, pg), 1e-8);
  Points R = randomCloud(2, 3000, -1, 1, 23);
  TestNonsymKernel kn(2);
  auto An = buildH2Matrix<Device>(R.x.data(), R.n, 2, kn, params(6, 32));
  for (int parts : {1, 2, 3, 4})
    for (int nv : {1, 3, 70}) {
      checkSlices(Ag, parts, nv, "grid 72 x 72, DD kernel, compressed to 1e-8");
      if (nv != 70) checkSlices(An, parts, nv, "random 3000, non-symmetric kernel");
    }
  // Bad input: a part outside the partition, a partition of another tree.
  const TreePartition two = partitionTree(Ag.clusterTree(), 2);
  EXPECT_THROW(sliceH2Matrix(Ag, two, 2), std::invalid_argument);
  EXPECT_THROW(sliceH2Matrix(An, two, 0), std::invalid_argument);
  // A part applied without its exchange is an error, not a wrong product.
  auto p0 = sliceH2Matrix(Ag, two, 0);
  MV X = randomMV(Ag.numRows(), 1), Y("Y", Ag.numRows(), 1);
  EXPECT_THROW(p0.applyClusterOrder(X, Y), std::logic_error);
}

// An interpolation part built on its own (buildH2MatrixPart: no whole matrix) holds the same
// values as the part cut from the whole build, for 1-4 parts, a symmetric grid kernel (pairs
// stored once, congruent dense blocks shared) and a non-symmetric one; bad parts are errors.
TEST(CoreH2Apply, PartsBuiltAloneEqualTheSlicesOfTheWhole) {
  auto maxDiff = [](const auto& a, const auto& b, double& scale) {
    auto ha = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), a);
    auto hb = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), b);
    EXPECT_EQ(ha.extent(0), hb.extent(0));
    double d = 0;
    for (std::size_t i = 0; i < std::min(ha.extent(0), hb.extent(0)); ++i) {
      d = std::max(d, std::abs(ha(i) - hb(i)));
      scale = std::max(scale, std::abs(hb(i)));
    }
    return d;
  };
  Points G = uniformGrid(2, -1, 1, 40);
  TestDDKernel dd(2, 1.5, 2.0 * 2.0 / 39);
  Points R = randomCloud(2, 1500, -1, 1, 29);
  TestNonsymKernel kn(2);
  for (int which = 0; which < 2; ++which) {
    const Points& P = which == 0 ? G : R;
    const H2Params hp = params(which == 0 ? 6 : 5, 32);
    const auto whole = which == 0 ? buildH2Matrix<Device>(P.x.data(), P.n, 2, dd, hp)
                                  : buildH2Matrix<Device>(P.x.data(), P.n, 2, kn, hp);
    for (int parts : {1, 2, 3, 4}) {
      const TreePartition partition = partitionTree(whole.clusterTree(), parts);
      for (int r = 0; r < parts; ++r) {
        const auto cut = sliceH2Matrix(whole, partition, r);
        const auto alone = which == 0 ? buildH2MatrixPart<Device>(P.x.data(), P.n, 2, dd, hp, parts, r)
                                      : buildH2MatrixPart<Device>(P.x.data(), P.n, 2, kn, hp, parts, r);
        double scale = 0, d = maxDiff(alone.dense(), cut.dense(), scale);
        d = std::max(d, maxDiff(alone.basis(), cut.basis(), scale));
        for (int l = 0; l <= whole.clusterTree().leafLevel(); ++l) {
          if (l > 0) d = std::max(d, maxDiff(alone.transfer(l), cut.transfer(l), scale));
          d = std::max(d, maxDiff(alone.coupling(l), cut.coupling(l), scale));
        }
        EXPECT_GT(scale, 0);
        EXPECT_LE(d, 1e-14 * scale) << (which ? "non-symmetric" : "grid") << ", part " << r << " of " << parts;
        EXPECT_EQ(alone.share().point_begin, cut.share().point_begin);
        EXPECT_EQ(alone.haloPoints(), cut.haloPoints());
        EXPECT_EQ(alone.haloNodes(), cut.haloNodes());
      }
    }
  }
  EXPECT_THROW(buildH2MatrixPart<Device>(G.x.data(), G.n, 2, dd, params(6, 32), 2, 2), std::invalid_argument);
  EXPECT_THROW(buildH2MatrixPart<Device>(G.x.data(), G.n, 2, dd, params(6, 32), 100000, 0), std::invalid_argument);
}
