// bench_fft.cpp -- the FFT operator on uniform grids (FracH2_ToeplitzGridOperator.hpp) beside the
// compressed H^2 operator: construction, stored memory, the memory an apply adds and its time at 1
// and 64 vectors, and the H^2 operator's error measured against the FFT (exact) on every row.
// benchmarks/fft.md.  (Input and output vectors, N x 64 doubles each, are in neither's memory.)
//
//   frach2_bench_fft [Nx ...]   (default 161 321 641 1281)
//   --alpha A (1.5)  --eps E (1e-6: H2 compression tolerance)  --m M (10)  --vectors V (64)
//   --no-h2 (FFT only)  --reps R (3: repetitions of the 1-vector applies; the V-vector ones run twice)
//
// Case 2's grid: Nx x Nx nodes on [-4, 4]^2, the DD kernel with s = 2h; the H2 operator with
// frach2's parameters (m = 10, eta 0.8, leaf 64, minimum gap 4 s), compressed to eps.  The FFT is
// also checked against direct kernel sums on 32 rows.  Times are the best of the repetitions
// (wall clock, all host threads: FRACH2_HOST_THREADS).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "FracH2_DDKernel.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"

using namespace frach2;

namespace {

using Device = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;
using MV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace>;

double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

// The memory an apply adds while it runs: the peak resident size (VmHWM, reset through
// /proc/self/clear_refs) during f() minus the resident size before it, freed heap handed back
// first; -1 where Linux's reset is not available.
template <class F>
double applyExtraMB(const F& f) {
  releaseFreedHeap();  // (else an apply's work array reuses pages still resident from before)
  std::FILE* c = std::fopen("/proc/self/clear_refs", "w");
  if (c == nullptr) {
    f();
    return -1;
  }
  std::fputs("5", c);
  std::fclose(c);
  const double before = static_cast<double>(currentResidentBytes());
  f();
  double peak = -1;
  if (std::FILE* st = std::fopen("/proc/self/status", "r")) {
    char line[256];
    while (std::fgets(line, sizeof line, st))
      if (std::strncmp(line, "VmHWM:", 6) == 0) peak = 1024.0 * std::atof(line + 6);
    std::fclose(st);
  }
  return peak < 0 || before < 0 ? -1 : (peak - before) / 1e6;
}

struct Grid {
  std::vector<double> x;
  std::int64_t n = 0;
  double h = 0;
};

// The nodes of [-4, 4]^2, x fastest (as makeUniformGrid, product before sum).
Grid grid(int nx) {
  Grid g;
  g.h = 8.0 / (nx - 1);
  g.n = static_cast<std::int64_t>(nx) * nx;
  g.x.resize(2 * g.n);
  for (std::int64_t j = 0; j < nx; ++j)
    for (std::int64_t i = 0; i < nx; ++i) {
      volatile double a = g.h * i, b = g.h * j;
      g.x[2 * (j * nx + i)] = -4.0 + a;
      g.x[2 * (j * nx + i) + 1] = -4.0 + b;
    }
  return g;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> sizes;
  double alpha = 1.5, eps = 1e-6;
  int m = 10, nvMany = 64, reps = 3;
  bool h2 = true;
  for (int a = 1; a < argc; ++a) {
    const std::string s = argv[a];
    auto next = [&]() -> const char* {
      if (a + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", s.c_str());
        std::exit(2);
      }
      return argv[++a];
    };
    if (s == "--alpha") alpha = std::atof(next());
    else if (s == "--eps") eps = std::atof(next());
    else if (s == "--m") m = std::atoi(next());
    else if (s == "--vectors") nvMany = std::atoi(next());
    else if (s == "--reps") reps = std::atoi(next());
    else if (s == "--no-h2") h2 = false;
    else if (!s.empty() && s[0] != '-' && std::atoi(s.c_str()) >= 2) sizes.push_back(std::atoi(s.c_str()));
    else {
      std::fprintf(stderr, "unknown argument %s\n", s.c_str());
      return 2;
    }
  }
  if (sizes.empty()) sizes = {161, 321, 641, 1281};
  Kokkos::initialize(argc, argv);
  {
    std::printf("# FFT operator vs compressed H2 operator: Case 2 grid [-4,4]^2, DD kernel alpha = %g, s = 2h; "
                "H2 m = %d, eta 0.8, leaf 64, min gap 4 s, eps = %g; %d host threads\n",
                alpha, m, eps, detail::hostThreads());
    std::printf("| Nx | N | FFT size | FFT build s | FFT stored MB | FFT apply extra MB (1 / %d vec) | FFT 1 vec s | "
                "FFT %d vec s | FFT vs direct (32 rows) | H2 build s | H2 stored MB | H2 apply extra MB (1 / %d vec) | "
                "H2 1 vec s | H2 %d vec s | H2 error vs FFT (all rows) | H2 64-row estimate | peak RSS GB |\n",
                nvMany, nvMany, nvMany, nvMany);
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    std::fflush(stdout);
    for (int nx : sizes) {
      const Grid g = grid(nx);
      const std::int64_t n = g.n;
      const double s = 2 * g.h, V = g.h * g.h;
      const DDKernel<> k(2, alpha, s);
      std::vector<double> vol(static_cast<std::size_t>(n), V);
      double t0 = now();
      const ToeplitzGridOperator F(g.x.data(), vol.data(), n, 2, k);
      const double tFbuild = now() - t0;
      MV X("X", n, nvMany), Y("Y", n, nvMany), Yf1("Yf1", n, 1);
      {
        std::mt19937_64 gen(7);
        std::uniform_real_distribution<double> u(-1, 1);
        for (int c = 0; c < nvMany; ++c)
          for (std::int64_t i = 0; i < n; ++i) X(i, c) = u(gen);
      }
      const double mF1 = applyExtraMB([&] { F.apply(X.data(), n, Yf1.data(), n, 1); });
      const double mFmany = applyExtraMB([&] { F.apply(X.data(), n, Y.data(), n, nvMany); });
      double tF1 = 1e30, tFmany = 1e30;
      for (int r = 0; r < reps; ++r) {
        t0 = now();
        F.apply(X.data(), n, Yf1.data(), n, 1);
        tF1 = std::min(tF1, now() - t0);
      }
      for (int r = 0; r < 2; ++r) {
        t0 = now();
        F.apply(X.data(), n, Y.data(), n, nvMany);
        tFmany = std::min(tFmany, now() - t0);
      }
      // The FFT against direct sums (long double) on 32 rows, column 0.
      double fnum = 0, fden = 0;
      for (int r = 0; r < 32; ++r) {
        const std::int64_t i = r == 0 ? n / 2 : (static_cast<std::int64_t>(r) * 7919 * 104729) % n;
        long double acc = 0;
        for (std::int64_t j = 0; j < n; ++j) acc += static_cast<long double>(k(&g.x[2 * i], &g.x[2 * j])) * V * X(j, 0);
        fnum = std::max(fnum, std::abs(static_cast<double>(acc) - Yf1(i, 0)));
        fden = std::max(fden, std::abs(static_cast<double>(acc)));
      }
      const double fftErr = fnum / fden;
      std::string fsize = std::to_string(F.fftSize()[0]) + "^2";
      char h2cols[512] = "| - | - | - | - | - | - | - ";
      if (h2) {
        H2Params hp;
        hp.cheb_points = m;
        hp.min_gap = 4 * s;
        CompressionParams cp;
        cp.eps = eps;
        cp.print_warning = false;
        CompressionStats st;
        t0 = now();
        const auto H = buildCompressedH2Matrix<Device>(g.x.data(), n, 2, k, hp, cp, &st);
        const double tHbuild = now() - t0;
        // volumes into the input (H2 holds K; A = K diag(V))
        for (int c = 0; c < nvMany; ++c)
          for (std::int64_t i = 0; i < n; ++i) X(i, c) *= V;
        MV Yh1("Yh1", n, 1);
        auto X1 = Kokkos::subview(X, Kokkos::ALL, std::make_pair(0, 1));
        // (the first apply of a column count allocates the matrix's work arrays, which it keeps)
        const double mH1 = applyExtraMB([&] { H.apply(X1, Yh1); });
        const double mHmany = applyExtraMB([&] { H.apply(X, Y); });
        double tH1 = 1e30, tHmany = 1e30;
        for (int r = 0; r < reps; ++r) {
          t0 = now();
          H.apply(X1, Yh1);
          tH1 = std::min(tH1, now() - t0);
        }
        for (int r = 0; r < 2; ++r) {
          t0 = now();
          H.apply(X, Y);
          tHmany = std::min(tHmany, now() - t0);
        }
        double num = 0, den = 0;
        for (std::int64_t i = 0; i < n; ++i) {
          num += (Yh1(i, 0) - Yf1(i, 0)) * (Yh1(i, 0) - Yf1(i, 0));
          den += Yf1(i, 0) * Yf1(i, 0);
        }
        std::snprintf(h2cols, sizeof h2cols, "| %.2f | %.1f | %.0f / %.0f | %.4f | %.3f | %.2e | %.2e ", tHbuild,
                      H.memoryStats().totalBytes() / 1e6, mH1, mHmany, tH1, tHmany, std::sqrt(num / den),
                      st.measured_error);
      }
      std::printf("| %d | %lld | %s | %.3f | %.1f | %.0f / %.0f | %.4f | %.3f | %.1e %s| %.2f |\n", nx,
                  static_cast<long long>(n), fsize.c_str(), tFbuild, F.memoryBytes() / 1e6, mF1, mFmany, tF1, tFmany,
                  fftErr, h2cols, peakResidentBytes() / 1e9);
      std::fflush(stdout);
    }
  }
  Kokkos::finalize();
  return 0;
}
