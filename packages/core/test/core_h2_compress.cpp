// core_h2_compress.cpp -- algebraic compression: the compressed operator against
// the exact dense product (computed here from the kernel) on sampled rows, memory
// monotone in eps, idempotence, the memory-lean construction, bad input.
//
// The DD kernel (s = 2h), eta 0.8 on uniform grids, m = 10 (rank 100) as in the paper's §4.
// Irregular sets use eta 0.6 (as core_h2_accuracy: the interpolation needs it for 1e-6).
// eps = 1e-8 is asked only where the interpolation reaches it: m = 10 gives 1.3e-8 on the
// 2D grid (alpha 1.5), so the grid test uses m = 12 for eps = 1e-8 (see the printed errors).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <string>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

double seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Reference {
  std::vector<std::int64_t> rows;
  MV X;
  std::vector<double> exact;
};

template <class K>
Reference reference(const K& k, const Points& P, double fraction = 0.05) {
  Reference R;
  R.rows = sampleRows(P.n, fraction);
  R.X = randomMV(P.n, 1, 17);
  R.exact = exactRows(k, P, R.X, R.rows);
  return R;
}

double applyError(const H2Matrix<Device>& A, const Reference& R) {
  MV Y("Y", A.numRows(), 1);
  A.apply(R.X, Y);
  return relError(Y, R.exact, R.rows);
}

H2Params h2params(int m, double eta) {
  H2Params p;
  p.cheb_points = m;
  p.eta = eta;
  p.leaf_size = 64;
  return p;
}

void printRanks(const CompressionStats& st) {
  std::printf("      max rank per level:");
  for (std::size_t l = 0; l < st.rank_max.size(); ++l) std::printf(" %d", st.rank_max[l]);
  std::printf("\n");
}

/// eps sweep on one point set: error <= 2 eps, low-rank memory decreasing as eps grows.
template <class K>
void epsSweep(const char* name, const Points& P, const K& k, int m, double eta,
              const std::vector<double>& epss, int m_tight = 0) {
  const Reference R = reference(k, P);
  double t0 = seconds();
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, P.dim, k, h2params(m, eta));
  const double tb = seconds() - t0;
  const double e0 = applyError(A, R);
  std::printf("  %s: N %lld, m %d, eta %.2f: interpolation error %.3e (build %.2f s, %.1f MB)\n", name,
              (long long)P.n, m, eta, e0, tb, A.memoryStats().totalBytes() / 1e6);
  std::int64_t prev_lr = 0;
  for (double eps : epss) {
    const bool tight = m_tight > 0 && eps < 0.5 * e0;
    H2Matrix<Device> Bt;
    if (tight) Bt = buildH2Matrix<Device>(P.x.data(), P.n, P.dim, k, h2params(m_tight, eta));
    const H2Matrix<Device>& Src = tight ? Bt : A;
    CompressionStats st;
    t0 = seconds();
    auto C = compress(Src, eps, &st);
    const double tc = seconds() - t0;
    const double err = applyError(C, R);
    std::printf("    eps %.0e%s: error %.3e (bound %.2e), low rank %.2f MB -> %.2f MB, dense %.1f MB, %.2f s\n",
                eps, tight ? " (m tight)" : "", err, st.error_bound, st.before.lowRankBytes() / 1e6,
                st.after.lowRankBytes() / 1e6, st.after.dense_bytes / 1e6, tc);
    printRanks(st);
    EXPECT_LE(err, 2 * eps) << name << " eps " << eps;
    EXPECT_LE(st.error_bound, eps * (1 + 1e-12)) << name << " eps " << eps;
    EXPECT_LT(st.after.lowRankBytes(), st.before.lowRankBytes());
    EXPECT_EQ(st.after.dense_bytes, st.before.dense_bytes);
    if (prev_lr > 0) EXPECT_LT(prev_lr, st.after.lowRankBytes()) << "memory must decrease as eps grows";
    // (epss are given in decreasing order of eps: memory increases along the loop)
    prev_lr = st.after.lowRankBytes();
  }
}


/// ||A X - B X||_F / ||B X||_F for nv random vectors (seed): two builds of one matrix compared.
double productDifference(const H2Matrix<Device>& A, const H2Matrix<Device>& B, std::int64_t n, int nv,
                         unsigned seed) {
  MV X = randomMV(n, nv, seed), YA("YA", n, nv), YB("YB", n, nv);
  A.apply(X, YA);
  B.apply(X, YB);
  double num = 0, den = 0;
  for (int v = 0; v < nv; ++v)
    for (std::int64_t i = 0; i < n; ++i) {
      num += (YA(i, v) - YB(i, v)) * (YA(i, v) - YB(i, v));
      den += YB(i, v) * YB(i, v);
    }
  return std::sqrt(num / den);
}

}  // namespace

