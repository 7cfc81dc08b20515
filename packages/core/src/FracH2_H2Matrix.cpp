// FracH2_H2Matrix.cpp -- host-side helpers of the H2 matrix (memory estimate).
#include "FracH2_H2Matrix.hpp"
#include "FracH2_H2BlockKernels.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <unordered_map>
#include <map>
#include <utility>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>

#if defined(FRACH2_HOST_AVX2_DISPATCH)
#include <immintrin.h>
#endif

namespace frach2 {

#if defined(FRACH2_HOST_AVX2_DISPATCH)
namespace detail {

namespace {
/// FRACH2_HOST_ISA: "generic" (baseline x86-64 kernels), "avx2" (no AVX-512), "auto" or unset.
std::string hostIsaRequest() {
  const char* e = std::getenv("FRACH2_HOST_ISA");
  if (!e) return "auto";
  const std::string v(e);
  if (v == "generic" || v == "avx2" || v == "auto") return v;
  if (!v.empty())  // (an environment variable: a warning, not an abort)
    std::fprintf(stderr,
                 "frach2: FRACH2_HOST_ISA=\"%s\" not understood (expected \"generic\", \"avx2\" or \"auto\"); "
                 "using auto\n",
                 e);
  return "auto";
}
}  // namespace

bool detectHostAvx2Fma() {
  if (hostIsaRequest() == "generic") return false;
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

bool detectHostAvx512() {
  if (hostIsaRequest() != "auto") return false;
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512f");
}

namespace {
/// Row a's eight sums (lo: vectors 0-3, hi: 4-7) added to the output: out[a*ldo + q] in the
/// panel layout (ldo: its row stride), out[a + q*ldo] in the column-major one.
template <bool Panel>
__attribute__((target("avx2,fma"), always_inline)) inline void addRow(double* out, std::ptrdiff_t ldo, int a,
                                                                      __m256d lo, __m256d hi) {
  if (Panel) {
    double* oa = out + a * ldo;
    _mm256_storeu_pd(oa, _mm256_add_pd(_mm256_loadu_pd(oa), lo));
    _mm256_storeu_pd(oa + 4, _mm256_add_pd(_mm256_loadu_pd(oa + 4), hi));
  } else {
    alignas(32) double r[kVecBlock];
    _mm256_store_pd(r, lo);
    _mm256_store_pd(r + 4, hi);
    for (int q = 0; q < kVecBlock; ++q) out[a + q * ldo] += r[q];
  }
}

/// The register-blocked core of both kernels below: sum_j M(a, j) XT[j*xld + q] for four
/// rows a at a time (per column j: two loads of XT, four broadcasts of M, eight FMAs).
template <bool Panel>
__attribute__((target("avx2,fma"), always_inline)) inline void rowsTimesXT(const double* B, std::ptrdiff_t rs,
                                                                           std::ptrdiff_t cs, int nr, int nc,
                                                                           const double* XT, std::ptrdiff_t xld,
                                                                           double* out, std::ptrdiff_t ldo) {
  int a = 0;
  for (; a + 4 <= nr; a += 4) {
    const double* b0 = B + a * rs;
    const double* b1 = b0 + rs;
    const double* b2 = b1 + rs;
    const double* b3 = b2 + rs;
    __m256d c00 = _mm256_setzero_pd(), c01 = c00, c10 = c00, c11 = c00, c20 = c00, c21 = c00, c30 = c00,
            c31 = c00;
    for (int j = 0; j < nc; ++j) {
      const __m256d x0 = _mm256_loadu_pd(XT + j * xld), x1 = _mm256_loadu_pd(XT + j * xld + 4);
      __m256d m = _mm256_broadcast_sd(b0 + j * cs);
      c00 = _mm256_fmadd_pd(m, x0, c00);
      c01 = _mm256_fmadd_pd(m, x1, c01);
      m = _mm256_broadcast_sd(b1 + j * cs);
      c10 = _mm256_fmadd_pd(m, x0, c10);
      c11 = _mm256_fmadd_pd(m, x1, c11);
      m = _mm256_broadcast_sd(b2 + j * cs);
      c20 = _mm256_fmadd_pd(m, x0, c20);
      c21 = _mm256_fmadd_pd(m, x1, c21);
      m = _mm256_broadcast_sd(b3 + j * cs);
      c30 = _mm256_fmadd_pd(m, x0, c30);
      c31 = _mm256_fmadd_pd(m, x1, c31);
    }
    addRow<Panel>(out, ldo, a, c00, c01);
    addRow<Panel>(out, ldo, a + 1, c10, c11);
    addRow<Panel>(out, ldo, a + 2, c20, c21);
    addRow<Panel>(out, ldo, a + 3, c30, c31);
  }
  for (; a < nr; ++a) {
    const double* b0 = B + a * rs;
    __m256d c0 = _mm256_setzero_pd(), c1 = c0;
    for (int j = 0; j < nc; ++j) {
      const __m256d m = _mm256_broadcast_sd(b0 + j * cs);
      c0 = _mm256_fmadd_pd(m, _mm256_loadu_pd(XT + j * xld), c0);
      c1 = _mm256_fmadd_pd(m, _mm256_loadu_pd(XT + j * xld + 4), c1);
    }
    addRow<Panel>(out, ldo, a, c0, c1);
  }
}
}  // namespace

__attribute__((target("avx2,fma"))) void blockTimesVectors8Avx2(const double* B, std::ptrdiff_t rs,
                                                                std::ptrdiff_t cs, int nr, int nc,
                                                                const double* XT, double* out,
                                                                std::ptrdiff_t ldo) {
  static_assert(kVecBlock == 8, "two 4-wide halves per row");
  rowsTimesXT<false>(B, rs, cs, nr, nc, XT, kVecBlock, out, ldo);
}

__attribute__((target("avx2,fma"))) void blockTimesPanelsAvx2(const double* B, std::ptrdiff_t rs,
                                                              std::ptrdiff_t cs, int nr, int nc,
                                                              const double* XP, std::ptrdiff_t xld, double* OP,
                                                              std::ptrdiff_t old, int np) {
  static_assert(kVecBlock == 8, "two 4-wide halves per row");
  for (int k = 0; k < np; ++k)
    rowsTimesXT<true>(B, rs, cs, nr, nc, XP + k * kVecBlock, xld, OP + k * kVecBlock, old);
}

namespace {
/// Four rows of M times W * 8 vectors (W zmm registers per row, 4 W accumulators), then
/// single rows: rowsTimesXT's scheme with 512-bit registers.
template <int W>
__attribute__((target("avx512f"), always_inline)) inline void rowsTimesPanels512(const double* B, std::ptrdiff_t rs,
                                                                               std::ptrdiff_t cs, int nr, int nc,
                                                                               const double* XT, std::ptrdiff_t xld,
                                                                               double* out, std::ptrdiff_t ldo) {
  int a = 0;
  for (; a + 4 <= nr; a += 4) {
    const double* b0 = B + a * rs;
    const double* b1 = b0 + rs;
    const double* b2 = b1 + rs;
    const double* b3 = b2 + rs;
    __m512d c0[W], c1[W], c2[W], c3[W];
#pragma GCC unroll 4
    for (int w = 0; w < W; ++w) c0[w] = c1[w] = c2[w] = c3[w] = _mm512_setzero_pd();
    for (int j = 0; j < nc; ++j) {
      __m512d x[W];
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) x[w] = _mm512_loadu_pd(XT + j * xld + 8 * w);
      __m512d m = _mm512_set1_pd(b0[j * cs]);
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) c0[w] = _mm512_fmadd_pd(m, x[w], c0[w]);
      m = _mm512_set1_pd(b1[j * cs]);
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) c1[w] = _mm512_fmadd_pd(m, x[w], c1[w]);
      m = _mm512_set1_pd(b2[j * cs]);
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) c2[w] = _mm512_fmadd_pd(m, x[w], c2[w]);
      m = _mm512_set1_pd(b3[j * cs]);
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) c3[w] = _mm512_fmadd_pd(m, x[w], c3[w]);
    }
#pragma GCC unroll 4
    for (int w = 0; w < W; ++w) {
      double* o = out + a * ldo + 8 * w;
      _mm512_storeu_pd(o, _mm512_add_pd(_mm512_loadu_pd(o), c0[w]));
      _mm512_storeu_pd(o + ldo, _mm512_add_pd(_mm512_loadu_pd(o + ldo), c1[w]));
      _mm512_storeu_pd(o + 2 * ldo, _mm512_add_pd(_mm512_loadu_pd(o + 2 * ldo), c2[w]));
      _mm512_storeu_pd(o + 3 * ldo, _mm512_add_pd(_mm512_loadu_pd(o + 3 * ldo), c3[w]));
    }
  }
  for (; a < nr; ++a) {
    const double* b0 = B + a * rs;
    __m512d c0[W];
#pragma GCC unroll 4
    for (int w = 0; w < W; ++w) c0[w] = _mm512_setzero_pd();
    for (int j = 0; j < nc; ++j) {
      const __m512d m = _mm512_set1_pd(b0[j * cs]);
#pragma GCC unroll 4
      for (int w = 0; w < W; ++w) c0[w] = _mm512_fmadd_pd(m, _mm512_loadu_pd(XT + j * xld + 8 * w), c0[w]);
    }
#pragma GCC unroll 4
    for (int w = 0; w < W; ++w) {
      double* o = out + a * ldo + 8 * w;
      _mm512_storeu_pd(o, _mm512_add_pd(_mm512_loadu_pd(o), c0[w]));
    }
  }
}
}  // namespace

