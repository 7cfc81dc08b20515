// FracH2_H2ApplyHost.hpp -- the many-vector apply on host threads (H2Matrix's host path for
// >= 2 kVecBlock vectors; the phases are those of multiplyClusterOrder, FracH2_H2Apply.hpp).
//
// Why a path of its own: Debian's Kokkos has only the Serial backend, so the Kokkos kernels
// of the apply run on one core, and two Serial dispatches at once are not safe (Kokkos 3.4
// keeps one global team-scratch buffer for Serial).  The sampling of the approximate inverse
// is many products with blocks of 16-64 vectors (FracH2_H2Sampling.hpp), so here the vectors
// are split into column ranges of whole kVecBlock blocks, one per host thread
// (detail::hostThreads()), and each thread runs all the phases for its columns with plain
// loops and its own scratch: no synchronisation between phases, every stored block still
// read once per kVecBlock vectors per thread (compute-bound at these widths: each loaded
// element feeds 8 vectors).  Column ranges of x^, y^, the pair slots W and Z are disjoint.
// Tested against one-vector applies and the dense product (core_h2_apply).
#ifndef FRACH2_H2APPLY_HOST_HPP
#define FRACH2_H2APPLY_HOST_HPP

#include <cstddef>
#include <thread>
#include <utility>
#include <vector>

#include "FracH2_H2BlockKernels.hpp"
#include "FracH2_HostParallel.hpp"