TEST(CoreH2Compress, Grid2D_N16384_Alpha15_EpsSweep) {
  std::printf("kernel: %s\n", kDDKernelName);
  const Points P = uniformGrid(2, -1, 1, 128);
  ASSERT_EQ(P.n, 16384);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  epsSweep("2D grid 128^2 alpha 1.5", P, k, 10, 0.8, {1e-2, 1e-4, 1e-6, 1e-8}, 12);
}

TEST(CoreH2Compress, Grid2D_OtherAlphas) {
  const Points P = uniformGrid(2, -1, 1, 64);
  for (double alpha : {1.1, 1.9}) {
    DDKernelForTests k(2, alpha, 2.0 * P.h);
    const std::string name = "2D grid 64^2 alpha " + std::to_string(alpha).substr(0, 3);
    epsSweep(name.c_str(), P, k, 10, 0.8, {1e-2, 1e-4, 1e-6, 1e-8}, 12);
  }
}

TEST(CoreH2Compress, DiskAndRandomCloud) {
  {
    const Points P = diskGrid(1.0, 80);
    DDKernelForTests k(2, 1.5, 2.0 * P.h);
    epsSweep("disk (80 across)", P, k, 10, 0.6, {1e-2, 1e-4, 1e-6, 1e-8}, 12);
  }
  {
    const Points P = randomCloud(2, 4096, -1, 1);
    DDKernelForTests k(2, 1.5, 2.0 * P.h);
    epsSweep("random cloud 2D", P, k, 10, 0.6, {1e-2, 1e-4, 1e-6, 1e-8}, 12);
  }
}

TEST(CoreH2Compress, RecompressionChangesNothing) {
  const Points P = uniformGrid(2, -1, 1, 64);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(10, 0.8));
  for (double eps : {1e-3, 1e-6}) {
    CompressionStats s1, s2;
    auto C1 = compress(A, eps, &s1);
    auto C2 = compress(C1, eps, &s2);
    EXPECT_EQ(C1.rankHost(), C2.rankHost()) << "eps " << eps;
    EXPECT_EQ(s1.after.totalBytes(), s2.after.totalBytes());
    EXPECT_LT(s2.dropped, 1e-20 * s2.norm_fro * s2.norm_fro + s1.dropped * 1e-6) << "eps " << eps;
    MV X = randomMV(P.n, 2, 9), Y1("Y1", P.n, 2), Y2("Y2", P.n, 2);
    C1.apply(X, Y1);
    C2.apply(X, Y2);
    double num = 0, den = 0;
    for (std::int64_t i = 0; i < P.n; ++i)
      for (int v = 0; v < 2; ++v) {
        num += (Y1(i, v) - Y2(i, v)) * (Y1(i, v) - Y2(i, v));
        den += Y1(i, v) * Y1(i, v);
      }
    std::printf("  eps %.0e: recompression changes the product by %.2e (relative), dropped %.2e vs %.2e\n", eps,
                std::sqrt(num / den), s2.dropped, s1.dropped);
    EXPECT_LT(std::sqrt(num / den), 1e-12) << "eps " << eps;
  }
}