__attribute__((target("avx512f"))) void blockTimesPanelsAvx512(const double* B, std::ptrdiff_t rs,
                                                               std::ptrdiff_t cs, int nr, int nc,
                                                               const double* XP, std::ptrdiff_t xld, double* OP,
                                                               std::ptrdiff_t old, int np) {
  static_assert(kVecBlock == 8, "one zmm register per panel row");
  int k = 0;
  for (; k + 4 <= np; k += 4) rowsTimesPanels512<4>(B, rs, cs, nr, nc, XP + k * 8, xld, OP + k * 8, old);
  for (; k + 2 <= np; k += 2) rowsTimesPanels512<2>(B, rs, cs, nr, nc, XP + k * 8, xld, OP + k * 8, old);
  if (k < np) rowsTimesPanels512<1>(B, rs, cs, nr, nc, XP + k * 8, xld, OP + k * 8, old);
}

namespace {
__attribute__((target("avx2,fma"), always_inline)) inline double sum4(__m256d v) {
  const __m128d h = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd(v, 1));
  return _mm_cvtsd_f64(_mm_add_sd(h, _mm_unpackhi_pd(h, h)));
}
}  // namespace

__attribute__((target("avx2,fma"))) void blockTimesVectorAvx2(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs,
                                                              int nr, int nc, const double* x, double* y) {
  if (cs == 1) {
    // Rows of M contiguous: dot products, four rows at a time sharing each load of x.
    int a = 0;
    for (; a + 4 <= nr; a += 4) {
      const double* b0 = B + a * rs;
      const double* b1 = b0 + rs;
      const double* b2 = b1 + rs;
      const double* b3 = b2 + rs;
      __m256d c0 = _mm256_setzero_pd(), c1 = c0, c2 = c0, c3 = c0;
      int j = 0;
      for (; j + 4 <= nc; j += 4) {
        const __m256d xv = _mm256_loadu_pd(x + j);
        c0 = _mm256_fmadd_pd(_mm256_loadu_pd(b0 + j), xv, c0);
        c1 = _mm256_fmadd_pd(_mm256_loadu_pd(b1 + j), xv, c1);
        c2 = _mm256_fmadd_pd(_mm256_loadu_pd(b2 + j), xv, c2);
        c3 = _mm256_fmadd_pd(_mm256_loadu_pd(b3 + j), xv, c3);
      }
      double s0 = sum4(c0), s1 = sum4(c1), s2 = sum4(c2), s3 = sum4(c3);
      for (; j < nc; ++j) {
        s0 += b0[j] * x[j];
        s1 += b1[j] * x[j];
        s2 += b2[j] * x[j];
        s3 += b3[j] * x[j];
      }
      y[a] += s0;
      y[a + 1] += s1;
      y[a + 2] += s2;
      y[a + 3] += s3;
    }
    for (; a < nr; ++a) {
      const double* b0 = B + a * rs;
      __m256d c0 = _mm256_setzero_pd();
      int j = 0;
      for (; j + 4 <= nc; j += 4) c0 = _mm256_fmadd_pd(_mm256_loadu_pd(b0 + j), _mm256_loadu_pd(x + j), c0);
      double s0 = sum4(c0);
      for (; j < nc; ++j) s0 += b0[j] * x[j];
      y[a] += s0;
    }
  } else if (rs == 1) {
    // Columns of M contiguous (the transpose of a stored block): axpys, 16 outputs in registers.
    int a = 0;
    for (; a + 16 <= nr; a += 16) {
      __m256d c0 = _mm256_loadu_pd(y + a), c1 = _mm256_loadu_pd(y + a + 4), c2 = _mm256_loadu_pd(y + a + 8),
              c3 = _mm256_loadu_pd(y + a + 12);
      for (int j = 0; j < nc; ++j) {
        const double* bj = B + j * cs + a;
        const __m256d xv = _mm256_broadcast_sd(x + j);
        c0 = _mm256_fmadd_pd(_mm256_loadu_pd(bj), xv, c0);
        c1 = _mm256_fmadd_pd(_mm256_loadu_pd(bj + 4), xv, c1);
        c2 = _mm256_fmadd_pd(_mm256_loadu_pd(bj + 8), xv, c2);
        c3 = _mm256_fmadd_pd(_mm256_loadu_pd(bj + 12), xv, c3);
      }
      _mm256_storeu_pd(y + a, c0);
      _mm256_storeu_pd(y + a + 4, c1);
      _mm256_storeu_pd(y + a + 8, c2);
      _mm256_storeu_pd(y + a + 12, c3);
    }
    for (; a + 4 <= nr; a += 4) {
      __m256d c0 = _mm256_loadu_pd(y + a);
      for (int j = 0; j < nc; ++j) c0 = _mm256_fmadd_pd(_mm256_loadu_pd(B + j * cs + a), _mm256_broadcast_sd(x + j), c0);
      _mm256_storeu_pd(y + a, c0);
    }
    for (; a < nr; ++a) {
      double s0 = y[a];
      for (int j = 0; j < nc; ++j) s0 += B[j * cs + a] * x[j];
      y[a] = s0;
    }
  } else {
    blockTimesVectorGeneric(B, rs, cs, nr, nc, x, y);
  }
}

}  // namespace detail
#endif

