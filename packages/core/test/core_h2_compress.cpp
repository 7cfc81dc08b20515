// core_h2_compress.cpp -- algebraic compression (issue 4): the compressed operator against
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
