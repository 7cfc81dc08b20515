// FracH2_H2Sampling.hpp -- an H^2 matrix from products: M known only through Y = M Omega.
//
//   H2Matrix<Device> sampleH2InBases(const H2Matrix<Device>& bases, const Product& M,
//                                    const SamplingParams&, SamplingStats* = nullptr);
//
// `bases` gives the structure (ClusterTree, BlockTree) and a set of ORTHONORMAL NESTED
// bases Q_t (leaf bases and transfers, as compress() returns them); its couplings and
// dense blocks are not read.  The result has the same bases and holds, for every coupling
// block (t, s) of level l, the Galerkin projection S_ts = Q_t^T M(t, s) Q_s, and every dense
// near-field block D_ts = M(t, s) exactly.  Where M's far field lies in the span of the
// bases (M = the H^2 matrix `bases` itself, or any H^2 matrix in those bases) the result is
// M to rounding; otherwise it is the best approximation of M in those bases (the error
// is measured a posteriori by random probes, SamplingStats::estimated_error).  The ranks
// are the bases' ranks; compress() the result to a tolerance for variable ranks.
//
// Why fixed bases: the far field of every operator in FracH2's chain (the kernel matrix,
// polynomials in it, its inverse -- a Riesz-potential-like kernel) is a smooth function of
// well-separated coordinates, so one set of nested bases (the operator's own, compressed to
// a tight tolerance) serves all of them, and the bases need not be discovered by random
// sampling (paper ref. [54] finds them level by level with ~1,000 random samples per level).
// With known bases each coupling block needs rank(s) product columns instead of
// rank + oversampling random ones, and no SVDs.
//
// ALGORITHM (top-down peeling, as Lin, Lu & Ying 2011 and H2Opus' hara, but in known bases)
//   For each level l with coupling blocks, top to bottom:
//     Cand(t) = column clusters s of level l with (t, s) a coupling block of level l or a
//               block refined below l ("near" at level l).  Columns that share a row t are
//               given different colours (greedy colouring of the conflict graph).
//     For each colour c: Omega = Q_s on the rows of every sampled s of colour c, 0 elsewhere
//               (width max rank of the level); Y = M Omega - X_l Omega, X_l = the result so
//               far (coupling levels < l).  What remains of row t is M(t, s) Q_s for the one
//               s of colour c in Cand(t) plus the error of the coarser levels, so
//               S_ts = Q_t^T Y_t.
//   Leaf level, dense blocks: the same with Cand(t) = the dense blocks of row t and Omega =
//   the identity on the rows of s (width the largest leaf).
//   Symmetric M (SamplingParams::symmetric): (t, s) and (s, t) are both sampled; the stored
//   block is their average (S_ts + S_st^T) / 2, so the result is exactly symmetric.
//   Products: sum over levels of colours x max rank, plus dense colours x max leaf size,
//   batched into calls of at most SamplingParams::block_size columns (SamplingStats counts).
//
// EXECUTION: the products run in Device's execution space (M and the apply of X_l); the
// small per-cluster projections run on the host through Eigen (hostParallelFor over host
// cores), like the compression's linear algebra.  Device data are mirrored.
#ifndef FRACH2_H2SAMPLING_HPP
#define FRACH2_H2SAMPLING_HPP

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_HostParallel.hpp"