TEST(CoreH2Compress, LeanBuildMatchesTwoPhase) {
  const Points P = uniformGrid(2, -1, 1, 64);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  const H2Params hp = h2params(10, 0.8);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, hp);
  CompressionStats s1, s2;
  auto C1 = compress(A, 1e-6, &s1);
  CompressionParams cp;
  cp.eps = 1e-6;
  cp.chunk_bytes = 4e6;  // several chunks per level: exercises the chunk boundaries
  auto C2 = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, hp, cp, &s2);
  EXPECT_EQ(C1.rankHost(), C2.rankHost());
  EXPECT_EQ(s1.after.totalBytes(), s2.after.totalBytes());
  EXPECT_TRUE(s2.before_estimated);
  EXPECT_EQ(s2.before.totalBytes(), A.memoryStats().totalBytes());
  EXPECT_NEAR(s1.norm_fro, s2.norm_fro, 1e-12 * s1.norm_fro);
  EXPECT_GE(s2.measured_error, 0.0);
  EXPECT_LE(s2.measured_error, 2e-6);
  EXPECT_TRUE(s2.tolerance_reached);
  EXPECT_TRUE(s2.warning.empty());
  MV X = randomMV(P.n, 1, 9), Y1("Y1", P.n, 1), Y2("Y2", P.n, 1);
  C1.apply(X, Y1);
  C2.apply(X, Y2);
  double num = 0, den = 0;
  for (std::int64_t i = 0; i < P.n; ++i) {
    num += (Y1(i, 0) - Y2(i, 0)) * (Y1(i, 0) - Y2(i, 0));
    den += Y1(i, 0) * Y1(i, 0);
  }
  EXPECT_LT(std::sqrt(num / den), 1e-12);
  // Statistics: ranks per level and memory per part.
  ASSERT_EQ(static_cast<int>(s2.rank_max.size()), C2.clusterTree().numLevels());
  for (std::size_t l = 0; l < s2.rank_max.size(); ++l) {
    EXPECT_LE(s2.rank_min[l], s2.rank_max[l]);
    EXPECT_LE(s2.rank_mean[l], s2.rank_max[l] + 1e-12);
    EXPECT_LE(s2.rank_max[l], 100);
  }
  EXPECT_EQ(s2.after.totalBytes(), C2.memoryStats().totalBytes());
  EXPECT_NE(s2.summary().find("after"), std::string::npos);
  std::printf("%s", s2.summary().c_str());
}

// Shared congruent dense blocks (the default) against one storage per pair: the same
// Frobenius norm (so the same ranks from the same tolerance), the same product, less
// dense storage; in the lean build and in compress() of an interpolated matrix.
TEST(CoreH2Compress, SharedDenseBlocksChangeNothingButMemory) {
  const Points P = uniformGrid(2, -1, 1, 81);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  H2Params shared = h2params(8, 0.8), plain = shared;
  plain.share_congruent_dense = false;
  CompressionParams cp;
  cp.eps = 1e-6;
  CompressionStats ss, sp;
  auto CS = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, shared, cp, &ss);
  auto CP = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, plain, cp, &sp);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, shared);
  CompressionStats sa;
  auto CA = compress(A, 1e-6, &sa);
  EXPECT_NEAR(ss.norm_fro, sp.norm_fro, 1e-12 * sp.norm_fro);
  EXPECT_NEAR(sa.norm_fro, sp.norm_fro, 1e-12 * sp.norm_fro);
  EXPECT_EQ(CS.rankHost(), CP.rankHost());
  EXPECT_EQ(CA.structure().num_dense_stored_blocks, CS.structure().num_dense_stored_blocks);
  EXPECT_LT(CS.memoryStats().dense_bytes * 5, CP.memoryStats().dense_bytes);
  std::printf("81 x 81, DD kernel: dense %.2f MB shared, %.2f MB plain\n", CS.memoryStats().dense_bytes / 1e6,
              CP.memoryStats().dense_bytes / 1e6);
  MV X = randomMV(P.n, 2, 4), YS("YS", P.n, 2), YP("YP", P.n, 2), YA("YA", P.n, 2);
  CS.apply(X, YS);
  CP.apply(X, YP);
  CA.apply(X, YA);
  double num = 0, numa = 0, den = 0;
  for (int v = 0; v < 2; ++v)
    for (std::int64_t i = 0; i < P.n; ++i) {
      num += (YS(i, v) - YP(i, v)) * (YS(i, v) - YP(i, v));
      numa += (YA(i, v) - YP(i, v)) * (YA(i, v) - YP(i, v));
      den += YP(i, v) * YP(i, v);
    }
  EXPECT_LT(std::sqrt(num / den), 1e-12);
  EXPECT_LT(std::sqrt(numa / den), 3e-6);
}

