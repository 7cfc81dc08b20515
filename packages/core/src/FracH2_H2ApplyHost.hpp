// FracH2_H2ApplyHost.hpp -- the apply on host threads (H2Matrix's host path on CPUs with
// AVX2/FMA; the phases are those of multiplyClusterOrder, FracH2_H2Apply.hpp): >= 2 kVecBlock
// vectors by column ranges per thread, fewer (one vector: the Krylov solvers' and time
// steppers' apply) by the loops over clusters on the threads.
//
// Why a path of its own: Debian's Kokkos has only the Serial backend, so the Kokkos kernels
// of the apply run on one core, and two Serial dispatches at once are not safe (Kokkos 3.4
// keeps one global team-scratch buffer for Serial).  The sampling of the approximate inverse
// is many products with blocks of 16-64 vectors (FracH2_H2Sampling.hpp), so here the vectors
// are split into column ranges of whole kVecBlock blocks, one per host thread
// (detail::hostThreads()), and each thread runs all the phases for its columns with plain
// loops and its own scratch: no synchronisation between phases, every stored block read
// once per thread and applied to all of the thread's panels while it is in cache.  The
// thread's x, z, x^, y^ and pair slots W are row-major (detail::Panels; x is transposed in
// and z out once per apply), so the block products need no per-block transposition
// (benchmarks/inverse.md, "Row-major layout per thread").
// Tested against one-vector applies and the dense product (core_h2_apply).
#ifndef FRACH2_H2APPLY_HOST_HPP
#define FRACH2_H2APPLY_HOST_HPP

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#include "FracH2_H2BlockKernels.hpp"
#include "FracH2_HostParallel.hpp"

