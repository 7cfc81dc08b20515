// bench_h2.cpp -- H^2 construction and apply on a 2D uniform grid (ARCHITECTURE.md §8; benchmarks/h2.md).
//
//   frach2_bench_h2 [N ...]        (default: 4096 16384 65536 262144; N rounded to n^2)
//   options: --m M (10) --eta E (0.8) --leaf L (64) --alpha A (1.5) --reps R (5)
//            --max-gb G (18: skip sizes whose memory estimate exceeds this)
//            --png FILE (write the block structure of the first N as a PNG, like Fig. 4)
//
// Grid n x n on [-1,1]^2, h = 2/(n-1), DD kernel with s = 2h (fracdiff's DDKernel when
// built with it, else the test stand-in with the same formula).  Prints one table:
// construction time, apply time for 1 and 16 vectors, bytes per part, peak RSS, effective
// apply bandwidth (representation bytes / single-vector apply time) next to a STREAM-like
// triad and a read-only sum over 512 MB arrays measured in the same run (same single
// thread: Kokkos Serial), the ratio apply-time / (bytes / read bandwidth), and the
// relative error on sampled rows (5% of rows up to N = 65536, 1000 rows above).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "FracH2_H2Build.hpp"
#include "FracH2_Memory.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Bandwidth {
  double triad_gbs = 0, read_gbs = 0;
};

Bandwidth measureBandwidth() {
  const std::size_t n = (512u << 20) / sizeof(double);  // 512 MB per array
  std::vector<double> a(n, 1.0), b(n, 2.0), c(n, 0.5);
  Bandwidth bw;
  double best = 1e30;
  for (int r = 0; r < 4; ++r) {
    const double t0 = now();
    double* __restrict pa = a.data();
    const double* __restrict pb = b.data();
    const double* __restrict pc = c.data();
    for (std::size_t i = 0; i < n; ++i) pa[i] = pb[i] + 3.0 * pc[i];
    best = std::min(best, now() - t0);
  }
  bw.triad_gbs = 3.0 * n * sizeof(double) / best / 1e9;
  best = 1e30;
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
  bw.read_gbs = double(n) * sizeof(double) / best / 1e9;
  return bw;
}

/// First touch of fresh memory (huge pages advised, as the H2 storage is): on a VM this
/// is far below the streaming bandwidth and is part of every cold construction.
double measureFirstTouchGBs() {
  const std::size_t n = (std::size_t(1) << 30) / sizeof(double);  // 1 GiB
  Kokkos::View<double*, Kokkos::HostSpace> v(Kokkos::view_alloc("touch", Kokkos::WithoutInitializing), n);
  adviseHugePages(v.data(), n * sizeof(double));
  const double t0 = now();
  double* p = v.data();
  for (std::size_t i = 0; i < n; i += 512) p[i] = 1.0;
  return double(n) * sizeof(double) / (now() - t0) / 1e9;
}

struct Row {
  std::int64_t n = 0;
  int levels = 0;
  std::int64_t cpl = 0, dense_blocks = 0, sparsity = 0;
  double t_tree = 0, t_fill = 0, t_apply1 = 0, t_apply16 = 0;
  H2MemoryStats mem;
  double rss = 0, err = -1;
  bool skipped = false;
  double est = 0;
  H2BuildTimings bt;
};

double slope(const std::vector<Row>& rows, double (*f)(const Row&)) {
  // Least-squares log-log slope over the rows with N >= 16384.
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int k = 0;
  for (const auto& r : rows) {
    if (r.skipped || r.n < 16000) continue;
    const double x = std::log(double(r.n)), y = std::log(f(r));
    sx += x; sy += y; sxx += x * x; sxy += x * y; ++k;
  }
  if (k < 2) return NAN;
  return (k * sxy - sx * sy) / (k * sxx - sx * sx);
}

}  // namespace

// --phases: time of each labelled Kokkos kernel of the 1- and 16-vector applies, through the
// Kokkos Tools callbacks (kernels are synchronous on the host, so end - begin is the
// kernel's time).
struct PhaseTimer {
  static std::map<std::string, double>& total() { static std::map<std::string, double> t; return t; }
  static std::vector<std::pair<std::string, double>>& open() { static std::vector<std::pair<std::string, double>> o; return o; }
  static bool& on() { static bool b = false; return b; }
  static void begin(const char* name, const std::uint32_t, std::uint64_t* id) {
    *id = open().size();
    open().emplace_back(name, now());
  }
  static void end(const std::uint64_t id) {
    if (on() && id < open().size()) total()[open()[id].first] += now() - open()[id].second;
    if (id + 1 == open().size()) open().pop_back();
  }
  static void install() {
    Kokkos::Tools::Experimental::set_begin_parallel_for_callback(&begin);
    Kokkos::Tools::Experimental::set_end_parallel_for_callback(&end);
  }
};