// Orthogonalising the interpolation bases of congruent subtrees once (CompressionParams::
// share_congruent_bases) changes nothing but the workspace: the same ranks, norm and product
// as per-node orthogonalisation, on a grid (most nodes shared) and on a disk (boundary leaves).
TEST(CoreH2Compress, CongruentBasesChangeNothingButWorkspace) {
  for (const Points& P : {uniformGrid(2, -1, 1, 97), diskGrid(1.0, 90)}) {
    DDKernelForTests k(2, 1.5, 2.0 * P.h);
    const H2Params hp = h2params(8, 0.8);
    CompressionParams on, off;
    on.eps = off.eps = 1e-6;
    off.share_congruent_bases = false;
    CompressionStats son, soff;
    auto Con = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, hp, on, &son);
    auto Coff = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, hp, off, &soff);
    EXPECT_GT(son.congruent_nodes_shared, 0);
    EXPECT_EQ(soff.congruent_nodes_shared, 0);
    // Congruent coupling blocks evaluated once per class with sharing, every one without it.
    EXPECT_GT(soff.coupling_blocks_requested, 0);
    EXPECT_EQ(soff.coupling_blocks_evaluated, soff.coupling_blocks_requested);
    EXPECT_EQ(son.coupling_blocks_requested, soff.coupling_blocks_requested);
    EXPECT_LT(son.coupling_blocks_evaluated, son.coupling_blocks_requested);
    if (P.n == 97 * 97)  // the uniform grid: most blocks are translates of another
      EXPECT_LT(son.coupling_blocks_evaluated, son.coupling_blocks_requested / 4);
    std::printf("%lld points: coupling blocks evaluated %lld of %lld\n", static_cast<long long>(P.n),
                static_cast<long long>(son.coupling_blocks_evaluated),
                static_cast<long long>(son.coupling_blocks_requested));
    std::printf("%lld points: orthogonalised bases of %lld of %lld nodes shared\n", static_cast<long long>(P.n),
                static_cast<long long>(son.congruent_nodes_shared), static_cast<long long>(Con.clusterTree().numNodes()));
    EXPECT_NEAR(son.norm_fro, soff.norm_fro, 1e-12 * soff.norm_fro);
    EXPECT_EQ(Con.rankHost(), Coff.rankHost());
    EXPECT_NEAR(son.measured_error, soff.measured_error, 1e-6 * soff.measured_error);  // m = 8: interpolation-limited
    MV X = randomMV(P.n, 3, 5), Yon("Yon", P.n, 3), Yoff("Yoff", P.n, 3);
    Con.apply(X, Yon);
    Coff.apply(X, Yoff);
    double num = 0, den = 0;
    for (int v = 0; v < 3; ++v)
      for (std::int64_t i = 0; i < P.n; ++i) {
        num += (Yon(i, v) - Yoff(i, v)) * (Yon(i, v) - Yoff(i, v));
        den += Yoff(i, v) * Yoff(i, v);
      }
    EXPECT_LT(std::sqrt(num / den), 1e-11);
  }
}

// Compressed matrices have ranks that vary per cluster (down to 0) and are not multiples
// of 4: the many-vector apply (>= 8 vectors, host block kernels) equals column by column.
TEST(CoreH2Compress, MultiVectorApplyOfCompressed) {
  const Points P = uniformGrid(2, -1, 1, 50);
  TestGaussianKernel k(2, 0.3);
  H2Params p;
  p.cheb_points = 7;
  p.leaf_size = 20;
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, p);
  for (double eps : {1e-2, 1e-9}) {
    auto C = compress(A, eps);
    int rmin = 1 << 30, rmax = 0;
    for (int r : C.rankHost()) { rmin = std::min(rmin, r); rmax = std::max(rmax, r); }
    EXPECT_LT(rmin, rmax);
    for (int nv : {8, 19}) {
      MV X = randomMV(P.n, nv, 99), Y("Y", P.n, nv);
      C.apply(X, Y);
      double err = 0, scale = 0;
      for (int v = 0; v < nv; ++v) {
        MV x1("x1", P.n, 1), y1("y1", P.n, 1);
        for (std::int64_t i = 0; i < P.n; ++i) x1(i, 0) = X(i, v);
        C.apply(x1, y1);
        for (std::int64_t i = 0; i < P.n; ++i) {
          err = std::max(err, std::fabs(Y(i, v) - y1(i, 0)));
          scale = std::max(scale, std::fabs(y1(i, 0)));
        }
      }
      ASSERT_GT(scale, 0.0);
      EXPECT_LT(err, 1e-13 * scale) << "eps " << eps << " ranks " << rmin << ".." << rmax << " nv " << nv;
    }
  }
}

TEST(CoreH2Compress, NonSymmetricKernel) {
  const Points P = uniformGrid(2, -1, 1, 48);
  TestNonsymKernel k(2);
  const Reference R = reference(k, P, 1.0);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8));
  ASSERT_FALSE(A.isSymmetric());
  const double e0 = applyError(A, R);
  for (double eps : {1e-3, 1e-6}) {
    CompressionStats st;
    auto C = compress(A, eps, &st);
    const double err = applyError(C, R);
    std::printf("  non-symmetric kernel N %lld: interpolation %.2e, eps %.0e: error %.2e (bound %.2e), %.2f -> %.2f MB\n",
                (long long)P.n, e0, eps, err, st.error_bound, st.before.lowRankBytes() / 1e6,
                st.after.lowRankBytes() / 1e6);
    EXPECT_FALSE(C.isSymmetric());
    EXPECT_LE(err, 2 * eps);
    EXPECT_LE(st.error_bound, eps);
  }
}