namespace frach2 {

struct SamplingParams {
  int block_size = 64;      ///< "Sample block size": most columns per product call (>= 1)
  bool symmetric = true;    ///< M is symmetric: store pairs once, averaged
  int check_vectors = 8;    ///< random probes for SamplingStats::estimated_error (0: none)
  unsigned seed = 2718;     ///< seed of the probes
};

struct SamplingStats {
  std::int64_t product_columns = 0;  ///< columns multiplied by M (probes included)
  std::int64_t product_calls = 0;
  std::vector<int> colors_per_level;   ///< colours of the coupling pass per level (0: none)
  std::vector<int> columns_per_level;  ///< product columns per level
  int dense_colors = 0;
  std::int64_t dense_columns = 0;
  double estimated_error = -1;  ///< ||M W - X W||_F / ||M W||_F, W random (check_vectors columns)
  double t_products = 0;        ///< seconds in M (fenced)
  double t_other = 0;           ///< seconds outside M (projections, X_l applies, colouring)
};

namespace detail {

inline void checkSamplingParams(const SamplingParams& p) {
  if (p.block_size < 1)
    throw std::invalid_argument("Sample block size = " + std::to_string(p.block_size) +
                                " must be >= 1 (columns per product with the sampled operator)");
  if (p.check_vectors < 0)
    throw std::invalid_argument("sampling check vectors = " + std::to_string(p.check_vectors) + " must be >= 0");
}

/// Per level, the "near" pairs (t, s) of that level: blocks refined below it (not
/// admissible at any level <= l).  CSR over the rows of the level, global node ids.
struct NearPairs {
  std::vector<std::vector<std::int64_t>> ptr, col;
};

inline bool csrContains(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                        std::int64_t row, std::int64_t c) {
  return std::binary_search(col.begin() + ptr[row], col.begin() + ptr[row + 1], c);
}

inline NearPairs nearPairs(const ClusterTree& T, const BlockTree& B) {
  const int nl = T.numLevels();
  NearPairs np;
  np.ptr.resize(nl);
  np.col.resize(nl);
  np.ptr[0] = {0, 1};
  np.col[0] = {0};
  for (int l = 1; l < nl; ++l) {
    const std::int64_t b0 = ClusterTree::levelBegin(l), pb0 = ClusterTree::levelBegin(l - 1);
    std::vector<std::vector<std::int64_t>> rows(ClusterTree::levelSize(l));
    const auto& pp = np.ptr[l - 1];
    const auto& pc = np.col[l - 1];
    for (std::int64_t i = 0; i < ClusterTree::levelSize(l - 1); ++i) {
      const std::int64_t p = pb0 + i;
      for (std::int64_t k = pp[i]; k < pp[i + 1]; ++k) {
        const std::int64_t q = pc[k];
        for (int a = 0; a < 2; ++a)
          for (int b = 0; b < 2; ++b) {
            const std::int64_t t = 2 * p + 1 + a, s = 2 * q + 1 + b;
            if (T.size(t) == 0 || T.size(s) == 0) continue;
            if (csrContains(B.couplingRowPtr(l), B.couplingCol(l), t - b0, s)) continue;
            rows[t - b0].push_back(s);
          }
      }
    }
    auto& ptr = np.ptr[l];
    auto& col = np.col[l];
    ptr.assign(rows.size() + 1, 0);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      std::sort(rows[i].begin(), rows[i].end());
      ptr[i + 1] = ptr[i] + static_cast<std::int64_t>(rows[i].size());
      col.insert(col.end(), rows[i].begin(), rows[i].end());
    }
  }
  return np;
}

/// Greedy colouring of the column clusters `sampled` (level-local indices, true = gets a
/// colour) such that no two sampled columns of one colour lie in Cand(t) of one row t.
/// cand: CSR over the rows of the level, level-local column indices.  Returns the colour
/// of every column (-1: not sampled) and the number of colours.
inline int colorColumns(std::int64_t n, const std::vector<std::vector<std::int64_t>>& cand,
                        const std::vector<char>& sampled, std::vector<int>& color) {
  // rows containing each column
  std::vector<std::vector<std::int64_t>> rowsOf(n);
  for (std::int64_t t = 0; t < n; ++t)
    for (std::int64_t s : cand[t]) rowsOf[s].push_back(t);
  color.assign(n, -1);
  int ncolors = 0;
  std::vector<int> mark;  // mark[c] == s+1: colour c is taken by a neighbour of s
  for (std::int64_t s = 0; s < n; ++s) {
    if (!sampled[s]) continue;
    for (std::int64_t t : rowsOf[s])
      for (std::int64_t s2 : cand[t]) {
        const int c = color[s2];
        if (c >= 0) {
          if (static_cast<int>(mark.size()) <= c) mark.resize(c + 1, -1);
          mark[c] = static_cast<int>(s);
        }
      }
    int c = 0;
    while (c < static_cast<int>(mark.size()) && mark[c] == static_cast<int>(s)) ++c;
    color[s] = c;
    ncolors = std::max(ncolors, c + 1);
  }
  return ncolors;
}

inline double samplingClock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace detail

/// An H^2 matrix from products with M in the orthonormal nested bases of `bases` (see the
/// top of this file).  M(X, Y) computes Y = M X for N x nv Views in CLUSTER order (of
/// bases.clusterTree()), nv <= params.block_size; it is called with X and Y in Device's
/// memory space.  Throws std::invalid_argument if the bases are not orthonormal.
template <class Device, class Product>
H2Matrix<Device> sampleH2InBases(const H2Matrix<Device>& bases, const Product& M, const SamplingParams& params,
                                 SamplingStats* stats = nullptr) {
  using namespace detail;
  using i64 = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  using ColMat = Eigen::MatrixXd;
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using CMapR = Eigen::Map<const RowMat>;
  checkSamplingParams(params);
  if (bases.numRows() == 0) throw std::invalid_argument("sampleH2InBases: the bases' matrix is empty");
  const double t_start = samplingClock();
  double t_prod = 0;
  SamplingStats st;
  const ClusterTree& T = bases.clusterTree();
  const BlockTree& B = bases.blockTree();
  const i64 N = T.numPoints();
  const int L = T.leafLevel();
  const int nl = T.numLevels();
  const std::vector<int>& rank = bases.rankHost();
  const bool sym = params.symmetric;

  // Host copies of the bases.
  auto U = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.basis());
  auto Uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.basisOffset());
  std::vector<decltype(Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.transfer(0)))> E(nl);
  std::vector<decltype(Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.transferOffset(0)))> Eoff(nl);
  for (int l = 1; l < nl; ++l) {
    E[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.transfer(l));
    Eoff[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bases.transferOffset(l));
  }
  const i64 lb = ClusterTree::levelBegin(L);
  auto leafBasis = [&](i64 t) { return CMapR(U.data() + Uoff(t - lb), T.size(t), rank[t]); };
  auto transferOf = [&](i64 c) {
    const int l = ClusterTree::levelOf(c);
    return CMapR(E[l].data() + Eoff[l](c - ClusterTree::levelBegin(l)), rank[c], rank[ClusterTree::parent(c)]);
  };
  // Orthonormality (the projection S = Q_t^T Y_t needs it): leaves Q^T Q = I, inner
  // nodes sum_c E_c^T E_c = I.
  {
    double worst = 0;
    for (i64 t = lb; t < T.numNodes(); ++t)
      if (rank[t] > 0) {
        const RowMat G = leafBasis(t).transpose() * leafBasis(t);
        worst = std::max(worst, (G - RowMat::Identity(rank[t], rank[t])).cwiseAbs().maxCoeff());
      }
    for (i64 p = 0; p < lb; ++p)
      if (rank[p] > 0) {
        RowMat G = RowMat::Zero(rank[p], rank[p]);
        for (int c = 0; c < 2; ++c) {
          const i64 ch = 2 * p + 1 + c;
          if (rank[ch] > 0) G += transferOf(ch).transpose() * transferOf(ch);
        }
        worst = std::max(worst, (G - RowMat::Identity(rank[p], rank[p])).cwiseAbs().maxCoeff());
      }
    if (worst > 1e-8) {
      std::ostringstream msg;
      msg << "sampleH2InBases: the given bases are not orthonormal (|Q^T Q - I| = " << worst
          << "); pass compress(A, eps) or another matrix with orthonormal nested bases";
      throw std::invalid_argument(msg.str());
    }
  }

  H2Matrix<Device> X(bases.clusterTreePtr(), bases.blockTreePtr(), rank, sym, 0, true);
  Kokkos::deep_copy(X.basis(), bases.basis());
  for (int l = 1; l < nl; ++l) Kokkos::deep_copy(X.transfer(l), bases.transfer(l));

  const NearPairs near = nearPairs(T, B);
  MV omega_d, y_d, xo_d;  // device work arrays (N x block_size)
  auto ensure = [&](int nv) {
    if (static_cast<int>(omega_d.extent(1)) < nv) {
      omega_d = MV(Kokkos::view_alloc("frach2::sample::omega", Kokkos::WithoutInitializing), N, nv);
      y_d = MV(Kokkos::view_alloc("frach2::sample::y", Kokkos::WithoutInitializing), N, nv);
      xo_d = MV(Kokkos::view_alloc("frach2::sample::xo", Kokkos::WithoutInitializing), N, nv);
    }
  };
  // Y = M Omega - X Omega for the host matrix Om (N x nv, column-major), result in Yh.
  auto residualProduct = [&](const ColMat& Om, ColMat& Yh) {
    const int nv = static_cast<int>(Om.cols());
    ensure(nv);
    auto om = Kokkos::subview(omega_d, Kokkos::ALL(), std::make_pair(0, nv));
    auto y = Kokkos::subview(y_d, Kokkos::ALL(), std::make_pair(0, nv));
    auto xo = Kokkos::subview(xo_d, Kokkos::ALL(), std::make_pair(0, nv));
    Kokkos::View<const double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>
        omh(Om.data(), N, nv);
    Kokkos::deep_copy(om, omh);
    Kokkos::fence();
    const double t0 = samplingClock();
    M(typename H2Matrix<Device>::const_multivector_type(om), y);
    Kokkos::fence();
    t_prod += samplingClock() - t0;
    st.product_columns += nv;
    st.product_calls += 1;
    X.applyClusterOrder(om, xo);
    Kokkos::parallel_for(
        "frach2::sample::subtract", Kokkos::RangePolicy<typename Device::execution_space>(0, N),
        KOKKOS_LAMBDA(const i64 i) {
          for (int v = 0; v < nv; ++v) y(i, v) -= xo(i, v);
        });
    Yh.resize(N, nv);
    Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> yh(
        Yh.data(), N, nv);
    Kokkos::deep_copy(yh, y);
  };

  st.colors_per_level.assign(nl, 0);
  st.columns_per_level.assign(nl, 0);
  const int top = X.topCouplingLevel();
  for (int l = std::max(top, 0); l <= L && top >= 0; ++l) {
    if (B.numCoupling(l) == 0) continue;
    const i64 b0 = ClusterTree::levelBegin(l), nlev = ClusterTree::levelSize(l);
    const auto& cptr = B.couplingRowPtr(l);
    const auto& ccol = B.couplingCol(l);
    int rmax = 0;
    for (i64 t = b0; t < b0 + nlev; ++t) rmax = std::max(rmax, rank[t]);
    if (rmax == 0) continue;
    // Expanded orthonormal bases of the level: rows of t, columns 0..rank(t).
    ColMat Ql = ColMat::Zero(N, rmax);
    {
      ColMat cur(N, 0);
      // leaf level
      int rl = 0;
      for (i64 t = lb; t < T.numNodes(); ++t) rl = std::max(rl, rank[t]);
      cur = ColMat::Zero(N, rl);
      for (i64 t = lb; t < T.numNodes(); ++t)
        if (rank[t] > 0) cur.block(T.begin(t), 0, T.size(t), rank[t]) = leafBasis(t);
      for (int lev = L; lev > l; --lev) {
        int rp = 0;
        for (i64 p = ClusterTree::levelBegin(lev - 1); p < ClusterTree::levelEnd(lev - 1); ++p)
          rp = std::max(rp, rank[p]);
        ColMat next = ColMat::Zero(N, rp);
        hostParallelFor(ClusterTree::levelBegin(lev), ClusterTree::levelEnd(lev), [&](i64 c) {
          const i64 p = ClusterTree::parent(c);
          if (rank[c] == 0 || rank[p] == 0 || T.size(c) == 0) return;
          next.block(T.begin(c), 0, T.size(c), rank[p]).noalias() =
              cur.block(T.begin(c), 0, T.size(c), rank[c]) * transferOf(c);
        });
        cur.swap(next);
      }
      Ql.leftCols(std::min<i64>(rmax, cur.cols())) = cur.leftCols(std::min<i64>(rmax, cur.cols()));
    }
    // Candidates and colouring (level-local indices).
    std::vector<std::vector<i64>> cand(nlev);
    std::vector<char> sampled(nlev, 0);
    for (i64 i = 0; i < nlev; ++i) {
      for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
        cand[i].push_back(ccol[k] - b0);
        sampled[ccol[k] - b0] = 1;
      }
      for (i64 k = near.ptr[l][i]; k < near.ptr[l][i + 1]; ++k) cand[i].push_back(near.col[l][k] - b0);
    }
    std::vector<int> color;
    const int ncol = colorColumns(nlev, cand, sampled, color);
    st.colors_per_level[l] = ncol;
    // Host couplings of the level (stored layout), accumulated.
    auto Sd = X.coupling(l);
    // A separate buffer, never a mirror aliasing X's storage: X (levels < l) is applied
    // for the residual of every colour group, and must not see this level half filled.
    Kokkos::View<double*, Kokkos::HostSpace> Sh("frach2::sample::S", Sd.extent(0));
    const auto& off = X.couplingOffsetHost(l);
    // Colours in groups of at most block_size columns.
    const int per_call = std::max(1, params.block_size / rmax);
    for (int c0 = 0; c0 < ncol; c0 += per_call) {
      const int c1 = std::min(ncol, c0 + per_call);
      ColMat Om = ColMat::Zero(N, static_cast<i64>(c1 - c0) * rmax);
      for (i64 s = 0; s < nlev; ++s)
        if (color[s] >= c0 && color[s] < c1 && rank[b0 + s] > 0)
          Om.block(T.begin(b0 + s), static_cast<i64>(color[s] - c0) * rmax, T.size(b0 + s), rank[b0 + s]) =
              Ql.block(T.begin(b0 + s), 0, T.size(b0 + s), rank[b0 + s]);
      ColMat Yh;
      residualProduct(Om, Yh);
      st.columns_per_level[l] += static_cast<int>(Om.cols());
      hostParallelFor(0, nlev, [&](i64 i) {
        const i64 t = b0 + i;
        const int rt = rank[t];
        if (rt == 0) return;
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
          const i64 s = ccol[k];
          const int cs = color[s - b0];
          if (cs < c0 || cs >= c1) continue;
          const int rs = rank[s];
          const RowMat Sts = Ql.block(T.begin(t), 0, T.size(t), rt).transpose() *
                             Yh.block(T.begin(t), static_cast<i64>(cs - c0) * rmax, T.size(t), rs);
          if (!sym) {
            Eigen::Map<RowMat>(Sh.data() + off[k], rt, rs) = Sts;
          } else if (s > t) {  // stored block (t, s): rt x rs
            Eigen::Map<RowMat>(Sh.data() + off[k], rt, rs) += 0.5 * Sts;
          }  // mirror (t, s), s < t: the storage of (s, t), which row s writes: added below
        }
      });
      if (sym) {  // mirrors serially per stored block (rows s and t would race above)
        for (i64 i = 0; i < nlev; ++i) {
          const i64 t = b0 + i;
          const int rt = rank[t];
          for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
            const i64 s = ccol[k];
            const int cs = color[s - b0];
            if (s >= t || cs < c0 || cs >= c1 || rt == 0) continue;
            const int rs = rank[s];
            const RowMat Sts = Ql.block(T.begin(t), 0, T.size(t), rt).transpose() *
                               Yh.block(T.begin(t), static_cast<i64>(cs - c0) * rmax, T.size(t), rs);
            Eigen::Map<RowMat>(Sh.data() + off[k], rs, rt) += 0.5 * Sts.transpose();
          }
        }
      }
    }
    Kokkos::deep_copy(Sd, Sh);
    Kokkos::fence();
  }

  // Dense near field.
  {
    const auto& dptr = B.denseRowPtr();
    const auto& dcol = B.denseCol();
    const i64 nleaves = T.numLeaves();
    std::vector<std::vector<i64>> cand(nleaves);
    std::vector<char> sampled(nleaves, 0);
    for (i64 i = 0; i < nleaves; ++i)
      for (i64 k = dptr[i]; k < dptr[i + 1]; ++k) {
        cand[i].push_back(dcol[k] - lb);
        sampled[dcol[k] - lb] = 1;
      }
    std::vector<int> color;
    const int ncol = colorColumns(nleaves, cand, sampled, color);
    st.dense_colors = ncol;
    i64 wmax = 0;
    for (i64 t = lb; t < T.numNodes(); ++t) wmax = std::max(wmax, T.size(t));
    auto Dd = X.dense();
    Kokkos::View<double*, Kokkos::HostSpace> Dh("frach2::sample::D", Dd.extent(0));  // not aliasing X (as S)
    const auto& off = X.denseOffsetHost();
    const int per_call = std::max<int>(1, static_cast<int>(params.block_size / std::max<i64>(1, wmax)));
    for (int c0 = 0; c0 < ncol && wmax > 0; c0 += per_call) {
      const int c1 = std::min(ncol, c0 + per_call);
      ColMat Om = ColMat::Zero(N, static_cast<i64>(c1 - c0) * wmax);
      for (i64 s = 0; s < nleaves; ++s)
        if (color[s] >= c0 && color[s] < c1)
          for (i64 j = 0; j < T.size(lb + s); ++j) Om(T.begin(lb + s) + j, static_cast<i64>(color[s] - c0) * wmax + j) = 1.0;
      ColMat Yh;
      residualProduct(Om, Yh);
      st.dense_columns += Om.cols();
      for (i64 i = 0; i < nleaves; ++i) {
        const i64 t = lb + i;
        const i64 nt = T.size(t);
        for (i64 k = dptr[i]; k < dptr[i + 1]; ++k) {
          const i64 s = dcol[k];
          const int cs = color[s - lb];
          if (cs < c0 || cs >= c1) continue;
          const i64 ns = T.size(s);
          const RowMat Dts = Yh.block(T.begin(t), static_cast<i64>(cs - c0) * wmax, nt, ns);
          if (!sym) {
            Eigen::Map<RowMat>(Dh.data() + off[k], nt, ns) = Dts;
          } else if (s == t) {
            Eigen::Map<RowMat>(Dh.data() + off[k], nt, ns) = 0.5 * (Dts + Dts.transpose());
          } else if (s > t) {
            Eigen::Map<RowMat>(Dh.data() + off[k], nt, ns) += 0.5 * Dts;
          } else {
            Eigen::Map<RowMat>(Dh.data() + off[k], ns, nt) += 0.5 * Dts.transpose();
          }
        }
      }
    }
    Kokkos::deep_copy(Dd, Dh);
    Kokkos::fence();
  }

  // A-posteriori error by random probes.
  if (params.check_vectors > 0) {
    std::mt19937_64 gen(params.seed);
    std::normal_distribution<double> nd;
    ColMat W(N, params.check_vectors);
    for (i64 j = 0; j < W.cols(); ++j)
      for (i64 i = 0; i < N; ++i) W(i, j) = nd(gen);
    const int nv = params.check_vectors;
    ensure(nv);
    auto om = Kokkos::subview(omega_d, Kokkos::ALL(), std::make_pair(0, nv));
    auto y = Kokkos::subview(y_d, Kokkos::ALL(), std::make_pair(0, nv));
    auto xo = Kokkos::subview(xo_d, Kokkos::ALL(), std::make_pair(0, nv));
    Kokkos::View<const double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>
        wh(W.data(), N, nv);
    Kokkos::deep_copy(om, wh);
    Kokkos::fence();
    const double t0 = samplingClock();
    M(typename H2Matrix<Device>::const_multivector_type(om), y);
    Kokkos::fence();
    t_prod += samplingClock() - t0;
    st.product_columns += nv;
    st.product_calls += 1;
    X.applyClusterOrder(om, xo);
    double num = 0, den = 0;
    Kokkos::parallel_reduce(
        "frach2::sample::check", Kokkos::RangePolicy<typename Device::execution_space>(0, N),
        KOKKOS_LAMBDA(const i64 i, double& a, double& b) {
          for (int v = 0; v < nv; ++v) {
            const double d = y(i, v) - xo(i, v);
            a += d * d;
            b += y(i, v) * y(i, v);
          }
        },
        num, den);
    st.estimated_error = den > 0 ? std::sqrt(num / den) : (num > 0 ? 1.0 : 0.0);
  }
  st.t_products = t_prod;
  st.t_other = samplingClock() - t_start - t_prod;
  if (stats) *stats = st;
  return X;
}

}  // namespace frach2

#endif