namespace frach2 {
namespace detail {

#if defined(FRACH2_HOST_AVX2_DISPATCH)
/// Row-major layout of a thread's vectors: np * kVecBlock vectors (nv rounded up; the extra
/// ones are zeros), row i at p + i*ld, ld = np * kVecBlock, its vectors contiguous.  A
/// stored block times these vectors then needs no transposition of its input, reads its
/// input rows as one contiguous piece and adds to contiguous outputs
/// (blockTimesPanelsAvx2); for the small blocks of an H2 matrix (ranks 10-40) the
/// transposition and the strided scatter of the column-major layout cost more than the
/// block's own multiply-adds.
/// np = 0: ONE vector, ld = 1 (the one-vector apply: blockTimesVectorAvx2, no padding).
struct Panels {
  double* p = nullptr;
  std::ptrdiff_t ld = 0;  ///< row stride = np * kVecBlock (1 if np = 0)
  int np = 0;
  double* row(std::int64_t i) const { return p + i * ld; }
  /// Zero rows [r0, r0 + n).
  void zero(std::int64_t r0, std::int64_t n) const { std::fill_n(p + r0 * ld, n * ld, 0.0); }
};

/// Per-thread scratch for the row-major blocks (kept across applies: the pool's threads persist).
inline Panels panelScratch(int slot, std::int64_t rows, int np) {
  thread_local std::vector<double> buf[5];
  const std::ptrdiff_t ld = np > 0 ? static_cast<std::ptrdiff_t>(kVecBlock) * np : 1;
  const std::size_t need = static_cast<std::size_t>(std::max<std::int64_t>(rows, 1)) * ld;
  if (buf[slot].size() < need) buf[slot].resize(need);
  return Panels{buf[slot].data(), ld, np};
}

/// out(a, v) += sum_j M(a, j) x(j, v): M(a, j) = B[a*rs + j*cs] (rs = nc, cs = 1: the stored
/// row-major block; rs = 1, cs = nr: its transpose, read in place), x = rows [xr, xr + nc)
/// of X, out = rows [orow, orow + nr) of O.
inline void panelBlockProduct(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                              const Panels& X, std::int64_t xr, const Panels& O, std::int64_t orow) {
  if (X.np == 0)
    blockTimesVectorAvx2(B, rs, cs, nr, nc, X.row(xr), O.row(orow));
  else if (hostHasAvx512())
    blockTimesPanelsAvx512(B, rs, cs, nr, nc, X.row(xr), X.ld, O.row(orow), O.ld, X.np);
  else
    blockTimesPanelsAvx2(B, rs, cs, nr, nc, X.row(xr), X.ld, O.row(orow), O.ld, X.np);
}

/// O rows [r0, r0 + n) += W rows [w0, w0 + n).
inline void panelAddRows(const Panels& O, std::int64_t r0, const Panels& Wp, std::int64_t w0, std::int64_t n) {
  double* o = O.row(r0);
  const double* w = Wp.row(w0);
  for (std::int64_t a = 0; a < n * O.ld; ++a) o[a] += w[a];
}

/// Run f(v0, v1) on column ranges [v0, v1) of whole kVecBlock blocks, one per host thread
/// (the calling thread takes the first).  Exceptions are rethrown after all have joined.
/// The many-vector apply splits its vectors this way (each thread reads every stored block
/// for its vectors): a split by rows, every block read once per apply for all vectors, was
/// no faster (benchmarks/inverse.md), so the kernel is not waiting on the blocks' traffic.
template <class F>
void hostColumnThreads(int nv, int nthreads, const F& f) {
  const int blocks = (nv + kVecBlock - 1) / kVecBlock;
  const int nt = std::max(1, std::min(nthreads, blocks));
  const int per = (blocks + nt - 1) / nt;
  std::vector<std::pair<int, int>> ranges;
  for (int k = 0; k < nt; ++k) {
    const int v0 = k * per * kVecBlock, v1 = std::min(nv, (k + 1) * per * kVecBlock);
    if (v0 < v1) ranges.emplace_back(v0, v1);
  }
  hostParallelFor(0, static_cast<std::int64_t>(ranges.size()),
                  [&](std::int64_t k) { f(ranges[k].first, ranges[k].second); });
}

/// The one-vector dense near field by classes.  On a grid most dense blocks share storage with
/// congruent ones (a translation-invariant kernel: the block depends only on the two leaves'
/// offset), so one stored block D_o serves hundreds of (t, s) pairs.  Applied pair by pair that is
/// a matrix-vector product per pair, bound by reading D_o from cache for 2 flops per entry; the
/// pairs of one class taken together are D_o times a panel of their x_s, a matrix-matrix product
/// that reuses each loaded entry of D_o for kVecBlock vectors at a time (the many-vector
/// kernel's rate instead of the one-vector kernel's).  Products are the stored block (in = s,
/// out = t) or, for the mirror of a symmetric pair stored once, its transpose (in = t, out = s).
/// The outputs are split by leaf into one part per host thread, so each thread adds to its own
/// rows of z (no atomics, no reduction); within a part a class's products go in chunks of at
/// most kChunk (the panels stay in cache).
struct HostNearFieldPlan {
  static constexpr int kChunk = 64;
  struct Product {
    std::int64_t in, out;  // first point (cluster order) of the input and the output rows
  };
  struct Chunk {
    std::int64_t off;   // the stored block (dense_ offset)
    std::ptrdiff_t rs, cs;  // M(a, j) = D[off + a*rs + j*cs]
    int nr, nc;             // output rows, input rows
    std::int64_t first;     // products [first, first + count)
    int count;
  };
  std::vector<Product> products;
  std::vector<Chunk> chunks;
  std::vector<std::int64_t> part_begin;  // chunks of part k: [part_begin[k], part_begin[k + 1])
  std::int64_t classes = 0;              // distinct (block, orientation)
  bool worthwhile = false;               // classes of kMinimumClassSize products on average
  static constexpr int kMinimumClassSize = 4;
};

/// The plan from the dense block-row CSR of the leaves [lb, lb + nleaves) (whole matrix):
/// ptr/col/off as H2Matrix stores them, begin/end the leaves' point ranges, pairs_once for a
/// symmetric matrix's pairs stored once; parts: the host threads.
template <class Ptr, class Col, class Beg, class End>
std::shared_ptr<const HostNearFieldPlan> buildHostNearFieldPlan(std::int64_t lb, std::int64_t nleaves, const Ptr& ptr,
                                                                const Col& col, const std::vector<std::int64_t>& off,
                                                                const Beg& beg, const End& end, bool pairs_once,
                                                                int parts) {
  using i64 = std::int64_t;
  auto plan = std::make_shared<HostNearFieldPlan>();
  struct Item {
    i64 part, off;
    int transposed;
    i64 in, out;
    int nr, nc;
  };
  std::vector<Item> items;
  // output leaves split into parts of about equal numbers of products
  i64 total = 0;
  for (i64 i = 0; i < nleaves; ++i) total += ptr(i + 1) - ptr(i);
  auto partOfLeaf = [&](i64 leaf) {  // (leaf - lb): by the CSR position of its row, products ~ entries
    return std::min<i64>(parts - 1, static_cast<i64>(ptr(leaf) * parts / std::max<i64>(1, total)));
  };
  for (i64 i = 0; i < nleaves; ++i) {
    const i64 t = lb + i;
    const int nt = static_cast<int>(end(t) - beg(t));
    for (i64 bb = ptr(i); bb < ptr(i + 1); ++bb) {
      const i64 s = col(bb);
      const int ns = static_cast<int>(end(s) - beg(s));
      if (pairs_once && s < t) continue;  // (the mirror: the transposed product of (s, t) below)
      items.push_back({partOfLeaf(i), off[bb], 0, beg(s), beg(t), nt, ns});
      if (pairs_once && s > t) items.push_back({partOfLeaf(s - lb), off[bb], 1, beg(t), beg(s), ns, nt});
    }
  }
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) {
    if (a.part != b.part) return a.part < b.part;
    if (a.off != b.off) return a.off < b.off;
    if (a.transposed != b.transposed) return a.transposed < b.transposed;
    return a.out < b.out;
  });
  plan->products.reserve(items.size());
  plan->part_begin.assign(parts + 1, 0);
  i64 prevOff = -1;
  int prevT = -1;
  std::vector<std::pair<i64, int>> distinct;
  for (std::size_t k = 0; k < items.size(); ++k) {
    const Item& it = items[k];
    distinct.emplace_back(it.off, it.transposed);
    const bool same = !plan->chunks.empty() && k > 0 && items[k - 1].part == it.part && it.off == prevOff &&
                      it.transposed == prevT && plan->chunks.back().count < HostNearFieldPlan::kChunk;
    if (!same) {
      HostNearFieldPlan::Chunk c;
      c.off = it.off;
      // the stored block is (out rows of the non-transposed product) x (its in rows), row-major
      c.rs = it.transposed ? 1 : it.nc;
      c.cs = it.transposed ? it.nr : 1;
      c.nr = it.nr;
      c.nc = it.nc;
      c.first = static_cast<i64>(plan->products.size());
      c.count = 0;
      plan->chunks.push_back(c);
      ++plan->part_begin[it.part + 1];
    }
    plan->products.push_back({it.in, it.out});
    ++plan->chunks.back().count;
    prevOff = it.off;
    prevT = it.transposed;
  }
  for (int k = 0; k < parts; ++k) plan->part_begin[k + 1] += plan->part_begin[k];
  std::sort(distinct.begin(), distinct.end());
  plan->classes = static_cast<i64>(std::unique(distinct.begin(), distinct.end()) - distinct.begin());
  plan->worthwhile = plan->classes > 0 && static_cast<i64>(plan->products.size()) >=
                                              HostNearFieldPlan::kMinimumClassSize * plan->classes;
  return plan;
}