TEST(CoreH2Compress, BadInput) {
  const Points P = uniformGrid(2, -1, 1, 24);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(4, 0.8));
  for (double eps : {0.0, -1e-3, 1.0, 2.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    std::string msg = "NO EXCEPTION";
    try {
      (void)compress(A, eps);
    } catch (const std::invalid_argument& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find("Compression tolerance"), std::string::npos) << "eps " << eps << ": " << msg;
    msg = "NO EXCEPTION";
    try {
      CompressionParams cp;
      cp.eps = eps;
      (void)buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(4, 0.8), cp);
    } catch (const std::invalid_argument& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find("Compression tolerance"), std::string::npos) << "eps " << eps << ": " << msg;
  }
  EXPECT_THROW((void)compress(H2Matrix<Device>(), 1e-3), std::invalid_argument);
  {
    CompressionParams cp;
    cp.max_refinement_passes = -1;
    std::string msg = "NO EXCEPTION";
    try {
      (void)compress(A, cp);
    } catch (const std::invalid_argument& e) {
      msg = e.what();
    }
    EXPECT_NE(msg.find("max_refinement_passes = -1, expected an integer >= 0"), std::string::npos) << msg;
  }
  // Out of memory: estimated first, a clear error instead of a crash (rank 64^2 = 4096 on
  // N = 10^6: the 255 clusters of more than 4096 points need 34 GB of transfers alone; the
  // clusters of at most 4096 points are point nodes of their own size, FracH2_H2Build.hpp).
  {
    const Points G = uniformGrid(2, -1, 1, 1000);
    DDKernelForTests kg(2, 1.5, 2.0 * G.h);
    CompressionParams cp;
    cp.eps = 1e-6;
    std::string msg = "NO EXCEPTION";
    try {
      (void)buildCompressedH2Matrix<Device>(G.x.data(), G.n, 2, kg, h2params(64, 0.8), cp);
    } catch (const std::invalid_argument& e) {
      msg = e.what();
    }
    if (availableHostMemoryBytes() > 0) {
      EXPECT_NE(msg.find("needs an estimated"), std::string::npos) << msg;
      EXPECT_NE(msg.find("available"), std::string::npos) << msg;
    }
  }
}

// Refinement passes (recompressing at the same threshold) only trade time for memory:
// every pass count meets the bound, and more passes never store more.
TEST(CoreH2Compress, RefinementPassesTradeTimeForMemory) {
  const Points P = uniformGrid(2, -1, 1, 64);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  const auto R = reference(k, P, 0.2);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(10, 0.8));
  std::int64_t prev = -1;
  for (int passes : {0, 1, 4}) {
    CompressionParams cp;
    cp.eps = 1e-5;
    cp.max_refinement_passes = passes;
    CompressionStats st;
    auto C = compress(A, cp, &st);
    const double err = applyError(C, R);
    std::printf("  passes %d (used %d): low rank %.2f MB, error %.2e, bound %.2e\n", passes, st.refinement_passes,
                st.after.lowRankBytes() / 1e6, err, st.error_bound);
    EXPECT_LE(st.refinement_passes, passes);
    EXPECT_LE(err, 2e-5);
    EXPECT_LE(st.error_bound, 1e-5);
    if (prev >= 0) EXPECT_LE(st.after.lowRankBytes(), prev) << passes << " passes";
    prev = st.after.lowRankBytes();
  }
}

TEST(CoreH2Compress, InterpolationCannotReachTolerance) {
  const Points P = uniformGrid(2, -1, 1, 64);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  CompressionParams cp;
  cp.eps = 1e-8;
  cp.check_rows = 200;
  cp.print_warning = false;
  CompressionStats st;
  auto C = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(3, 0.8), cp, &st);
  std::printf("  m = 3, eps 1e-8: measured %.2e, warning: %s\n", st.measured_error, st.warning.c_str());
  EXPECT_FALSE(st.tolerance_reached);
  EXPECT_GT(st.measured_error, 2e-8);
  EXPECT_NE(st.warning.find("not reached"), std::string::npos);
  EXPECT_NE(st.warning.find("Chebyshev points per dimension"), std::string::npos);
  EXPECT_NE(st.summary().find("TOLERANCE NOT REACHED"), std::string::npos);
  // A reachable tolerance on the same set: no warning.
  cp.eps = 1e-2;
  auto C2 = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(3, 0.8), cp, &st);
  EXPECT_TRUE(st.tolerance_reached) << st.measured_error;
  EXPECT_TRUE(st.warning.empty());
}

