// FracH2_H2SamplingInBases.hpp -- an H^2 matrix from products in given bases: M known only
// through Y = M Omega, its far field projected onto known orthonormal nested bases.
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
// The peeling and its colourings: FracH2_SamplingPeeling.hpp.
#ifndef FRACH2_H2_SAMPLING_IN_BASES_HPP
#define FRACH2_H2_SAMPLING_IN_BASES_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_SamplingParams.hpp"
#include "FracH2_SamplingPeeling.hpp"

namespace frach2 {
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
  ProductSampler<Device, Product> sampler(M, N, st);
  auto residualProduct = [&](const ColMat& Om, ColMat& Yh) { sampler.residual(&X, Om, Yh); };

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
    std::vector<char> sampled;
    std::vector<int> color;
    const int ncol = colorCouplingLevel(B, near, l, sampled, color);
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

  sampleDenseBlocks(X, sampler, params, st);
  st.estimated_error = sampler.probeError(X, params.check_vectors, params.seed);
  t_prod = sampler.t_products;
  st.t_products = t_prod;
  st.t_other = samplingClock() - t_start - t_prod;
  if (stats) *stats = st;
  return X;
}

}  // namespace frach2

#endif