/// z[out + a] += sum_j M(a, j) x[in + j] for every product of part k of the plan (D: the stored
/// dense blocks; x, z: one vector in cluster order).
inline void applyHostNearFieldPart(const HostNearFieldPlan& plan, int k, const double* D, const double* x,
                                   double* z) {
  thread_local std::vector<double> xbuf, obuf;
  for (std::int64_t c = plan.part_begin[k]; c < plan.part_begin[k + 1]; ++c) {
    const HostNearFieldPlan::Chunk& ch = plan.chunks[c];
    const int np = (ch.count + kVecBlock - 1) / kVecBlock;
    const std::ptrdiff_t ld = static_cast<std::ptrdiff_t>(np) * kVecBlock;
    if (xbuf.size() < static_cast<std::size_t>(ch.nc * ld)) xbuf.resize(ch.nc * ld);
    if (obuf.size() < static_cast<std::size_t>(ch.nr * ld)) obuf.resize(ch.nr * ld);
    const HostNearFieldPlan::Product* pr = plan.products.data() + ch.first;
    // the class's inputs as a row-major panel (row j: x[in_p + j] of every product p), zeros past count
    for (int j = 0; j < ch.nc; ++j) {
      double* row = xbuf.data() + j * ld;
      for (int p = 0; p < ch.count; ++p) row[p] = x[pr[p].in + j];
      for (std::ptrdiff_t p = ch.count; p < ld; ++p) row[p] = 0.0;
    }
    std::fill_n(obuf.data(), ch.nr * ld, 0.0);
    const Panels X{xbuf.data(), ld, np}, O{obuf.data(), ld, np};
    panelBlockProduct(D + ch.off, ch.rs, ch.cs, ch.nr, ch.nc, X, 0, O, 0);
    for (int a = 0; a < ch.nr; ++a) {
      const double* row = obuf.data() + a * ld;
      for (int p = 0; p < ch.count; ++p) z[pr[p].out + a] += row[p];
    }
  }
}
#endif

}  // namespace detail

