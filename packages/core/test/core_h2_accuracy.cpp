// core_h2_accuracy.cpp -- H^2 apply against the exact dense product (computed here from
// the kernel) on sampled rows (5%, all rows for small N), DD kernel, s = 2h.
//
// Parameters: the paper's (eta 0.8, leaf 64, m 10) on uniform grids.  Irregular point
// sets (disk, random, clustered, N not a multiple of the leaf size) need a stricter eta
// (0.5 - 0.6) to reach 1e-6 at m = 10: with eta 0.8 they miss it (benchmarks/NOTES.md;
// or a minimum gap, below).  3D uses eta 0.5, m = 6 (rank 216): rank 1000 (m = 10) uncompressed would
// need ~14 GB for N = 4096 (and eta 0.8 needs m > 7 in 3D).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>

#include "FracH2_H2Build.hpp"
#include "core_test_env.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

struct Result {
  double err, build_s;
  std::int64_t bytes;
};

double seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Result h2Error(const Points& P, double alpha, int m, double eta, const MV& X,
               const std::vector<std::int64_t>& rows, const std::vector<double>& exact,
               std::int64_t leaf = 64, double min_gap = 0.0) {
  DDKernelForTests k(P.dim, alpha, 2.0 * P.h);
  H2Params p;
  p.cheb_points = m;
  p.eta = eta;
  p.leaf_size = leaf;
  p.min_gap = min_gap;
  const double t0 = seconds();
  auto A = buildH2Matrix<Device>(P.x.data(), P.n, P.dim, k, p);
  const double t1 = seconds();
  MV Y("Y", P.n, X.extent(1));
  A.apply(X, Y);
  return {relError(Y, exact, rows), t1 - t0, A.memoryStats().totalBytes()};
}

Result check(const char* name, const Points& P, double alpha, int m, double eta,
             std::int64_t leaf = 64, double gap_in_s = 0.0) {
  DDKernelForTests k(P.dim, alpha, 2.0 * P.h);
  const auto rows = sampleRows(P.n, 0.05);
  const MV X = randomMV(P.n, 1, 17);
  const auto exact = exactRows(k, P, X, rows);
  const Result r = h2Error(P, alpha, m, eta, X, rows, exact, leaf, gap_in_s * 2.0 * P.h);
  std::printf("  %-34s N %6lld d %d alpha %.1f eta %.2f gap %.0fs m %2d: rel error %.3e  (build %.2f s, %.1f MB)\n",
              name, (long long)P.n, P.dim, alpha, eta, gap_in_s, m, r.err, r.build_s, r.bytes / 1e6);
  return r;
}

}  // namespace

TEST(CoreH2Accuracy, Grid2D_N16384_Alpha15_ChebSweep) {
  std::printf("kernel: %s\n", kDDKernelName);
  const Points P = uniformGrid(2, -1, 1, 128);  // N = 16384, h = 2/127, s = 2h
  ASSERT_EQ(P.n, 16384);
  DDKernelForTests k(2, 1.5, 2.0 * P.h);
  const auto rows = sampleRows(P.n, 0.05);
  const MV X = randomMV(P.n, 1, 17);
  const auto exact = exactRows(k, P, X, rows);
  std::printf("  m   rank   rel.error    build[s]  bytes\n");
  std::vector<double> err;
  const int ms[] = {4, 6, 8, 10, 12};
  for (int m : ms) {
    const Result r = h2Error(P, 1.5, m, 0.8, X, rows, exact);
    std::printf("  %2d  %4d   %.3e   %6.2f    %.1f MB\n", m, m * m, r.err, r.build_s, r.bytes / 1e6);
    err.push_back(r.err);
  }
  EXPECT_LE(err[3], 1e-6) << "m = 10";
  // Geometric decrease: every step of 2 in m gains at least a factor 4 (the test prints the factors).
  for (std::size_t i = 0; i + 1 < err.size(); ++i) EXPECT_LT(err[i + 1], 0.25 * err[i]) << "m = " << ms[i + 1];
  // And the overall rate: m 4 -> 12 at least 4 digits.
  EXPECT_LT(err.back(), 1e-4 * err.front());
}

TEST(CoreH2Accuracy, Grid2D_OtherAlphas) {
  const Points P = uniformGrid(2, -1, 1, 128);
  EXPECT_LE(check("2D grid 128^2", P, 1.1, 10, 0.8).err, 1e-6);
  EXPECT_LE(check("2D grid 128^2", P, 1.9, 10, 0.8).err, 1e-6);
}

TEST(CoreH2Accuracy, OneAndThreeDimensions) {
  EXPECT_LE(check("1D grid", uniformGrid(1, -1, 1, 16384), 1.5, 10, 0.8).err, 1e-6);
  EXPECT_LE(check("3D grid 16^3", uniformGrid(3, -1, 1, 16), 1.5, 6, 0.5).err, 1e-6);
}

TEST(CoreH2Accuracy, IrregularPointSets) {
  EXPECT_LE(check("disk R=1 (96 across)", diskGrid(1.0, 96), 1.5, 10, 0.6).err, 1e-6);
  EXPECT_LE(check("random cloud 2D", randomCloud(2, 8192, -1, 1), 1.5, 10, 0.6).err, 1e-6);
  EXPECT_LE(check("clustered cloud 2D", clusteredCloud(2, 8192), 1.5, 10, 0.5).err, 1e-6);
  EXPECT_LE(check("line embedded in 2D", lineIn2D(8192), 1.5, 10, 0.8).err, 1e-6);
  Points G = uniformGrid(2, -1, 1, 77);  // N = 5929, not a multiple of the leaf size
  EXPECT_NE(G.n % 64, 0);
  EXPECT_LE(check("grid 77^2 (N not k*64)", G, 1.5, 10, 0.6).err, 1e-6);
  EXPECT_LE(check("grid 77^2 (N not k*64), eta 0.8", G, 1.5, 10, 0.8).err, 1e-5);
  Points S = randomCloud(2, 50, -1, 1);  // smaller than one leaf: dense only, exact
  EXPECT_LE(check("N = 50 < leaf size", S, 1.5, 10, 0.8).err, 1e-14);
}

// The paper's eta = 0.8 on every point set, with the "Minimum gap" of 4 smoothing
// lengths that frach2 uses by default: the half-full and irregular leaves that need a
// stricter eta above reach the bound at eta 0.8 once no low-rank pair is closer than 4 s.
TEST(CoreH2Accuracy, IrregularPointSetsEta08MinimumGap) {
  const double gap = 4.0;  // in smoothing lengths s = 2h
  EXPECT_LE(check("disk R=1 (96 across)", diskGrid(1.0, 96), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("random cloud 2D", randomCloud(2, 8192, -1, 1), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("clustered cloud 2D", clusteredCloud(2, 8192), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("line embedded in 2D", lineIn2D(8192), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("grid 77^2 (N not k*64)", uniformGrid(2, -1, 1, 77), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("grid 81^2 (half-full leaves)", uniformGrid(2, -1, 1, 81), 1.5, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("2D grid 128^2 alpha 1.1", uniformGrid(2, -1, 1, 128), 1.1, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("2D grid 128^2 alpha 1.9", uniformGrid(2, -1, 1, 128), 1.9, 10, 0.8, 64, gap).err, 1e-6);
  EXPECT_LE(check("1D grid", uniformGrid(1, -1, 1, 16384), 1.5, 10, 0.8, 64, gap).err, 1e-6);
}