namespace {
/// For every entry (t, s) of a block-row CSR with s < t and paired(t, s), the index of its
/// partner entry (s, t); -1 for the others.  Throws if a partner is missing.
std::vector<std::int64_t> pairPartners(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                       std::int64_t row0, const std::function<bool(std::int64_t, std::int64_t)>& paired) {
  std::vector<std::int64_t> partner(col.size(), -1);
  for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(ptr.size()); ++i)
    for (std::int64_t b = ptr[i]; b < ptr[i + 1]; ++b) {
      const std::int64_t t = row0 + i, s = col[b];
      if (s >= t || !paired(t, s)) continue;
      const std::int64_t j = s - row0;
      for (std::int64_t c = ptr[j]; c < ptr[j + 1]; ++c)
        if (col[c] == t) { partner[b] = c; break; }
      if (partner[b] < 0) throw std::logic_error("frach2: the block structure is not symmetric");
    }
  return partner;
}

/// Per entry: a run of size(t, s) values for the entries `own` selects, in CSR order;
/// paired entries s < t then take their partner's value.  Last entry: the total.
std::vector<std::int64_t> layOut(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                 std::int64_t row0, const std::function<bool(std::int64_t, std::int64_t)>& paired,
                                 const std::function<bool(std::int64_t, std::int64_t)>& own,
                                 const std::function<std::int64_t(std::int64_t, std::int64_t)>& size) {
  const std::int64_t nb = static_cast<std::int64_t>(col.size());
  std::vector<std::int64_t> off(nb + 1, -1);
  std::int64_t next = 0;
  for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(ptr.size()); ++i)
    for (std::int64_t b = ptr[i]; b < ptr[i + 1]; ++b)
      if (own(row0 + i, col[b])) {
        off[b] = next;
        next += size(row0 + i, col[b]);
      }
  {
    const std::vector<std::int64_t> partner = pairPartners(ptr, col, row0, paired);
    for (std::int64_t b = 0; b < nb; ++b)
      if (partner[b] >= 0) off[b] = off[partner[b]];
  }
  off[nb] = next;
  return off;
}
}  // namespace