#if defined(FRACH2_HOST_AVX2_DISPATCH)
template <class Device>
const detail::HostNearFieldPlan* H2Matrix<Device>::hostNearFieldPlan() const {
  if (!near_plan_) {
    const ClusterTree& T = *tree_;
    const int L = T.leafLevel();
    near_plan_ = detail::buildHostNearFieldPlan(ClusterTree::levelBegin(L), T.numLeaves(), dense_ptr_, dense_col_,
                                                dense_off_h_, node_begin_, node_end_, symmetric_,
                                                std::max(1, detail::hostThreads()));
  }
  return near_plan_->worthwhile ? near_plan_.get() : nullptr;
}

template <class Device>
std::int64_t H2Matrix<Device>::hostNearFieldClasses() const {
  if constexpr (std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value) {
    if (!share_.whole() || !detail::hostHasAvx2Fma()) return 0;
    const detail::HostNearFieldPlan* p = hostNearFieldPlan();
    return p ? p->classes : 0;
  } else {
    return 0;
  }
}

template <class Device>
void H2Matrix<Device>::multiplyClusterOrderHost(const const_multivector_type& Xc, const multivector_type& Z, int v0,
                                                int v1, bool parallel_rows, const HatExchange* exchange,
                                                int sibling_level) const {
  using detail::kVecBlock;
  using detail::panelAddRows;
  using detail::panelBlockProduct;
  using detail::Panels;
  using idx = std::ptrdiff_t;
  const int nv = v1 - v0;
  const int np = nv == 1 ? 0 : (nv + kVecBlock - 1) / kVecBlock;  // 0: one vector (Panels)
  const ClusterTree& T = *tree_;
  const int L = T.leafLevel();
  const TreeShare& sh = share_;  // a part of a distributed matrix: its rows (see multiplyClusterOrder)
  const index_type lb = sh.row_begin[L], le = sh.row_end[L];
  const index_type nleaves = sh.numRows(L);
  const index_type n_all = T.numPoints();
  const idx ldx = static_cast<idx>(Xc.stride(1)), ldz = static_cast<idx>(Z.stride(1));
  const double* X = Xc.data() + v0 * ldx;
  double* Zp = Z.data() + v0 * ldz;
  const auto& rank = rank_;
  const auto& hoff = hat_off_;
  const auto& nbeg = node_begin_;
  const auto& nend = node_end_;
  const double* U = basis_.data();
  const bool pairs_once = symmetric_;
  const int top = top_;
  // The loops over clusters / rows: on the host threads (parallel_rows: every iteration
  // writes its own rows and pair slots) or on this thread alone (one column range per thread).
  auto loop = [&](index_type b, index_type e, const auto& f) {
    if (parallel_rows && e - b >= 32)  // (a dispatch costs more than a small level: on this thread)
      detail::hostParallelFor(b, e, [&](std::int64_t i) { f(static_cast<index_type>(i)); });
    else
      for (index_type i = b; i < e; ++i) f(i);
  };
  // The panels (the calling thread's scratch; with parallel_rows all threads work in them):
  // x and z (points), x^ and y^ (hat rows), W (pair slots).
  const Panels XP = detail::panelScratch(0, n_all, np);
  const Panels ZP = detail::panelScratch(1, n_all, np);
  const Panels HX = detail::panelScratch(2, hat_size_, np);
  const Panels HY = detail::panelScratch(3, hat_size_, np);
  const Panels WP = detail::panelScratch(4, max_wsize_, np);
  // A part (with its exchange) reads and writes only its own points' rows and its halo points:
  // the own rows now, the halo rows when they have arrived (before its dense near field, which
  // runs while its x^ travel; the whole matrix: in the last phase with U y^, as always).
  const bool part = !sh.whole() && exchange != nullptr;
  // sibling_level >= 0 (applySiblingBlocks): a block (t, s) of level l counts only if t and s
  // have one ancestor on sibling_level and different ones on the level below it (heap numbering:
  // the ancestor of t on level l - d is ((t + 1) >> d) - 1).
  const bool masked = sibling_level >= 0;
  auto keep = [&](int l, index_type t, index_type s) {
    if (!masked) return true;
    if (l <= sibling_level) return false;
    const int d = l - sibling_level;
    return ((t + 1) >> d) == ((s + 1) >> d) && ((t + 1) >> (d - 1)) != ((s + 1) >> (d - 1));
  };
  // One vector, the whole matrix: the dense near field by classes where blocks share storage.
  const detail::HostNearFieldPlan* classes =
      (np == 0 && sh.whole() && !masked) ? hostNearFieldPlan() : nullptr;
  const index_type p0 = part ? sh.point_begin : 0, p1 = part ? sh.point_end : n_all;
  // x -> row-major (the vectors past nv are zeros).
  const int w = static_cast<int>(XP.ld);
  auto copyIn = [&](index_type i) {
    double* r = XP.row(i);
    for (int q = 0; q < nv; ++q) r[q] = X[i + q * ldx];
    for (int q = nv; q < w; ++q) r[q] = 0.0;
  };
  loop(p0, p1, copyIn);
  // Gather of the single-read apply: rows rows(t) = (first, count) of every row t of a
  // block-row CSR (nrows rows from row0) += the slot W(wslot(b)) of each entry (t, s), s < t,
  // written by row s (the host twin of detail::gatherPairSlots).
  auto gatherPairSlots = [&](index_type nrows, index_type row0, const auto& ptr, const auto& col,
                             const auto& wslot, const Panels& out, const auto& rows) {
    loop(0, nrows, [&](index_type i) {
      const index_type t = row0 + i;
      const auto fr = rows(t);
      for (index_type bb = ptr(i); bb < ptr(i + 1); ++bb)
        if (col(bb) < t && col(bb) >= row0) panelAddRows(out, fr.first, WP, wslot(bb), fr.second);
    });
  };
  // 5a. the dense near field z_t = sum_s D_ts x_s (pairs as in 3.), into zeroed rows of z
  // (a part: before the couplings, while its x^ travel; the whole matrix: fused into 5.)
  const double* D = dense_.data();
  auto addDense = [&](index_type t, index_type b, int n) {
    for (index_type bb = dense_ptr_(t - lb); bb < dense_ptr_(t - lb + 1); ++bb) {
      const index_type s = dense_col_(bb);
      const bool paired = pairs_once && s >= lb && s < le;
      if (paired && s < t) continue;
      const int ns = static_cast<int>(nend(s) - nbeg(s));
      if (!keep(L, t, s)) {
        if (paired && s > t) WP.zero(dense_wslot_(bb), ns);  // (row s gathers the slot)
        continue;
      }
      const double* Db = D + dense_off_(bb);
      panelBlockProduct(Db, ns, 1, n, ns, XP, nbeg(s), ZP, b);
      if (paired && s > t) {
        WP.zero(dense_wslot_(bb), ns);
        panelBlockProduct(Db, 1, ns, ns, n, XP, b, WP, dense_wslot_(bb));
      }
    }
  };
  auto gatherDensePairs = [&]() {
    if (pairs_once)
      gatherPairSlots(nleaves, lb, dense_ptr_, dense_col_, dense_wslot_, ZP,
                      [&](index_type t) { return std::make_pair(nbeg(t), nend(t) - nbeg(t)); });
  };
  auto partDenseNearField = [&]() {
    if (exchange->halo_points) exchange->halo_points();
    const auto& hp = halo_points_;
    loop(0, static_cast<index_type>(hp.size()), [&](index_type k) { copyIn(hp[k]); });
    loop(0, nleaves, [&](index_type i) {
      const index_type t = lb + i, b = nbeg(t);
      const int n = static_cast<int>(nend(t) - b);
      ZP.zero(b, n);
      addDense(t, b, n);
    });
    gatherDensePairs();
  };
  // A part's exchange of x^ (row-major panels here, LayoutLeft x^ in the calls), once per apply:
  // its own nodes' x^ go out, its dense near field is computed, its halo nodes' x^ come in.
  bool exchanged = !part;
  auto exchangeOnce = [&]() {
    if (exchanged) return;
    exchanged = true;
    if (!exchange->receive)
      throw std::logic_error("frach2::H2Matrix: a part of a distributed matrix needs an x^ exchange");
    ensureWorkspace(nv);
    auto xh = xhat_;
    for (int l = sh.split; l <= L; ++l)  // (its own subtrees' nodes: what the others read)
      for (index_type t = sh.row_begin[l]; t < sh.row_end[l]; ++t)
        for (index_type a = hoff(t); a < hoff(t) + rank(t); ++a)
          for (int q = 0; q < nv; ++q) xh(a, q) = HX.row(a)[q];
    if (exchange->post) exchange->post(xh, nv);
    partDenseNearField();
    exchange->receive(xh, nv);
    for (index_type t : halo_nodes_)
      for (index_type a = hoff(t); a < hoff(t) + rank(t); ++a)
        for (int q = 0; q < nv; ++q) HX.row(a)[q] = xh(a, q);
  };
  if (top >= 0) {
    // 1. leaf upsweep: x^_t = U_t^T x_t (U_t: n x r row-major, its transpose read in place)
    loop(0, nleaves, [&](index_type i) {
      const index_type t = lb + i;
      const int r = rank(t);
      const index_type o = hoff(t), b = nbeg(t);
      const int n = static_cast<int>(nend(t) - b);
      HX.zero(o, r);
      panelBlockProduct(U + basis_off_(i), 1, r, r, n, XP, b, HX, o);
    });
    // 2. transfer upsweep: x^_t = sum_c E_c^T x^_c (E_c: r_c x r row-major)
    for (int l = L - 1; l >= top; --l) {
      if (l < sh.split) exchangeOnce();
      const double* E = transfer_[l + 1].data();
      const auto& eoff = transfer_off_[l + 1];
      const index_type b0 = sh.row_begin[l], bc = sh.transfer_begin[l + 1];
      loop(b0, sh.row_end[l], [&](index_type t) {
        const int r = rank(t);
        const index_type o = hoff(t);
        HX.zero(o, r);
        for (int c = 0; c < 2; ++c) {
          const index_type ch = 2 * t + 1 + c;
          panelBlockProduct(E + eoff(ch - bc), 1, r, r, rank(ch), HX, hoff(ch), HX, o);
        }
      });
    }
    exchangeOnce();
    // 3. coupling: y^_t = sum_s S_ts x^_s; a pair (t, s), s > t, stored once: S^T x^_t into its slot
    for (int l = top; l <= L; ++l) {
      const double* S = coupling_[l].data();
      const auto& ptr = cpl_ptr_[l];
      const auto& col = cpl_col_[l];
      const auto& off = cpl_off_[l];
      const auto& wslot = cpl_wslot_[l];
      const index_type b0 = sh.row_begin[l], e0 = sh.row_end[l];
      const index_type nlev = e0 - b0;
      loop(0, nlev, [&](index_type i) {
        const index_type t = b0 + i;
        const int r = rank(t);
        const index_type o = hoff(t);
        HY.zero(o, r);
        for (index_type bb = ptr(i); bb < ptr(i + 1); ++bb) {
          const index_type s = col(bb);
          const bool paired = pairs_once && s >= b0 && s < e0;
          if (paired && s < t) continue;
          const int rs = rank(s);
          if (!keep(l, t, s)) {
            if (paired && s > t) WP.zero(wslot(bb), rs);
            continue;
          }
          const double* Sb = S + off(bb);
          panelBlockProduct(Sb, rs, 1, r, rs, HX, hoff(s), HY, o);
          if (paired && s > t) {
            WP.zero(wslot(bb), rs);
            panelBlockProduct(Sb, 1, rs, rs, r, HX, o, WP, wslot(bb));
          }
        }
      });
      if (pairs_once)
        gatherPairSlots(nlev, b0, ptr, col, wslot, HY,
                        [&](index_type t) { return std::make_pair(hoff(t), static_cast<index_type>(rank(t))); });
    }
    // 4. downsweep: y^_c += E_c y^_parent
    for (int l = top + 1; l <= L; ++l) {
      const double* E = transfer_[l].data();
      const auto& eoff = transfer_off_[l];
      const index_type b0 = sh.row_begin[l], tb = sh.transfer_begin[l];
      loop(0, sh.numRows(l), [&](index_type k) {
        const index_type c = b0 + k, p = (c - 1) / 2;
        const int rc = rank(c), rp = rank(p);
        panelBlockProduct(E + eoff(c - tb), rp, 1, rc, rp, HY, hoff(p), HY, hoff(c));
      });
    }
  }
  exchangeOnce();  // (no coupling blocks at all: the exchange and the dense near field still run)
  // 5. leaves: z_t = U_t y^_t (+ 5a. for the whole matrix)
  loop(0, nleaves, [&](index_type i) {
    const index_type t = lb + i;
    const index_type b = nbeg(t);
    const int n = static_cast<int>(nend(t) - b);
    if (!part) ZP.zero(b, n);
    if (top >= 0) {
      const int r = rank(t);
      panelBlockProduct(U + basis_off_(i), r, 1, n, r, HY, hoff(t), ZP, b);
    }
    if (!part && !classes) addDense(t, b, n);
  });
  if (!part && !classes) gatherDensePairs();
  if (classes) {
    const int parts = static_cast<int>(classes->part_begin.size()) - 1;
    auto run = [&](std::int64_t k) { detail::applyHostNearFieldPart(*classes, static_cast<int>(k), D, XP.p, ZP.p); };
    if (parallel_rows)
      detail::hostParallelFor(0, parts, run);
    else
      for (int k = 0; k < parts; ++k) run(k);
  }
  // row-major -> z
  loop(p0, p1, [&](index_type i) {
    const double* r = ZP.row(i);
    for (int q = 0; q < nv; ++q) Zp[i + q * ldz] = r[q];
  });
}

