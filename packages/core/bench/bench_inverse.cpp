// bench_inverse.cpp -- the hyperpower approximate inverse as a CG preconditioner (paper §4,
// Table 2 and Fig. 8 / 9).
//
//   frach2_bench_inverse [N ...]      (default 1024 2048 4096 8192)
//   --dim D (1)  --alpha A (1.5)  --half-width L (10: [-L, L]^d)  --sigma S (1e-4)
//   --order V (8)  --eps E (1e-8: the operator)  --iterate-eps E (1e-5)  --leaf L (64)  --m M (12)
//   --tol T (1e-2: preconditioner 1 iterates until ||At X - I||_2 < T)  --fixed P (5: preconditioner 2 after P iterations)
//   --start S (scaled: the paper's X_0 = I / lambda_max, as Table 2 and Figs. 8-9 ran; jacobi: the
//            library's default block-Jacobi start, FracH2_Hyperpower.hpp START)
//   --cg-tol T (1e-9)  --csv FILE
//   --only-fixed: preconditioner 2 only (Fig. 8: one inverse per sigma)
//   --diag-maxit K (100000): at most K CG iterations with the diagonal (-1 printed if not converged)
//   --history FILE: CG's relative residual per iteration (diagonal and preconditioners; Fig. 9)
//   --rates: also the many-vector apply rate (vectors / s, GFLOP/s of the apply's own flops) of the
//            operator, of its 1e-6 copy (the products' operator) and of preconditioner 2, for 1 ... 256
//            vectors, beside OpenBLAS dgemm on the same threads (OPENBLAS_NUM_THREADS)
//   --rates-only: only the rates of the operator and its 1e-6 copy (no inverse, no CG)
//   --hierarchical T1,T2,..: instead of the hyperpower inverses, CG with block Jacobi (the leaves)
//            and with the hierarchical factorization (FracH2_HierarchicalFactorization.hpp) at each
//            tolerance, with and without its compensation, built from K recompressed to --factor-eps
//            (1e-6), ranks up to --max-rank (128); construction and CG seconds, iterations, memory
//   --skeleton T1,T2,..: the same with the strong skeletonization factorization
//            (FracH2_SkeletonFactorization.hpp) at each tolerance, from the same recompressed K
//   (FRACH2_HOST_THREADS=1 in the environment: the one-thread apply, for the comparison)
//
// Uniform grid of N points (1D: N points; 2D: sqrt(N)^2) on [-L, L]^d, the DD kernel with
// s = 2h, the operator compressed to --eps, At = -h^d K + sigma I.  For each N: CG on -A U = 1
// (b = 1, from 0, to --cg-tol; sigma is only in the preconditioner) with the diagonal
// (point Jacobi: a scaled identity on a uniform grid), preconditioner 1 (hyperpower until
// the residual estimate is below --tol) and preconditioner 2 (--fixed iterations): CG
// iterations, construction time, memory, per-iteration residual estimates and times.
#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <iostream>
#include <string>
#include <vector>

#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_HierarchicalFactorization.hpp"
#include "FracH2_Hyperpower.hpp"
#include "FracH2_SkeletonFactorization.hpp"
#include "core_test_utils.hpp"

using namespace frach2;
using namespace frach2test;

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// Flops of one vector through A's apply as the apply does them (2 per multiply-add): the leaf
/// bases up and down, the transfers up and down, every coupling block of the block tree (both
/// orientations of a symmetric pair are applied) and every dense block (congruent blocks share
/// storage but are each applied).  Counting stored doubles instead undercounts a near field of
/// shared blocks (benchmarks/inverse.md).
double applyFlopsPerVector(const H2Matrix<Kokkos::DefaultHostExecutionSpace::device_type>& A) {
  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  const auto& rank = A.rankHost();
  double f = 0;
  for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t)
    f += 2.0 * 2.0 * T.size(t) * rank[t];  // leaf basis: up and down
  for (std::int64_t t = 1; t < T.numNodes(); ++t)
    f += 2.0 * 2.0 * rank[t] * rank[ClusterTree::parent(t)];  // transfer: up and down
  for (int l = 0; l < T.numLevels(); ++l) {
    const auto& ptr = B.couplingRowPtr(l);
    const auto& col = B.couplingCol(l);
    const std::int64_t lb = ClusterTree::levelBegin(l);
    for (std::size_t i = 0; i + 1 < ptr.size(); ++i)
      for (std::int64_t k = ptr[i]; k < ptr[i + 1]; ++k) f += 2.0 * rank[lb + i] * rank[col[k]];
  }
  const auto& dptr = B.denseRowPtr();
  const auto& dcol = B.denseCol();
  const std::int64_t lb = ClusterTree::levelBegin(T.leafLevel());
  for (std::size_t i = 0; i + 1 < dptr.size(); ++i)
    for (std::int64_t k = dptr[i]; k < dptr[i + 1]; ++k) f += 2.0 * T.size(lb + i) * T.size(dcol[k]);
  return f;
}