namespace frach2 {
namespace detail {

#if defined(FRACH2_HOST_AVX2_DISPATCH)
/// out[a + v*ldo] += sum_j M(a, j) x[j + v*ldx], a < nr, v < nv, M(a, j) = B[a*rs + j*cs]
/// (rs = nc, cs = 1: a stored row-major block; rs = 1, cs = nr: its transpose read in
/// place).  kVecBlock vectors at a time by the AVX2/FMA kernel (x transposed into XT, which
/// holds nc * kVecBlock doubles), the rest one vector at a time.  Host only.
inline void hostBlockProduct(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc, const double* x,
                             std::ptrdiff_t ldx, int nv, double* out, std::ptrdiff_t ldo, double* XT) {
  int v0 = 0;
  for (; v0 + kVecBlock <= nv; v0 += kVecBlock) {
    const double* xv = x + v0 * ldx;
    for (int j = 0; j < nc; ++j)
      for (int q = 0; q < kVecBlock; ++q) XT[j * kVecBlock + q] = xv[j + q * ldx];
    blockTimesVectors8Avx2(B, rs, cs, nr, nc, XT, out + v0 * ldo, ldo);
  }
  for (; v0 < nv; ++v0) {
    const double* xv = x + v0 * ldx;
    double* o = out + v0 * ldo;
    for (int a = 0; a < nr; ++a) {
      double s = 0;
      const double* b = B + a * rs;
      for (int j = 0; j < nc; ++j) s += b[j * cs] * xv[j];
      o[a] += s;
    }
  }
}

/// Zero rows [r0, r0 + n) of columns [0, nv) of a column-major block (leading dimension ld).
inline void hostZeroRows(double* p, std::ptrdiff_t ld, std::int64_t n, int nv) {
  for (int v = 0; v < nv; ++v)
    for (std::int64_t a = 0; a < n; ++a) p[a + v * ld] = 0.0;
}

/// Run f(v0, v1) on column ranges [v0, v1) of whole kVecBlock blocks, one per host thread
/// (the calling thread takes the first).  Exceptions are rethrown after all have joined.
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
#endif

}  // namespace detail

#if defined(FRACH2_HOST_AVX2_DISPATCH)
template <class Device>
void H2Matrix<Device>::multiplyClusterOrderHostColumns(const const_multivector_type& Xc, const multivector_type& Z,
                                                       int v0, int v1) const {
  using detail::hostBlockProduct;
  using detail::hostZeroRows;
  using idx = std::ptrdiff_t;
  const int nv = v1 - v0;
  const ClusterTree& T = *tree_;
  const int L = T.leafLevel();
  const index_type lb = ClusterTree::levelBegin(L);
  const index_type nleaves = T.numLeaves();
  const idx ldh = static_cast<idx>(xhat_.stride(1)), ldx = static_cast<idx>(Xc.stride(1));
  const idx ldw = static_cast<idx>(w_.stride(1)), ldz = static_cast<idx>(Z.stride(1));
  double* xhat = xhat_.data() + v0 * ldh;
  double* yhat = yhat_.data() + v0 * ldh;
  double* W = w_.data() + v0 * ldw;
  const double* X = Xc.data() + v0 * ldx;
  double* Zp = Z.data() + v0 * ldz;
  const auto& rank = rank_;
  const auto& hoff = hat_off_;
  const auto& nbeg = node_begin_;
  const auto& nend = node_end_;
  const double* U = basis_.data();
  const bool pairs_once = symmetric_;
  std::vector<double> XT(static_cast<std::size_t>(detail::kVecBlock) *
                         static_cast<std::size_t>(std::max<index_type>(std::max<index_type>(max_rank_, max_leaf_), 1)));
  double* xt = XT.data();
  const int top = top_;
  // Gather of the single-read apply: out rows rows(t) = (first, count) of every row t of a
  // block-row CSR (nrows rows from row0) += the slot W(wslot(b)) of each entry (t, s), s < t,
  // written by row s (the host twin of detail::gatherPairSlots).
  auto gatherPairSlots = [&](index_type nrows, index_type row0, const auto& ptr, const auto& col,
                             const auto& wslot, double* out, idx ldo, const auto& rows) {
    for (index_type i = 0; i < nrows; ++i) {
      const index_type t = row0 + i;
      const auto fr = rows(t);
      double* o = out + fr.first;
      for (index_type bb = ptr(i); bb < ptr(i + 1); ++bb) {
        if (col(bb) >= t) continue;
        const double* w = W + wslot(bb);
        for (int v = 0; v < nv; ++v)
          for (index_type a = 0; a < fr.second; ++a) o[a + v * ldo] += w[a + v * ldw];
      }
    }
  };
  if (top >= 0) {
    // 1. leaf upsweep: x^_t = U_t^T x_t (U_t: n x r row-major, its transpose read in place)
    for (index_type i = 0; i < nleaves; ++i) {
      const index_type t = lb + i;
      const int r = rank(t);
      const index_type o = hoff(t), b = nbeg(t);
      const int n = static_cast<int>(nend(t) - b);
      hostZeroRows(xhat + o, ldh, r, nv);
      hostBlockProduct(U + basis_off_(i), 1, r, r, n, X + b, ldx, nv, xhat + o, ldh, xt);
    }
    // 2. transfer upsweep: x^_t = sum_c E_c^T x^_c (E_c: r_c x r row-major)
    for (int l = L - 1; l >= top; --l) {
      const double* E = transfer_[l + 1].data();
      const auto& eoff = transfer_off_[l + 1];
      const index_type b0 = ClusterTree::levelBegin(l), bc = ClusterTree::levelBegin(l + 1);
      for (index_type t = b0; t < b0 + ClusterTree::levelSize(l); ++t) {
        const int r = rank(t);
        const index_type o = hoff(t);
        hostZeroRows(xhat + o, ldh, r, nv);
        for (int c = 0; c < 2; ++c) {
          const index_type ch = 2 * t + 1 + c;
          hostBlockProduct(E + eoff(ch - bc), 1, r, r, rank(ch), xhat + hoff(ch), ldh, nv, xhat + o, ldh, xt);
        }
      }
    }
    // 3. coupling: y^_t = sum_s S_ts x^_s; a pair (t, s), s > t, stored once: S^T x^_t into its slot
    for (int l = top; l <= L; ++l) {
      const double* S = coupling_[l].data();
      const auto& ptr = cpl_ptr_[l];
      const auto& col = cpl_col_[l];
      const auto& off = cpl_off_[l];
      const auto& wslot = cpl_wslot_[l];
      const index_type b0 = ClusterTree::levelBegin(l);
      const index_type nlev = ClusterTree::levelSize(l);
      for (index_type i = 0; i < nlev; ++i) {
        const index_type t = b0 + i;
        const int r = rank(t);
        const index_type o = hoff(t);
        hostZeroRows(yhat + o, ldh, r, nv);
        for (index_type bb = ptr(i); bb < ptr(i + 1); ++bb) {
          const index_type s = col(bb);
          if (pairs_once && s < t) continue;
          const double* Sb = S + off(bb);
          const int rs = rank(s);
          hostBlockProduct(Sb, rs, 1, r, rs, xhat + hoff(s), ldh, nv, yhat + o, ldh, xt);
          if (pairs_once && s > t) {
            double* w = W + wslot(bb);
            hostZeroRows(w, ldw, rs, nv);
            hostBlockProduct(Sb, 1, rs, rs, r, xhat + o, ldh, nv, w, ldw, xt);
          }
        }
      }
      if (pairs_once)
        gatherPairSlots(nlev, b0, ptr, col, wslot, yhat, ldh,
                        [&](index_type t) { return std::make_pair(hoff(t), static_cast<index_type>(rank(t))); });
    }
    // 4. downsweep: y^_c += E_c y^_parent
    for (int l = top + 1; l <= L; ++l) {
      const double* E = transfer_[l].data();
      const auto& eoff = transfer_off_[l];
      const index_type b0 = ClusterTree::levelBegin(l);
      for (index_type k = 0; k < ClusterTree::levelSize(l); ++k) {
        const index_type c = b0 + k, p = (c - 1) / 2;
        const int rc = rank(c), rp = rank(p);
        hostBlockProduct(E + eoff(k), rp, 1, rc, rp, yhat + hoff(p), ldh, nv, yhat + hoff(c), ldh, xt);
      }
    }
  }
  // 5. leaves: z_t = U_t y^_t + sum_s D_ts x_s (pairs as in 3.)
  const double* D = dense_.data();
  for (index_type i = 0; i < nleaves; ++i) {
    const index_type t = lb + i;
    const index_type b = nbeg(t);
    const int n = static_cast<int>(nend(t) - b);
    hostZeroRows(Zp + b, ldz, n, nv);
    if (top >= 0) {
      const int r = rank(t);
      hostBlockProduct(U + basis_off_(i), r, 1, n, r, yhat + hoff(t), ldh, nv, Zp + b, ldz, xt);
    }
    for (index_type bb = dense_ptr_(i); bb < dense_ptr_(i + 1); ++bb) {
      const index_type s = dense_col_(bb);
      if (pairs_once && s < t) continue;
      const double* Db = D + dense_off_(bb);
      const int ns = static_cast<int>(nend(s) - nbeg(s));
      hostBlockProduct(Db, ns, 1, n, ns, X + nbeg(s), ldx, nv, Zp + b, ldz, xt);
      if (pairs_once && s > t) {
        double* w = W + dense_wslot_(bb);
        hostZeroRows(w, ldw, ns, nv);
        hostBlockProduct(Db, 1, ns, ns, n, X + b, ldx, nv, w, ldw, xt);
      }
    }
  }
  if (pairs_once)
    gatherPairSlots(nleaves, lb, dense_ptr_, dense_col_, dense_wslot_, Zp, ldz,
                    [&](index_type t) { return std::make_pair(nbeg(t), nend(t) - nbeg(t)); });
}
#endif

}  // namespace frach2

#endif