TEST(CoreH2Compress, BoundHoldsForAnyThresholdConstant) {
  // kappa (the threshold constant) trades memory for error; the bound must hold anyway
  // (the fallback lowers tau, refinement passes that would exceed eps are not taken).
  const Points P = uniformGrid(2, -1, 1, 64);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  const Reference R = reference(k, P);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(10, 0.8));
  std::int64_t prev = 0;
  for (double kappa : {0.05, 0.5, 1.5, 8.0, 64.0}) {
    CompressionParams cp;
    cp.eps = 1e-5;
    cp.kappa = kappa;
    CompressionStats st;
    auto C = compress(A, cp, &st);
    const double err = applyError(C, R);
    std::printf("  kappa %5.2f: error %.2e, bound %.2e, tries %d, refinement %d%s, low rank %.2f MB\n", kappa, err,
                st.error_bound, st.threshold_tries, st.refinement_passes,
                st.refinement_stopped_by_bound ? " (stopped by the bound)" : "", st.after.lowRankBytes() / 1e6);
    EXPECT_LE(st.error_bound, cp.eps * (1 + 1e-12)) << "kappa " << kappa;
    EXPECT_LE(err, 2 * cp.eps) << "kappa " << kappa;
    // (memory is not monotone in kappa below ~2: there the fallback sets tau)
    if (kappa >= 8.0 && prev > 0) EXPECT_GT(st.after.lowRankBytes(), prev) << "kappa " << kappa;
    prev = st.after.lowRankBytes();
  }
  CompressionParams bad;
  bad.kappa = 0.0;
  EXPECT_THROW((void)compress(A, bad), std::invalid_argument);
}