template <class Device>
void H2Matrix<Device>::applySiblingBlocks(const const_multivector_type& Xc, const multivector_type& Z,
                                          int level) const {
  if constexpr (std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value) {
    if (!share_.whole())
      throw std::logic_error("frach2::H2Matrix::applySiblingBlocks: a part of a distributed matrix is not supported");
    if (!detail::hostHasAvx2Fma())
      throw std::logic_error("frach2::H2Matrix::applySiblingBlocks: needs a CPU with AVX2/FMA (the host apply)");
    const int nv = static_cast<int>(Xc.extent(1));
    if (Xc.extent(0) != static_cast<std::size_t>(numRows()) || Z.extent(0) != Xc.extent(0) ||
        Z.extent(1) != Xc.extent(1))
      throw std::invalid_argument("frach2::H2Matrix::applySiblingBlocks: expected N x nv input and output");
    if (level < 0) throw std::invalid_argument("frach2::H2Matrix::applySiblingBlocks: level must be >= 0");
    if (nv == 0) return;
    if (nv >= 2 * detail::kVecBlock && detail::hostThreads() > 1)
      detail::hostColumnThreads(nv, detail::hostThreads(), [&](int v0, int v1) {
        multiplyClusterOrderHost(Xc, Z, v0, v1, false, nullptr, level);
      });
    else
      multiplyClusterOrderHost(Xc, Z, 0, nv, true, nullptr, level);
  } else {
    (void)Xc, (void)Z, (void)level;
    throw std::logic_error("frach2::H2Matrix::applySiblingBlocks: host execution spaces only");
  }
}
#else
template <class Device>
std::int64_t H2Matrix<Device>::hostNearFieldClasses() const {
  return 0;
}
template <class Device>
void H2Matrix<Device>::applySiblingBlocks(const const_multivector_type&, const multivector_type&, int) const {
  throw std::logic_error("frach2::H2Matrix::applySiblingBlocks: this build has no AVX2/FMA host apply");
}
#endif

}  // namespace frach2

#endif