/// The reference the product is measured against: OpenBLAS' dgemm on the same cores
/// (libblas.so.3 of the Debian alternative, loaded at run time so the build needs no BLAS
/// headers), C = A B with A n x n (the block of a level's GEMMs: 64 = a leaf, 512 = a large
/// marshalled batch) and B n x nv.  0 if no BLAS could be loaded.
double dgemmGflops(int n, int nv) {
  using Dgemm = void (*)(const char*, const char*, const int*, const int*, const int*, const double*, const double*,
                         const int*, const double*, const int*, const double*, double*, const int*);
  static Dgemm dgemm = [] {
    void* h = dlopen("libblas.so.3", RTLD_NOW | RTLD_LOCAL);
    return h ? reinterpret_cast<Dgemm>(dlsym(h, "dgemm_")) : nullptr;
  }();
  if (!dgemm) return 0;
  // Many independent products (as a level's blocks), 64 MB of A in all: from memory, as in the apply.
  const int count = std::max(1, static_cast<int>((64 << 20) / (8.0 * n * n)));
  std::vector<double> a(static_cast<std::size_t>(count) * n * n), b(static_cast<std::size_t>(n) * nv), c(b.size());
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = std::sin(0.1 * i);
  for (std::size_t i = 0; i < b.size(); ++i) b[i] = std::cos(0.3 * i);
  const double one = 1, zero = 0;
  double best = 1e300;
  for (int rep = 0; rep < 3; ++rep) {
    const double t0 = now();
    for (int k = 0; k < count; ++k)
      dgemm("N", "N", &n, &nv, &n, &one, a.data() + static_cast<std::size_t>(k) * n * n, &n, b.data(), &n, &zero,
            c.data(), &n);
    best = std::min(best, now() - t0);
  }
  return 2.0 * n * n * nv * count / best / 1e9;
}

/// Many-vector apply rate of A: vectors per second and GFLOP/s (the apply's own flops,
/// applyFlopsPerVector) for nv = 1, 8, 16, 32, 64, 256, best of a few repetitions of at least
/// ~0.3 s; then OpenBLAS dgemm at the same widths (dgemmGflops) for the ratio.
void applyRates(const H2Matrix<Kokkos::DefaultHostExecutionSpace::device_type>& A, const char* what) {
  const std::int64_t n = A.numRows();
  const double stored = A.memoryStats().totalBytes() / 8.0;
  const double flops = applyFlopsPerVector(A);
  std::printf("   apply rate of %s (N = %lld, %.1f MB, %.1f MFLOP per vector):", what, (long long)n, stored * 8 / 1e6,
              flops / 1e6);
  for (int nv : {1, 8, 16, 32, 64, 256}) {
    MV X("X", n, nv), Y("Y", n, nv);
    for (int v = 0; v < nv; ++v)
      for (std::int64_t i = 0; i < n; ++i) X(i, v) = std::sin(0.37 * i + v);
    double best = 1e300;
    for (int rep = 0; rep < 3; ++rep) {
      int calls = 0;
      const double t0 = now();
      double t = 0;
      do {
        A.applyClusterOrder(X, Y);
        ++calls;
        t = now() - t0;
      } while (t < 0.3);
      best = std::min(best, t / calls);
    }
    std::printf(" | nv %d: %.2f ms, %.0f vec/s, %.1f GFLOP/s", nv, best * 1e3, nv / best, flops * nv / best / 1e9);
  }
  std::printf("\n   OpenBLAS dgemm on the same threads (many n x n blocks times n x nv, from memory):");
  for (int nb : {64, 512})
    for (int nv : {16, 64, 256}) std::printf(" | n %d nv %d: %.1f GFLOP/s", nb, nv, dgemmGflops(nb, nv));
  std::printf("\n");
  std::fflush(stdout);
}