// CompressionParams::linear_algebra = Device: the Gram rows and the projection as Kokkos team
// kernels (FracH2_CompressDevice.hpp; here in the host execution space) against the host path
// (Eigen on the host threads): the same ranks and bound, the same products to rounding.  On a
// host build the teams have one thread: the GPU's teams are checked by h2_gpu_check --lean
// (device build against the host build, the same ranks, products within 1e-10).
TEST(CoreH2Compress, DeviceLinearAlgebraMatchesHost) {
  auto relDiff = [](const H2Matrix<Device>& A, const H2Matrix<Device>& B, std::int64_t n) {
    return productDifference(A, B, n, 3, 7);
  };
  // tol: of the products (relative) and of the bound.  A non-symmetric Gram build is less
  // reproducible: the summation order's rounding in G (here the order of the products) moves
  // nearly equal eigenvalues' vectors (as between the parts of a distributed build,
  // core_h2_compress's distributed test).
  auto compare = [&](const char* name, const H2Matrix<Device>& Ld, const CompressionStats& sd,
                     const H2Matrix<Device>& Lh, const CompressionStats& sh, std::int64_t n, double eps,
                     double tol_products = 1e-12, double tol_bound = 1e-9) {
    EXPECT_TRUE(sd.device_linear_algebra) << name;
    EXPECT_FALSE(sh.device_linear_algebra) << name;
    EXPECT_EQ(Ld.rankHost(), Lh.rankHost()) << name;
    EXPECT_NEAR(sd.error_bound, sh.error_bound, tol_bound * sh.error_bound) << name;
    EXPECT_NEAR(sd.norm_fro, sh.norm_fro, 1e-13 * sh.norm_fro) << name;
    EXPECT_EQ(sd.after.lowRankBytes(), sh.after.lowRankBytes()) << name;
    EXPECT_EQ(sd.coupling_blocks_requested, sh.coupling_blocks_requested) << name;
    EXPECT_EQ(sd.coupling_blocks_evaluated, sh.coupling_blocks_evaluated) << name;
    EXPECT_LE(sd.error_bound, eps * (1 + 1e-12)) << name;
    EXPECT_LE(sd.measured_error, 2 * eps) << name;
    const double d = relDiff(Ld, Lh, n);
    std::printf("  %s eps %.0e: device vs host products %.2e, ranks equal %d, bound %.4e / %.4e\n", name, eps, d,
                int(Ld.rankHost() == Lh.rankHost()), sd.error_bound, sh.error_bound);
    EXPECT_LT(d, tol_products) << name;
  };
  struct Case {
    const char* name;
    Points P;
    double eta;
    double chunk;       // CompressionParams::chunk_bytes
    double work;        // CompressionParams::device_work_bytes (small: launches in parts)
    int passes;         // refinement passes (0: the device pass's output is the result)
    double eps = 1e-6;
    int m = 10;  // (12: r0 = 144, the projection's H_s^T and S H_s^T past 40 kB of team scratch)
    // the bounds' agreement: Gram's dropped eigenvalues carry ~u lambda_max of rounding, relative
    // u / eps^2 of the bound in the worst case
    double tol_bound = 1e-9;
  };
  const std::vector<Case> cases = {
      {"grid 72^2", uniformGrid(2, -1, 1, 72), 0.8, 256e6, 256e6, 1},
      {"grid 72^2, small chunks and work, no refinement", uniformGrid(2, -1, 1, 72), 0.8, 2e4, 2e5, 0},
      {"random cloud", randomCloud(2, 3000, -1, 1), 0.6, 256e6, 256e6, 1},
      {"random cloud, small work, no refinement", randomCloud(2, 3000, -1, 1), 0.6, 256e6, 1e5, 0},
      {"grid 72^2, m 12, small work", uniformGrid(2, -1, 1, 72), 0.8, 256e6, 1e6, 1, 1e-7, 12, 1e-6}};
  for (const Case& c : cases) {
    DDKernelForTests k(2, 1.5, 2.0 * c.P.h);
    const H2Params hp = h2params(c.m, c.eta);
    for (auto weights : {CompressionParams::Weights::Gram, CompressionParams::Weights::Qr}) {
      CompressionParams host, dev;
      host.eps = dev.eps = c.eps;
      host.chunk_bytes = dev.chunk_bytes = c.chunk;
      dev.device_work_bytes = c.work;
      host.max_refinement_passes = dev.max_refinement_passes = c.passes;
      host.weights = dev.weights = weights;
      host.check_rows = dev.check_rows = 200;
      host.linear_algebra = CompressionParams::LinearAlgebra::Host;
      dev.linear_algebra = CompressionParams::LinearAlgebra::Device;
      CompressionStats sh, sd;
      auto Lh = buildCompressedH2Matrix<Device>(c.P.x.data(), c.P.n, 2, k, hp, host, &sh);
      auto Ld = buildCompressedH2Matrix<Device>(c.P.x.data(), c.P.n, 2, k, hp, dev, &sd);
      EXPECT_EQ(sd.gram_weights, weights == CompressionParams::Weights::Gram);
      compare(c.name, Ld, sd, Lh, sh, c.P.n, c.eps, 1e-12, c.tol_bound);
    }
  }
  // A non-symmetric kernel (rows and columns in the weights; both blocks of a pair projected).
  const Points P = uniformGrid(2, -1, 1, 40);
  TestNonsymKernel k(2);
  CompressionParams host, dev;
  host.eps = dev.eps = 1e-5;
  host.weights = dev.weights = CompressionParams::Weights::Gram;
  host.linear_algebra = CompressionParams::LinearAlgebra::Host;
  dev.linear_algebra = CompressionParams::LinearAlgebra::Device;
  CompressionStats sh, sd;
  auto Lh = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8), host, &sh);
  auto Ld = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8), dev, &sd);
  compare("non-symmetric grid 40^2", Ld, sd, Lh, sh, P.n, 1e-5, 1e-3 * 1e-5, 1e-4);
  // Auto on a host build: the host threads.
  CompressionParams au;
  CompressionStats sa;
  (void)buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8), au, &sa);
  EXPECT_FALSE(sa.device_linear_algebra);
  CompressionParams bad;
  bad.device_work_bytes = 0;
  EXPECT_THROW((void)buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8), bad),
               std::invalid_argument);
}