int main(int argc, char** argv) {
  std::vector<std::int64_t> Ns;
  bool phases = false;
  int m = 10, reps = 5;
  double eta = 0.8, alpha = 1.5, max_gb = 18.0;
  std::int64_t leaf = 64;
  std::string png;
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
    else if (a == "--reps") reps = std::atoi(next());
    else if (a == "--max-gb") max_gb = std::atof(next());
    else if (a == "--png") png = next();
    else if (a == "--phases") phases = true;
    else if (a == "--help" || a == "-h") {
      std::printf("usage: %s [N ...] [--m M] [--eta E] [--leaf L] [--alpha A] [--reps R] [--max-gb G] [--phases]\n", argv[0]);
      return 0;
    } else Ns.push_back(std::atoll(a.c_str()));
  }
  if (Ns.empty()) Ns = {4096, 16384, 65536, 262144};

  Kokkos::initialize(argc, argv);
  if (phases) PhaseTimer::install();
  std::vector<Row> rows;
  Bandwidth bw;
  double touch_gbs = 0;
  {
    std::printf("# frach2_bench_h2: 2D uniform grid on [-1,1]^2, DD kernel alpha %.2f, s = 2h (%s)\n",
                alpha, kDDKernelName);
    std::printf("# eta %.2f (%s), leaf %lld, m %d (rank %d), Kokkos %s, 1 thread\n", eta,
                "eta*|c_t-c_s| > (D_t+D_s)/2", (long long)leaf, m, m * m,
                Kokkos::DefaultHostExecutionSpace::name());
    for (std::int64_t N : Ns) {
      const int n = static_cast<int>(std::lround(std::sqrt(double(N))));
      const Points P = uniformGrid(2, -1, 1, n);
      Row r;
      r.n = P.n;
      DDKernelForTests k(2, alpha, 2.0 * P.h);
      double t0 = now();
      ClusterTreeParams tp;
      tp.leaf_size = leaf;
      auto tree = std::make_shared<const ClusterTree>(P.x.data(), P.n, 2, tp);
      BlockTreeParams bp;
      bp.eta = eta;
      auto blocks = std::make_shared<const BlockTree>(*tree, bp);
      r.t_tree = now() - t0;
      const auto est = estimateH2Memory(*tree, *blocks, std::vector<double>(tree->numNodes(), double(m * m)), true);
      r.est = est.total();
      r.levels = tree->numLevels();
      r.cpl = blocks->numCouplingTotal();
      r.dense_blocks = blocks->numDense();
      r.sparsity = blocks->sparsityConstant();
      if (!png.empty()) {
        writeBlockStructurePNG(*tree, *blocks, png, 1024);
        std::printf("# block structure of N = %lld written to %s\n", (long long)P.n, png.c_str());
        png.clear();
      }
      if (est.total() > max_gb * 1e9) {
        r.skipped = true;
        std::printf("# N = %lld: estimate %s exceeds --max-gb %.1f: skipped\n", (long long)P.n,
                    formatBytes(est.total()).c_str(), max_gb);
        rows.push_back(r);
        continue;
      }
      t0 = now();
      H2BuildTimings bt;
      auto A = buildH2Matrix<Device>(tree, blocks, k, m, &bt);
      r.t_fill = now() - t0;
      r.bt = bt;
      r.mem = A.memoryStats();
      MV X = randomMV(P.n, 16, 5), Y("Y", P.n, 16);
      auto x1 = Kokkos::subview(X, Kokkos::ALL(), std::make_pair(0, 1));
      auto y1 = Kokkos::subview(Y, Kokkos::ALL(), std::make_pair(0, 1));
      MV X1("X1", P.n, 1), Y1("Y1", P.n, 1);
      Kokkos::deep_copy(X1, x1);
      A.apply(X1, Y1);  // warm-up (work arrays)
      double best = 1e30;
      for (int q = 0; q < reps; ++q) {
        const double s = now();
        A.apply(X1, Y1);
        best = std::min(best, now() - s);
      }
      r.t_apply1 = best;
      auto phaseTimes = [&](const MV& Xp, const MV& Yp, int nrep) {
        PhaseTimer::total().clear();
        PhaseTimer::on() = true;
        for (int q = 0; q < nrep; ++q) A.apply(Xp, Yp);
        PhaseTimer::on() = false;
        std::printf("# N = %lld %d-vector apply by kernel (mean of %d, ms):", (long long)P.n, int(Xp.extent(1)), nrep);
        for (const auto& kv : PhaseTimer::total()) std::printf(" %s %.2f", kv.first.c_str(), 1e3 * kv.second / nrep);
        std::printf("\n");
      };
      if (phases) phaseTimes(X1, Y1, reps);
      A.apply(X, Y);
      best = 1e30;
      for (int q = 0; q < std::max(1, reps / 2); ++q) {
        const double s = now();
        A.apply(X, Y);
        best = std::min(best, now() - s);
      }
      r.t_apply16 = best;
      if (phases) phaseTimes(X, Y, std::max(1, reps / 2));
      (void)y1;
      // Accuracy on sampled rows.
      const double frac = P.n <= 65536 ? 0.05 : 1000.0 / double(P.n);
      const auto srows = sampleRows(P.n, frac, 11);
      const auto exact = exactRows(k, P, X1, srows);
      r.err = relError(Y1, exact, srows);
      r.rss = double(peakResidentBytes());
      rows.push_back(r);
      std::printf("# N = %lld done: build %.2f s (tree+blocks %.2f, alloc %.2f, grids %.2f, bases %.2f,"
                  " transfers %.2f, couplings %.2f, dense %.2f), apply %.4f s, error %.2e\n",
                  (long long)P.n, r.t_tree + r.t_fill, r.t_tree, bt.setup, bt.grids, bt.bases,
                  bt.transfers, bt.couplings, bt.dense, r.t_apply1, r.err);
      std::fflush(stdout);
    }
    // Measured after the matrices are gone (the 1.5 GB of arrays do not count in the RSS
    // of the H2 runs above; peak RSS is per process and monotone).
    bw = measureBandwidth();
    touch_gbs = measureFirstTouchGBs();
  }
  Kokkos::finalize();

  auto mb = [](std::int64_t b) { return double(b) / 1e6; };
  std::printf("\n|       N | lev | coupling | dense | C_sp | tree s | build s | apply1 ms | apply16 ms (/vec) |"
              " dense MB | bases MB | transf MB | coupl MB | total MB | peak RSS MB | eff GB/s |"
              " apply/floor | rel.error |\n");
  std::printf("|--------:|----:|---------:|------:|-----:|-------:|--------:|----------:|------------------:|"
              "---------:|---------:|----------:|---------:|---------:|------------:|---------:|"
              "------------:|----------:|\n");
  for (const auto& r : rows) {
    if (r.skipped) {
      std::printf("| %7lld | %3d | %8lld | %5lld | %4lld | %6.2f | skipped: estimate %.1f GB > limit |\n",
                  (long long)r.n, r.levels, (long long)r.cpl, (long long)r.dense_blocks,
                  (long long)r.sparsity, r.t_tree, r.est / 1e9);
      continue;
    }
    const double bytes = double(r.mem.totalBytes());
    const double eff = bytes / r.t_apply1 / 1e9;
    const double floor_s = bytes / (bw.read_gbs * 1e9);
    std::printf("| %7lld | %3d | %8lld | %5lld | %4lld | %6.2f | %7.2f | %9.2f | %8.1f (%6.2f) |"
                " %8.1f | %8.1f | %9.1f | %8.1f | %8.1f | %11.1f | %8.2f | %11.2f | %9.2e |\n",
                (long long)r.n, r.levels, (long long)r.cpl, (long long)r.dense_blocks,
                (long long)r.sparsity, r.t_tree, r.t_tree + r.t_fill, 1e3 * r.t_apply1,
                1e3 * r.t_apply16, 1e3 * r.t_apply16 / 16, mb(r.mem.dense_bytes),
                mb(r.mem.basis_bytes), mb(r.mem.transfer_bytes), mb(r.mem.coupling_bytes),
                mb(r.mem.totalBytes()), r.rss / 1e6, eff, r.t_apply1 / floor_s, r.err);
  }
  std::printf("\nstreaming bandwidth: triad %.2f GB/s, read-only %.2f GB/s (floor = stored bytes / read-only)\n",
              bw.triad_gbs, bw.read_gbs);
  std::printf("first touch of fresh memory (THP advised): %.2f GB/s -> bytes/touch-rate of the"
              " largest N built: %.1f s of its construction\n",
              touch_gbs, [&] {
                double b = 0;
                for (const auto& r : rows)
                  if (!r.skipped) b = double(r.mem.totalBytes());
                return b / (touch_gbs * 1e9);
              }());
  std::printf("log-log slopes (N >= 16384): build %.3f, apply1 %.3f, apply16 %.3f, memory %.3f\n",
              slope(rows, [](const Row& r) { return r.t_tree + r.t_fill; }),
              slope(rows, [](const Row& r) { return r.t_apply1; }),
              slope(rows, [](const Row& r) { return r.t_apply16; }),
              slope(rows, [](const Row& r) { return double(r.mem.totalBytes()); }));
  return 0;
}