/// CG on the operator op (cluster order), preconditioner prec (null: none); b = 1.
int cg(std::int64_t n, const std::function<void(const MV&, const MV&)>& op,
       const std::function<void(const MV&, const MV&)>& prec, double tol, int maxit,
       std::vector<double>* history = nullptr) {
  MV x("x", n, 1), r("r", n, 1), z("z", n, 1), p("p", n, 1), q("q", n, 1);
  for (std::int64_t i = 0; i < n; ++i) r(i, 0) = 1.0;
  auto dot = [&](const MV& a, const MV& b) {
    double s = 0;
    for (std::int64_t i = 0; i < n; ++i) s += a(i, 0) * b(i, 0);
    return s;
  };
  const double nb = std::sqrt(dot(r, r));
  if (prec) prec(r, z); else Kokkos::deep_copy(z, r);
  Kokkos::deep_copy(p, z);
  double rz = dot(r, z);
  for (int k = 1; k <= maxit; ++k) {
    op(p, q);
    const double a = rz / dot(p, q);
    for (std::int64_t i = 0; i < n; ++i) {
      x(i, 0) += a * p(i, 0);
      r(i, 0) -= a * q(i, 0);
    }
    if (history) history->push_back(std::sqrt(dot(r, r)) / nb);
    if (std::sqrt(dot(r, r)) < tol * nb) return k;
    if (prec) prec(r, z); else Kokkos::deep_copy(z, r);
    const double rz2 = dot(r, z);
    for (std::int64_t i = 0; i < n; ++i) p(i, 0) = z(i, 0) + rz2 / rz * p(i, 0);
    rz = rz2;
  }
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard guard(argc, argv);
  std::vector<std::int64_t> sizes;
  int dim = 1, order = 8, fixed = 5, leaf = 64, m = 12;
  bool jacobi_start = false;
  double alpha = 1.5, half = 10, sigma = 1e-4, eps = 1e-8, ieps = 1e-5, tol = 1e-2, cgtol = 1e-9;
  std::string csv;
  bool rates = false, rates_only = false, only_fixed = false;
  std::vector<double> hier_tols;
  std::vector<double> skel_tols;
  int hier_max_rank = 128;
  double factor_eps = 1e-6;
  int diag_maxit = 100000;
  std::string history_file;
  for (int i = 1; i < argc; ++i) {
    auto next = [&]() { return std::string(argv[++i]); };
    const std::string a = argv[i];
    if (a == "--dim") dim = std::stoi(next());
    else if (a == "--alpha") alpha = std::stod(next());
    else if (a == "--half-width") half = std::stod(next());
    else if (a == "--sigma") sigma = std::stod(next());
    else if (a == "--order") order = std::stoi(next());
    else if (a == "--start") {
      const std::string v = next();
      if (v != "scaled" && v != "jacobi") {
        std::fprintf(stderr, "--start: expected scaled or jacobi, got %s\n", v.c_str());
        return 2;
      }
      jacobi_start = v == "jacobi";
    }
    else if (a == "--eps") eps = std::stod(next());
    else if (a == "--iterate-eps") ieps = std::stod(next());
    else if (a == "--leaf") leaf = std::stoi(next());
    else if (a == "--m") m = std::stoi(next());
    else if (a == "--tol") tol = std::stod(next());
    else if (a == "--fixed") fixed = std::stoi(next());
    else if (a == "--cg-tol") cgtol = std::stod(next());
    else if (a == "--csv") csv = next();
    else if (a == "--rates") rates = true;
    else if (a == "--only-fixed") only_fixed = true;
    else if (a == "--diag-maxit") diag_maxit = std::stoi(next());
    else if (a == "--history") history_file = next();
    else if (a == "--rates-only") rates = rates_only = true;
    else if (a == "--factor-eps") factor_eps = std::stod(next());
    else if (a == "--max-rank") hier_max_rank = std::stoi(next());
    else if (a == "--hierarchical" || a == "--skeleton") {
      auto& dst = a == "--skeleton" ? skel_tols : hier_tols;
      std::string v = next();
      for (std::size_t b = 0; b < v.size();) {
        const std::size_t e = std::min(v.find(',', b), v.size());
        dst.push_back(std::stod(v.substr(b, e - b)));
        b = e + 1;
      }
    }
    else if (a[0] != '-') sizes.push_back(std::stoll(a));
    else {
      std::fprintf(stderr, "unknown option %s\n", a.c_str());
      return 2;
    }
  }
  if (sizes.empty()) sizes = {1024, 2048, 4096, 8192};
  FILE* out = csv.empty() ? nullptr : std::fopen(csv.c_str(), "w");
  if (out)
    std::fprintf(out, "N,dim,alpha,sigma,order,build_s,cg_diag,prec1_iterations,prec1_residual,prec1_s,prec1_mb,cg_prec1,"
                      "prec2_residual,prec2_s,prec2_mb,cg_prec2\n");
  std::printf("%8s %5s %8s | %8s | %5s %9s %8s %7s %6s | %9s %8s %7s %6s\n", "N", "build", "", "CG diag", "P1 it",
              "resid", "time s", "MB", "CG", "P2 resid", "time s", "MB", "CG");
  for (std::int64_t n0 : sizes) {
    const int n1 = dim == 1 ? static_cast<int>(n0) : static_cast<int>(std::lround(std::pow(double(n0), 1.0 / dim)));
    const Points P = uniformGrid(dim, -half, half, n1);
    const double h = 2 * half / (n1 - 1);
    const double vol = std::pow(h, dim);
    DDKernelForTests k(dim, alpha, 2 * h);
    H2Params hp;
    hp.cheb_points = m;
    hp.leaf_size = leaf;
    hp.min_gap = 4 * 2 * h;
    CompressionParams cp;
    cp.eps = eps;
    cp.print_warning = false;
    double t0 = now();
    const auto K = buildCompressedH2Matrix<Kokkos::DefaultHostExecutionSpace::device_type>(P.x.data(), P.n, dim, k, hp, cp);
    const double tb = now() - t0;
    const std::int64_t n = P.n;
    if (rates) {
      applyRates(K, "the operator");
      CompressionParams c6;
      c6.eps = 1e-6;
      c6.print_warning = false;
      applyRates(compress(K, c6), "the operator at 1e-6");
      if (rates_only) continue;
    }
    MV tmp("tmp", n, 1);
    auto op = [&](const MV& x, const MV& y) { K.applyClusterOrder(x, y, -vol, 0.0); };
    const double diag = -vol * k(&P.x[0], &P.x[0]);
    auto diagPrec = [&](const MV& x, const MV& y) {
      for (std::int64_t i = 0; i < n; ++i) y(i, 0) = x(i, 0) / diag;
    };
    if (!hier_tols.empty() || !skel_tols.empty()) {
      const detail::LeafBlockScaling<Kokkos::DefaultHostExecutionSpace::device_type> D(K, -vol, 0.0, "block Jacobi");
      MV t1("t1", n, 1);
      auto bj = [&](const MV& x, const MV& y) {
        D.apply(x, t1);
        D.apply(t1, y);
      };
      double tc = now();
      const int itBJ = cg(n, op, bj, cgtol, 100000, nullptr);
      const double sBJ = now() - tc;
      std::printf("N %lld (alpha %g): operator %.1f s, block Jacobi: CG %d iterations, %.2f s\n", (long long)n, alpha,
                  tb, itBJ, sBJ);
      CompressionParams cf;
      cf.eps = factor_eps;
      cf.print_warning = false;
      tc = now();
      const auto Kf = factor_eps > eps ? compress(K, cf) : K;
      const double tcomp = now() - tc;
      for (double tol : skel_tols) {
        SkeletonFactorizationParams sp;
        sp.tolerance = tol;
        tc = now();
        const SkeletonFactorization<Kokkos::DefaultHostExecutionSpace::device_type> F(Kf, -vol, 0.0, sp);
        const double tf = now() - tc;
        tc = now();
        const int itF = cg(n, op, [&](const MV& x, const MV& y) { F.applyClusterOrder(x, y); }, cgtol, 100000, nullptr);
        const double sF = now() - tc;
        const auto& fs = F.stats();
        std::printf("  skeleton factorization, tolerance %g: construction %.2f s (weights %.2f, skeletons %.2f, "
                    "elimination %.2f, assembly %.2f; recompression to %g: %.2f s), CG %d iterations, %.2f s, %.1f MB, "
                    "root %lld, fill blocks %lld, repaired %d; max skeleton per level",
                    tol, tf, fs.seconds_weights, fs.seconds_skeletons, fs.seconds_elimination, fs.seconds_assembly,
                    factor_eps, tcomp, itF, sF, fs.bytes / 1e6, (long long)fs.root_unknowns, (long long)fs.fill_blocks,
                    fs.repaired_pivots);
        for (int r : fs.max_skeleton_per_level) std::printf(" %d", r);
        std::printf("\n");
        std::fflush(stdout);
      }
      for (int comp = 1; comp >= 0; --comp)
        for (double tol : hier_tols) {
          HierarchicalFactorizationParams fp;
          fp.tolerance = tol;
          fp.compensate = comp == 1;
          fp.max_rank = hier_max_rank;
          tc = now();
          const HierarchicalFactorization<Kokkos::DefaultHostExecutionSpace::device_type> F(Kf, -vol, 0.0, fp);
          const double tf = now() - tc;
          tc = now();
          const int itF = cg(n, op, [&](const MV& x, const MV& y) { F.applyClusterOrder(x, y); }, cgtol, 100000, nullptr);
          const double sF = now() - tc;
          const auto& fs = F.stats();
          std::printf("  hierarchical factorization, tolerance %g%s: construction %.2f s (products %.2f s, %lld columns; "
                      "solves %.2f s; bases %.2f s; recompression to %g: %.2f s), CG %d iterations, %.2f s, %.1f MB, max rank per level",
                      tol, comp ? "" : " (no compensation)", tf, fs.seconds_products,
                      static_cast<long long>(fs.product_columns), fs.seconds_solves, fs.seconds_algebra, factor_eps, tcomp, itF, sF,
                      fs.bytes / 1e6);
          for (int r : fs.max_rank_per_level) std::printf(" %d", r);
          std::printf("; capped %d, clamped %d\n", fs.capped_nodes, fs.clamped_values);
          std::fflush(stdout);
        }
      continue;
    }
    std::vector<double> hDiag, h1, h2;
    const int itDiag = cg(n, op, diagPrec, cgtol, diag_maxit, &hDiag);
    HyperpowerParams hpp;
    hpp.order = order;
    hpp.start = jacobi_start ? InverseStart::BlockJacobi : InverseStart::ScaledIdentity;
    hpp.sigma = sigma;
    hpp.iterate_eps = ieps;
    hpp.final_eps = ieps;
    hpp.log = &std::cout;
    // preconditioner 1: until the residual estimate < tol
    hpp.tolerance = tol;
    hpp.max_iterations = 30;
    HyperpowerStats s1, s2;
    int it1 = 0;
    if (!only_fixed) {
      std::printf("-- N = %lld: preconditioner 1\n", (long long)n);
      const auto X1 = hyperpowerInverse(K, -vol, hpp, &s1);
      it1 = cg(n, op, [&](const MV& x, const MV& y) { X1.applyClusterOrder(x, y); }, cgtol, 100000, &h1);
    }
    // preconditioner 2: a fixed number of iterations
    hpp.tolerance = 0;
    hpp.max_iterations = fixed;
    std::printf("-- N = %lld: preconditioner 2\n", (long long)n);
    const auto X2 = hyperpowerInverse(K, -vol, hpp, &s2);
    const int it2 = cg(n, op, [&](const MV& x, const MV& y) { X2.applyClusterOrder(x, y); }, cgtol, 100000, &h2);
    if (rates) applyRates(X2, "preconditioner 2");
    std::printf("   preconditioner 2: max rank per level");
    for (int r : X2.structure().max_rank_per_level) std::printf(" %d", r);
    std::printf("\n");
    if (!history_file.empty()) {
      FILE* hf = std::fopen(history_file.c_str(), "w");
      if (!hf) {
        std::fprintf(stderr, "--history %s: cannot write\n", history_file.c_str());
        return 1;
      }
      std::fprintf(hf, "N,sigma,preconditioner,iteration,relative_residual\n");
      const std::pair<const char*, const std::vector<double>*> hs[] = {
          {"diagonal", &hDiag}, {"preconditioner 1", &h1}, {"preconditioner 2", &h2}};
      for (const auto& h : hs)
        for (std::size_t k = 0; k < h.second->size(); ++k)
          std::fprintf(hf, "%lld,%g,%s,%zu,%.6e\n", (long long)n, sigma, h.first, k + 1, (*h.second)[k]);
      std::fclose(hf);
    }
    const double mb1 = s1.memory.totalBytes() / 1e6, mb2 = s2.memory.totalBytes() / 1e6;
    std::printf("%8lld %5.1f %8s | %8d | %5zu %9.2e %8.1f %7.1f %6d | %9.2e %8.1f %7.1f %6d\n", (long long)n, tb, "", itDiag,
                s1.iterations.size(), s1.final_residual, s1.total_seconds, mb1, it1, s2.final_residual, s2.total_seconds,
                mb2, it2);
    std::fflush(stdout);
    if (out) {
      std::fprintf(out, "%lld,%d,%g,%g,%d,%.3f,%d,%zu,%.4e,%.2f,%.2f,%d,%.4e,%.2f,%.2f,%d\n", (long long)n, dim, alpha, sigma,
                   order, tb, itDiag, s1.iterations.size(), s1.final_residual, s1.total_seconds, mb1, it1,
                   s2.final_residual, s2.total_seconds, mb2, it2);
      std::fflush(out);
    }
  }
  if (out) std::fclose(out);
  return 0;
}