// The Gram weights (CompressionParams::Weights::Gram: GEMMs and small eigenproblems) against
// the QR of the stacked blocks, on a grid (congruent blocks once), a random cloud (every block
// its own) and a non-symmetric kernel, for the two-phase and the lean build: both reach eps
// against the kernel, within a few percent of each other's memory, and their products agree to
// the tolerance.  Auto takes Gram from gram_min_eps up and the QR below (the stats say which).
TEST(CoreH2Compress, GramWeightsMatchQr) {
  struct Case {
    const char* name;
    Points P;
    double eta;
  };
  const std::vector<Case> cases = {{"grid 72^2", uniformGrid(2, -1, 1, 72), 0.8},
                                   {"random cloud", randomCloud(2, 3000, -1, 1), 0.6}};
  auto relDiff = [](const H2Matrix<Device>& A, const H2Matrix<Device>& B, std::int64_t n) {
    return productDifference(A, B, n, 2, 11);
  };
  for (const Case& c : cases) {
    DDKernelForTests k(2, 1.5, 2.0 * c.P.h);
    const Reference R = reference(k, c.P);
    const H2Params hp = h2params(10, c.eta);
    auto A = buildH2Matrix<Device>(c.P.x.data(), c.P.n, 2, k, hp);
    for (double eps : {1e-4, 1e-7}) {
      CompressionParams qr, gram;
      qr.eps = gram.eps = eps;
      // (1e-7: small chunks, so that a level's rows span many chunks and pairs cross them)
      if (eps < 1e-5) qr.chunk_bytes = gram.chunk_bytes = 2e4;
      qr.weights = CompressionParams::Weights::Qr;
      gram.weights = CompressionParams::Weights::Gram;
      CompressionStats sq, sg, lq, lg;
      auto Cq = compress(A, qr, &sq);
      auto Cg = compress(A, gram, &sg);
      auto Lq = buildCompressedH2Matrix<Device>(c.P.x.data(), c.P.n, 2, k, hp, qr, &lq);
      auto Lg = buildCompressedH2Matrix<Device>(c.P.x.data(), c.P.n, 2, k, hp, gram, &lg);
      EXPECT_FALSE(sq.gram_weights);
      EXPECT_TRUE(sg.gram_weights);
      EXPECT_FALSE(lq.gram_weights);
      EXPECT_TRUE(lg.gram_weights);
      const double eq = applyError(Cq, R), eg = applyError(Cg, R), elg = applyError(Lg, R);
      const double d2 = relDiff(Cg, Cq, c.P.n), dl = relDiff(Lg, Lq, c.P.n);
      std::printf("  %s eps %.0e: error QR %.3e Gram %.3e (lean %.3e), bound QR %.3e Gram %.3e, low rank MB QR %.3f "
                  "Gram %.3f, Gram vs QR %.2e (lean %.2e)\n",
                  c.name, eps, eq, eg, elg, sq.error_bound, sg.error_bound, sq.after.lowRankBytes() / 1e6,
                  sg.after.lowRankBytes() / 1e6, d2, dl);
      for (const CompressionStats* s : {&sq, &sg, &lq, &lg}) EXPECT_LE(s->error_bound, eps * (1 + 1e-12));
      EXPECT_LE(eg, 2 * eps) << c.name;
      EXPECT_LE(elg, 2 * eps) << c.name;
      EXPECT_NEAR(double(sg.after.lowRankBytes()), double(sq.after.lowRankBytes()), 0.03 * sq.after.lowRankBytes());
      EXPECT_NEAR(double(lg.after.lowRankBytes()), double(lq.after.lowRankBytes()), 0.03 * lq.after.lowRankBytes());
      EXPECT_NEAR(sg.norm_fro, sq.norm_fro, 1e-12 * sq.norm_fro);
      EXPECT_LT(d2, 2 * eps);
      EXPECT_LT(dl, 2 * eps);
    }
    // Auto: Gram at and above gram_min_eps, the QR below it.
    CompressionParams au;
    au.eps = au.gram_min_eps;
    EXPECT_TRUE(au.gramWeights());
    au.eps = 0.5 * au.gram_min_eps;
    EXPECT_FALSE(au.gramWeights());
    CompressionStats sa;
    au.eps = 1e-5;
    (void)compress(A, au, &sa);
    EXPECT_TRUE(sa.gram_weights);
  }
  // A non-symmetric kernel (the weights stack rows and columns).
  const Points P = uniformGrid(2, -1, 1, 40);
  TestNonsymKernel k(2);
  const Reference R = reference(k, P, 1.0);
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, h2params(8, 0.8));
  CompressionParams qr, gram;
  qr.eps = gram.eps = 1e-5;
  qr.weights = CompressionParams::Weights::Qr;
  gram.weights = CompressionParams::Weights::Gram;
  CompressionStats sq, sg;
  auto Cq = compress(A, qr, &sq);
  auto Cg = compress(A, gram, &sg);
  EXPECT_LE(applyError(Cg, R), 2e-5);
  EXPECT_LE(sg.error_bound, 1e-5);
  EXPECT_NEAR(double(sg.after.lowRankBytes()), double(sq.after.lowRankBytes()), 0.03 * sq.after.lowRankBytes());
  EXPECT_LT(relDiff(Cg, Cq, P.n), 2e-5);
}