std::vector<std::int64_t> pairedBlockOffsets(const std::vector<std::int64_t>& ptr,
                                             const std::vector<std::int64_t>& col, std::int64_t row0,
                                             const std::function<bool(std::int64_t, std::int64_t)>& paired,
                                             const std::function<std::int64_t(std::int64_t, std::int64_t)>& size) {
  return layOut(ptr, col, row0, paired, [&](std::int64_t t, std::int64_t s) { return s >= t || !paired(t, s); },
                size);
}

std::vector<std::int64_t> pairedBlockOffsets(const std::vector<std::int64_t>& ptr,
                                             const std::vector<std::int64_t>& col, std::int64_t row0,
                                             bool pairs_once,
                                             const std::function<std::int64_t(std::int64_t, std::int64_t)>& size) {
  return pairedBlockOffsets(ptr, col, row0, [pairs_once](std::int64_t, std::int64_t) { return pairs_once; }, size);
}

std::vector<std::int64_t> pairSlots(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                    std::int64_t row0, const std::function<bool(std::int64_t, std::int64_t)>& paired,
                                    const std::function<std::int64_t(std::int64_t)>& colsize) {
  return layOut(ptr, col, row0, paired, [&](std::int64_t t, std::int64_t s) { return s > t && paired(t, s); },
                [&](std::int64_t, std::int64_t s) { return colsize(s); });
}

