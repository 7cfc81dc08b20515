// bench_compress.cpp -- compression benchmark (paper §4 Table 1, Figs. 5 and 6; benchmarks/compression.md).
//
//   frach2_bench_compress [N ...]   (default 16384 65536 262144 1048576; N rounded to n^2)
//   --eps E (1e-5)  --m M (10)  --eta E (0.8)  --leaf L (64)  --alpha A (1.5)  --reps R (3)
//   --two-phase-max N (65536: also run buildH2Matrix + compress for N <= this)
//   --fig6 N (0: off; eps sweep 1e-2..1e-8 at this N: lean build at 1e-8, then
//             compress() of that matrix to each looser eps)
//   --csv PREFIX (compression: PREFIX_table1.csv, PREFIX_fig6.csv, PREFIX_ranks.csv)
//
// 2D uniform n x n grid on [-1,1]^2, h = 2/(n-1) (N = 2^odd: 2n x n grid, same h), DD kernel alpha with s = 2h, admissibility
// eta*|c_t-c_s| > (D_t+D_s)/2 (H2Opus' form, FracH2_BlockTree.hpp), leaf 64, m = 10 (rank 100).
// For every N: the memory-lean buildCompressedH2Matrix (interpolation time = tree, bases,
// transfers, dense and the first generation of the coupling blocks; compression time = the
// rest), memory before (estimate of the uncompressed matrix, never allocated) and after per
// part, measured relative error vs direct kernel sums on sampled rows (5% up to N = 65536,
// then 1000 / 256 rows), apply time for 1 and 16 vectors and its ratio to the bytes /
// read-bandwidth floor (bandwidth measured in the same run), peak RSS.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include <sys/resource.h>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_Memory.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// user + system CPU seconds of this process (the VM is shared: wall time is an upper bound).
double cpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec) + double(u.ru_stime.tv_sec) +
         1e-6 * double(u.ru_stime.tv_usec);
}

double readBandwidth() {
  const std::size_t n = (256u << 20) / sizeof(double);
  std::vector<double> a(n, 1.0);
  double best = 1e30;
  volatile double sink = 0;
  for (int r = 0; r < 4; ++r) {
    const double t0 = now();
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    const double* __restrict pa = a.data();
    for (std::size_t i = 0; i + 3 < n; i += 4) {
      s0 += pa[i];
      s1 += pa[i + 1];
      s2 += pa[i + 2];
      s3 += pa[i + 3];
    }
    sink = sink + s0 + s1 + s2 + s3;
    best = std::min(best, now() - t0);
  }
  return double(n) * sizeof(double) / best / 1e9;
}

/// The benchmark's point set: N = n^2 -> n x n grid on [-1,1]^2; N = 2^(2k+1) (not a square)
/// -> 2^(k+1) x 2^k grid with the same spacing h = 2/(nx-1) in both directions (so all leaves
/// hold exactly 64 points, as for the squares); other N -> the nearest square.
Points benchGrid(std::int64_t N) {
  const std::int64_t n = std::llround(std::sqrt(double(N)));
  const bool pow2 = N > 0 && (N & (N - 1)) == 0;
  if (n * n == N || !pow2) return uniformGrid(2, -1, 1, static_cast<int>(n));
  const std::int64_t nx = std::llround(std::sqrt(2.0 * double(N))), ny = nx / 2;
  Points P;
  P.dim = 2;
  P.h = 2.0 / double(nx - 1);
  P.n = nx * ny;
  P.x.resize(2 * P.n);
  const double y0 = -0.5 * P.h * double(ny - 1);
  for (std::int64_t j = 0; j < ny; ++j)
    for (std::int64_t i = 0; i < nx; ++i) {
      P.x[2 * (j * nx + i)] = gridCoordinate(-1.0, P.h, double(i));
      P.x[2 * (j * nx + i) + 1] = gridCoordinate(y0, P.h, double(j));
    }
  return P;
}

double paperGB(std::int64_t n) {
  switch (n) {
    case 16384: return 0.095;
    case 32768: return 0.204;
    case 65536: return 0.403;
    case 131072: return 0.846;
    case 262144: return 1.653;
    case 524288: return 3.471;
    case 1048576: return 6.743;
    case 2097152: return 14.01;
    default: return 0.0;
  }
}