std::vector<std::int64_t> pairSlots(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                    std::int64_t row0, bool pairs_once,
                                    const std::function<std::int64_t(std::int64_t)>& colsize) {
  return pairSlots(ptr, col, row0, [pairs_once](std::int64_t, std::int64_t) { return pairs_once; }, colsize);
}

PartDenseLayout partDenseLayout(const ClusterTree& T, const BlockTree& B, const TreeShare& sh,
                                const std::vector<std::int64_t>& whole_offsets, bool sym) {
  using index_type = std::int64_t;
  const int L = T.leafLevel();
  const index_type lvL = ClusterTree::levelBegin(L);
  if (static_cast<index_type>(whole_offsets.size()) != B.numDense() + 1)
    throw std::invalid_argument("frach2::partDenseLayout: the whole layout must have one entry per dense block plus the size");
  PartDenseLayout out;
  std::map<std::pair<index_type, bool>, index_type> run;  // (whole offset, transposed) -> part offset
  index_type next = 0;
  for (index_type t = sh.row_begin[L]; t < sh.row_end[L]; ++t)
    for (index_type g = B.denseRowPtr()[t - lvL]; g < B.denseRowPtr()[t - lvL + 1]; ++g) {
      const index_type s = B.denseCol()[g];
      const bool paired = sym && sh.ownsRow(L, s);
      const bool transposed = sym && s < t && !paired;
      const auto key = std::make_pair(whole_offsets[g], transposed);
      auto it = run.find(key);
      if (it == run.end()) {
        if (paired && s < t)
          throw std::logic_error("frach2::partDenseLayout: the partner of a paired dense block is missing");
        it = run.emplace(key, next).first;
        PartDenseLayout::Run r;
        r.from = whole_offsets[g];
        r.at = next;
        r.transposed = transposed;
        r.row = t;
        r.col = s;
        out.runs.push_back(r);
        next += T.size(t) * T.size(s);
      }
      out.offsets.push_back(it->second);
    }
  out.offsets.push_back(next);
  return out;
}

std::vector<std::int64_t> denseBlockOffsets(const ClusterTree& T, const BlockTree& B, bool pairs_once) {
  return pairedBlockOffsets(B.denseRowPtr(), B.denseCol(), ClusterTree::levelBegin(T.leafLevel()), pairs_once,
                            [&](std::int64_t t, std::int64_t s) { return T.size(t) * T.size(s); });
}

std::vector<std::int64_t> congruentDenseBlockOffsets(const ClusterTree& T, const BlockTree& B, bool pairs_once,
                                                     std::int64_t* shared_blocks) {
  using i64 = std::int64_t;
  const auto& ptr = B.denseRowPtr();
  const auto& col = B.denseCol();
  const i64 lb = ClusterTree::levelBegin(T.leafLevel());
  const i64 nb = static_cast<i64>(col.size());
  const int d = T.dim();
  const std::vector<double>& X = T.clusterCoords();
  const CongruenceScale scale(T);  // equal to 64 roundings, hashed 1e6 times coarser
  const double tol = scale.tol;
  auto mix = [](std::uint64_t h, std::uint64_t v) { return CongruenceScale::mix(h, v); };
  // (t, s) ~ (t2, s2): same sizes, and one shift c with x[t2_i] = x[t_i] + c, x[s2_j] = x[s_j] + c.
  auto congruent = [&](i64 t, i64 s, i64 t2, i64 s2) {
    if (T.size(t) != T.size(t2) || T.size(s) != T.size(s2)) return false;
    const double* r = &X[T.begin(t) * d];
    const double* r2 = &X[T.begin(t2) * d];
    auto same = [&](i64 a, i64 a2, i64 n) {
      for (i64 p = 0; p < n; ++p)
        for (int k = 0; k < d; ++k)
          if (std::fabs((X[(a2 + p) * d + k] - r2[k]) - (X[(a + p) * d + k] - r[k])) > tol) return false;
      return true;
    };
    return same(T.begin(t), T.begin(t2), T.size(t)) && same(T.begin(s), T.begin(s2), T.size(s));
  };
  std::unordered_map<std::uint64_t, std::vector<i64>> classes;  // hash -> representative blocks
  std::vector<i64> off(nb + 1, -1), row(nb);
  i64 next = 0, shared = 0;
  for (i64 i = 0; i + 1 < static_cast<i64>(ptr.size()); ++i)
    for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
      const i64 t = lb + i, s = col[b];
      row[b] = t;
      if (pairs_once && s < t) continue;
      std::uint64_t h = mix(mix(0, static_cast<std::uint64_t>(T.size(t))), static_cast<std::uint64_t>(T.size(s)));
      const double* r = &X[T.begin(t) * d];
      for (const i64 c : {t, s})
        for (i64 p = T.begin(c); p < T.end(c); ++p)
          for (int k = 0; k < d; ++k)
            h = scale.mix(h, X[p * d + k] - r[k]);
      auto& reps = classes[h];
      for (const i64 c : reps)
        if (congruent(t, s, row[c], col[c])) {
          off[b] = off[c];
          ++shared;
          break;
        }
      if (off[b] < 0) {
        off[b] = next;
        next += T.size(t) * T.size(s);
        reps.push_back(b);
      }
    }
  if (pairs_once) {
    const std::vector<i64> partner = pairPartners(ptr, col, lb, [](i64, i64) { return true; });
    for (i64 b = 0; b < nb; ++b)
      if (partner[b] >= 0) off[b] = off[partner[b]];
  }
  off[nb] = next;
  if (shared_blocks) *shared_blocks = shared;
  return off;
}

H2MemoryEstimate estimateH2Memory(const ClusterTree& T, const BlockTree& B,
                                  const std::vector<double>& r, bool symmetric) {
  H2MemoryEstimate e;
  const int L = T.leafLevel();
  const std::int64_t lb = ClusterTree::levelBegin(L);
  for (std::int64_t i = 0; i < T.numLeaves(); ++i) e.basis += double(T.size(lb + i)) * r[lb + i];
  for (std::int64_t t = 1; t < T.numNodes(); ++t) e.transfer += r[t] * r[ClusterTree::parent(t)];
  for (int l = 0; l <= L; ++l) {
    const auto& ptr = B.couplingRowPtr(l);
    const auto& col = B.couplingCol(l);
    const std::int64_t b0 = ClusterTree::levelBegin(l);
    for (std::size_t i = 0; i + 1 < ptr.size(); ++i)
      for (std::int64_t b = ptr[i]; b < ptr[i + 1]; ++b)
        if (!symmetric || col[b] >= b0 + std::int64_t(i)) e.coupling += r[b0 + i] * r[col[b]];
  }
  e.dense = double(denseBlockOffsets(T, B, symmetric).back());
  double hat = 0;
  for (std::int64_t t = 0; t < T.numNodes(); ++t) hat += r[t];
  // Chebyshev points (built temporarily) + x^, y^ + 2 permuted copies of one vector.
  e.workspace = hat * T.dim() + 2.0 * hat + 2.0 * double(T.numPoints());
  e.index = 4.0 * T.numNodes() + 3.0 * double(B.numCouplingTotal() + B.numDense()) +
            double(T.numPoints());
  e.basis *= 8;
  e.transfer *= 8;
  e.coupling *= 8;
  e.dense *= 8;
  e.workspace *= 8;
  e.index *= 8;
  return e;
}

void checkH2MemoryFits(const H2MemoryEstimate& est, const std::string& parameter, bool on_device) {
  std::ostringstream what;
  what << "frach2::buildH2Matrix: " << parameter << " (couplings " << formatBytes(est.coupling) << ", bases "
       << formatBytes(est.basis) << ", transfers " << formatBytes(est.transfer) << ", dense "
       << formatBytes(est.dense) << ")";
  if (on_device)  // (the host then holds the trees only)
    requireDeviceMemory(est.total(), what.str(), "expected a smaller value or fewer points", true);
  else
    requireHostMemory(est.total(), what.str(), "expected a smaller value", 1.0, true);
}

}  // namespace frach2