template <class A>
double applySeconds(const A& H, int nv, int reps) {
  MV X = randomMV(H.numRows(), nv, 5);
  MV Y("Y", H.numRows(), nv);
  H.apply(X, Y);  // warm-up (work arrays)
  double best = 1e30;
  for (int r = 0; r < reps; ++r) {
    const double t0 = now();
    H.apply(X, Y);
    best = std::min(best, now() - t0);
  }
  return best;
}

std::string ranksString(const std::vector<int>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? " " : "") + std::to_string(v[i]);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::int64_t> Ns;
  int m = 10, reps = 3, passes = 1;
  double eta = 0.8, alpha = 1.5, eps = 1e-5;
  std::int64_t leaf = 64, two_phase_max = 65536, fig6 = 0;
  std::string csv;
  CompressionParams::Weights weights = CompressionParams::Weights::Auto;
  CompressionParams::LinearAlgebra la = CompressionParams::LinearAlgebra::Auto;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) { std::fprintf(stderr, "missing value after %s\n", a.c_str()); std::exit(2); }
      return argv[++i];
    };
    if (a == "--m") m = std::atoi(next());
    else if (a == "--eta") eta = std::atof(next());
    else if (a == "--leaf") leaf = std::atoll(next());
    else if (a == "--alpha") alpha = std::atof(next());
    else if (a == "--eps") eps = std::atof(next());
    else if (a == "--reps") reps = std::atoi(next());
    else if (a == "--passes") passes = std::atoi(next());
    else if (a == "--two-phase-max") two_phase_max = std::atoll(next());
    else if (a == "--fig6") fig6 = std::atoll(next());
    else if (a == "--csv") csv = next();
    else if (a == "--weights") {
      try {
        weights = CompressionParams::weightsFromName(next());
      } catch (const std::exception& e) {
        std::fprintf(stderr, "--weights: %s\n", e.what());
        return 2;
      }
    }
    else if (a == "--la") {  // CompressionParams::linear_algebra of the lean build
      const std::string v = next();
      if (v == "Host") la = CompressionParams::LinearAlgebra::Host;
      else if (v == "Device") la = CompressionParams::LinearAlgebra::Device;
      else if (v == "Auto") la = CompressionParams::LinearAlgebra::Auto;
      else { std::fprintf(stderr, "--la %s: expected Auto, Host or Device\n", v.c_str()); return 2; }
    }
    else if (a == "--help" || a == "-h") {
      std::printf("usage: %s [N ...] [--eps E] [--m M] [--eta E] [--leaf L] [--alpha A] [--reps R] "
                  "[--two-phase-max N] [--fig6 N] [--passes P (refinement passes, 1)] [--csv PREFIX] [--weights Auto|QR|Gram] [--la Auto|Host|Device]\n", argv[0]);
      return 0;
    } else Ns.push_back(std::atoll(a.c_str()));
  }
  if (Ns.empty() && fig6 == 0) Ns = {16384, 65536, 262144, 1048576};

  Kokkos::initialize(argc, argv);
  {
    const double bw = readBandwidth();
    std::printf("# frach2_bench_compress: 2D uniform grid [-1,1]^2, DD kernel alpha %.2f, s = 2h (%s)\n", alpha,
                kDDKernelName);
    std::printf("# eta %.2f (eta*|c_t-c_s| > (D_t+D_s)/2), leaf %lld, m %d (rank %d), eps %.1e, Kokkos Serial (1 thread)\n",
                eta, (long long)leaf, m, m * m, eps);
    std::printf("# read bandwidth (256 MB, 1 thread) %.2f GB/s\n", bw);
    FILE* ft = nullptr;
    FILE* fr = nullptr;
    if (!csv.empty()) {
      ft = std::fopen((csv + "_table1.csv").c_str(), "w");
      fr = std::fopen((csv + "_ranks.csv").c_str(), "w");
      if (ft)
        std::fprintf(ft, "N,levels,path,t_interp_s,t_compress_s,dense_before_GB,lowrank_before_GB,dense_after_GB,"
                         "lowrank_after_GB,total_after_GB,paper_GB,ratio_to_paper,rel_error,error_bound,rows,"
                         "apply1_s,apply16_s,apply_floor_ratio,peak_rss_GB,wall_s,cpu_s\n");
      if (fr) std::fprintf(fr, "N,eps,level,rank_min,rank_max,rank_mean\n");
    }
    struct Line {
      std::int64_t n;
      std::string path;
      double ti, tc, db, lb, da, la, err, bound, a1, a16, floor_ratio, rss;
      double cpu, wall;
      std::int64_t rows;
      int levels;
    };
    std::vector<Line> lines;
    for (std::int64_t N : Ns) {
      const Points P = benchGrid(N);
      DDKernelForTests k(2, alpha, 2.0 * P.h);
      H2Params hp;
      hp.cheb_points = m;
      hp.eta = eta;
      hp.leaf_size = leaf;
      const std::int64_t nrows = P.n <= 65536 ? P.n / 20 : (P.n <= 262144 ? 1000 : 256);
      if (P.n <= two_phase_max) {
        // Two-phase: full interpolation, then compress().
        const double c0 = cpuSeconds(), w0 = now();
        double t0 = now();
        auto A = buildH2Matrix<Device>(P.x.data(), P.n, 2, k, hp);
        const double ti = now() - t0;
        CompressionStats st;
        t0 = now();
        CompressionParams cp2;
        cp2.eps = eps;
        cp2.max_refinement_passes = passes;
        cp2.weights = weights;
        cp2.linear_algebra = la;
        auto C = compress(A, cp2, &st);
        const double tc = now() - t0;
        const double cpu = cpuSeconds() - c0, wall = now() - w0;
        const auto before = A.memoryStats();
        A = H2Matrix<Device>();
        const auto me = measureRelativeError(C, k, P.x.data(), P.n, 2, nrows);
        const double a1 = applySeconds(C, 1, reps), a16 = applySeconds(C, 16, reps);
        const double bytes = double(st.after.totalBytes());
        lines.push_back({P.n, "two-phase", ti, tc, before.dense_bytes / 1e9, before.lowRankBytes() / 1e9,
                         st.after.dense_bytes / 1e9, st.after.lowRankBytes() / 1e9, me.first, st.error_bound, a1,
                         a16, a1 / (bytes / (bw * 1e9)), peakResidentBytes() / 1e9, cpu, wall,
                         me.second, C.clusterTree().numLevels()});
        std::printf("# N = %lld two-phase: interpolation %.2f s, compress %.2f s, error %.2e\n%s", (long long)P.n, ti,
                    tc, me.first, st.summary().c_str());
        std::fflush(stdout);
      }
      // Memory-lean construction.
      CompressionParams cp;
      cp.eps = eps;
      cp.max_refinement_passes = passes;
      cp.weights = weights;
      cp.linear_algebra = la;
      cp.check_rows = nrows;
      CompressionStats st;
      const double c0 = cpuSeconds();
      const double t0 = now();
      auto C = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, hp, cp, &st);
      const double tt = now() - t0;
      const double cpu = cpuSeconds() - c0;
      const double a1 = applySeconds(C, 1, reps), a16 = applySeconds(C, 16, reps);
      const double bytes = double(st.after.totalBytes());
      lines.push_back({P.n, "lean", st.interpolationSeconds(), tt - st.interpolationSeconds() - st.t_check,
                       st.before.dense_bytes / 1e9, st.before.lowRankBytes() / 1e9, st.after.dense_bytes / 1e9,
                       st.after.lowRankBytes() / 1e9, st.measured_error, st.error_bound, a1, a16,
                       a1 / (bytes / (bw * 1e9)), st.peak_rss_bytes / 1e9, cpu, tt,
                       st.measured_rows, C.clusterTree().numLevels()});
      std::printf("# N = %lld lean: total %.2f s (interpolation %.2f, compression %.2f, check %.2f), error %.2e\n%s",
                  (long long)P.n, tt, st.interpolationSeconds(), tt - st.interpolationSeconds() - st.t_check,
                  st.t_check, st.measured_error, st.summary().c_str());
      if (fr)
        for (std::size_t l = 0; l < st.rank_max.size(); ++l)
          std::fprintf(fr, "%lld,%g,%zu,%d,%d,%.2f\n", (long long)P.n, eps, l, st.rank_min[l], st.rank_max[l],
                       st.rank_mean[l]);
      std::fflush(stdout);
    }
    if (!lines.empty()) {
      std::printf("\n| N | path | interp s | compress s | dense GB before | low-rank GB before | dense GB after | "
                  "low-rank GB after | total GB after | paper GB | ratio | rel. error | bound | apply1 ms | "
                  "apply16 ms (/vec) | apply/floor | peak RSS GB | wall s | CPU s |\n");
      std::printf("|--:|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|\n");
      for (const auto& r : lines) {
        const double tot = r.da + r.la, pg = paperGB(r.n);
        std::printf("| %lld | %s | %.2f | %.2f | %.3f | %.3f | %.3f | %.4f | %.3f | %.3f | %.2f | %.2e | %.2e | "
                    "%.2f | %.1f (%.2f) | %.2f | %.2f | %.1f | %.1f |\n",
                    (long long)r.n, r.path.c_str(), r.ti, r.tc, r.db, r.lb, r.da, r.la, tot, pg,
                    pg > 0 ? tot / pg : 0.0, r.err, r.bound, 1e3 * r.a1, 1e3 * r.a16, 1e3 * r.a16 / 16,
                    r.floor_ratio, r.rss, r.wall, r.cpu);
        if (ft)
          std::fprintf(ft, "%lld,%d,%s,%.4f,%.4f,%.6f,%.6f,%.6f,%.6f,%.6f,%.3f,%.4f,%.4e,%.4e,%lld,%.6f,%.6f,%.4f,%.4f,%.3f,%.3f\n",
                       (long long)r.n, r.levels, r.path.c_str(), r.ti, r.tc, r.db, r.lb, r.da, r.la, tot, pg,
                       pg > 0 ? tot / pg : 0.0, r.err, r.bound, (long long)r.rows, r.a1, r.a16, r.floor_ratio,
                       r.rss, r.wall, r.cpu);
      }
    }
    if (ft) std::fclose(ft);
    if (fr) std::fclose(fr);

    if (fig6 > 0) {
      const Points P = benchGrid(fig6);
      DDKernelForTests k(2, alpha, 2.0 * P.h);
      H2Params hp;
      hp.cheb_points = m;
      hp.eta = eta;
      hp.leaf_size = leaf;
      CompressionParams cp;
      cp.eps = 1e-8;
      cp.weights = weights;
      cp.check_rows = 256;
      cp.print_warning = false;
      CompressionStats st0;
      const double t0 = now();
      auto C0 = buildCompressedH2Matrix<Device>(P.x.data(), P.n, 2, k, hp, cp, &st0);
      std::printf("\n# Fig. 6 at N = %lld: lean build at eps 1e-8 in %.1f s (measured error %.2e), then compress()\n",
                  (long long)P.n, now() - t0, st0.measured_error);
      FILE* f6 = csv.empty() ? nullptr : std::fopen((csv + "_fig6.csv").c_str(), "w");
      if (f6) std::fprintf(f6, "N,eps,lowrank_GB,dense_GB,rel_error,error_bound,max_rank_per_level\n");
      std::printf("| eps | low-rank GB | dense GB | rel. error | max rank per level (0..L) |\n|--:|--:|--:|--:|---|\n");
      for (double e : {1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8}) {
        CompressionStats st;
        CompressionParams ce;
        ce.eps = e;
        ce.weights = weights;
        H2Matrix<Device> C = e == 1e-8 ? C0 : compress(C0, ce, &st);
        if (e == 1e-8) st = st0;
        const auto me = measureRelativeError(C, k, P.x.data(), P.n, 2, 256);
        std::printf("| %.0e | %.4f | %.3f | %.2e | %s |\n", e, st.after.lowRankBytes() / 1e9,
                    st.after.dense_bytes / 1e9, me.first, ranksString(st.rank_max).c_str());
        if (f6)
          std::fprintf(f6, "%lld,%g,%.6f,%.6f,%.4e,%.4e,\"%s\"\n", (long long)P.n, e, st.after.lowRankBytes() / 1e9,
                       st.after.dense_bytes / 1e9, me.first, st.error_bound, ranksString(st.rank_max).c_str());
        std::fflush(stdout);
      }
      if (f6) std::fclose(f6);
    }
  }
  Kokkos::finalize();
  return 0;
}
