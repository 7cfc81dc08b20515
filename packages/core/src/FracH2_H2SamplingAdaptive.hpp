// FracH2_H2SamplingAdaptive.hpp -- an H^2 matrix from products with bases found from the
// samples (sampleH2, what the hyperpower inverse samples its iterates with).
//
//   H2Matrix<Device> sampleH2(tree, blocks, const Product& M, const SamplingParams&,
//                             SamplingStats* = nullptr);
//
// ADAPTIVE BASES (sampleH2): the same top-down peeling and colouring, with Gaussian
// samples instead of known bases.  At level l, for every colour, Omega = G_s (|s| x k
// Gaussian) on the sampled clusters s of that colour; after subtracting the coarser levels
// (through the explicit bases of level l-1), row t holds the sketch Y_ts = M(t, s) G_s of
// each of its coupling blocks.
//   basis:    U_t = leading left singular vectors of [U_parent|_t Z_parent, Y_ts1/sqrt(k), ...]
//             (Z: the singular values kept one level up, i.e. the parent's far-field weights),
//             kept above tau = eps ||M||_F / sqrt(2 kappa N_b) (||M||_F from 8 probes, N_b the
//             nodes with a basis: compress()'s rule); transfer E_t = U_t^T U_parent|_t.
//             Nested by construction: the parent's (weighted) basis on t is part of what
//             U_t must capture.
//   batches:  another k columns per cluster while some block's sketch has numerical rank
//             > k - oversampling at tau (at most max_batches).
//   coupling: generalised Nystrom, M(t, s) ~ Q (G_t^T Q)^+ Y_st^T with Q = orth(Y_ts),
//             Y_st = M(s, t) G_t = M(t, s)^T G_t (symmetric M), so S_ts = U_t^T M(t, s) U_s
//             needs k >= rank of the block + oversampling, not >= rank(s).
// Then the dense near field (sampleDenseBlocks).  Tested: A rebuilt from its products to 2 eps with
// the ranks of compress(A, eps), A*A, and the dense inverse of a small operator to ~eps.
//
// The peeling and its colourings: FracH2_SamplingPeeling.hpp.
#ifndef FRACH2_H2_SAMPLING_ADAPTIVE_HPP
#define FRACH2_H2_SAMPLING_ADAPTIVE_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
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
namespace detail {
/// Singular values of a (tall) sketch: Householder QR, then the divide-and-conquer SVD of
/// the small R (a noticeable share of an inversion's time: benchmarks/inverse.md).
inline Eigen::VectorXd singularValuesOf(const Eigen::MatrixXd& Y) {
  if (Y.rows() == 0 || Y.cols() == 0) return Eigen::VectorXd();
  if (Y.rows() > Y.cols()) {
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(Y);
    const Eigen::MatrixXd R = qr.matrixQR().topRows(Y.cols()).template triangularView<Eigen::Upper>();
    return Eigen::BDCSVD<Eigen::MatrixXd>(R).singularValues();
  }
  return Eigen::BDCSVD<Eigen::MatrixXd>(Y).singularValues();
}

}  // namespace detail
/// An H^2 matrix from products with a SYMMETRIC M on the given trees, bases found from the
/// samples (adaptive; see "ADAPTIVE BASES" at the top).  M(X, Y): Y = M X, N x nv Views in
/// CLUSTER order, nv <= params.block_size.
template <class Device, class Product>
H2Matrix<Device> sampleH2(std::shared_ptr<const ClusterTree> tree, std::shared_ptr<const BlockTree> blocks,
                          const Product& M, const SamplingParams& params, SamplingStats* stats = nullptr) {
  using namespace detail;
  using i64 = std::int64_t;
  using ColMat = Eigen::MatrixXd;
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  checkSamplingParams(params);
  if (!tree || !blocks) throw std::invalid_argument("sampleH2: null tree");
  if (!params.symmetric)
    throw std::invalid_argument("sampleH2: only a symmetric M is supported (a non-symmetric one needs products "
                                "with M^T as well); use sampleH2InBases with given bases");
  if (!(params.eps > 0 && params.eps < 1))
    throw std::invalid_argument("sampleH2: tolerance eps = " + std::to_string(params.eps) + " must be in (0, 1)");
  if (params.samples_per_batch < 1 || params.max_batches < 1 || params.oversampling < 1 ||
      params.oversampling >= params.samples_per_batch * params.max_batches)
    throw std::invalid_argument("sampleH2: samples per batch (" + std::to_string(params.samples_per_batch) +
                                ") and batches (" + std::to_string(params.max_batches) +
                                ") must be >= 1 and their product larger than the oversampling (" +
                                std::to_string(params.oversampling) + ")");
  const double t_start = samplingClock();
  SamplingStats st;
  const ClusterTree& T = *tree;
  const BlockTree& B = *blocks;
  const i64 N = T.numPoints();
  const int L = T.leafLevel();
  const int nl = T.numLevels();
  const i64 lb = ClusterTree::levelBegin(L);
  ProductSampler<Device, Product> sampler(M, N, st);
  std::mt19937_64 gen(params.seed);
  std::normal_distribution<double> nd;

  // ||M||_F from 8 Gaussian probes (E ||M w||^2 = ||M||_F^2).
  {
    ColMat W(N, 8), MW;
    for (i64 j = 0; j < 8; ++j)
      for (i64 i = 0; i < N; ++i) W(i, j) = nd(gen);
    sampler.residual(nullptr, W, MW);
    st.norm_estimate = MW.norm() / std::sqrt(8.0);
  }
  int top = -1;
  for (int l = 0; l < nl; ++l)
    if (B.numCoupling(l) > 0) {
      top = l;
      break;
    }
  std::vector<int> rank(T.numNodes(), 0);
  st.colors_per_level.assign(nl, 0);
  st.columns_per_level.assign(nl, 0);
  st.batches_per_level.assign(nl, 0);
  st.max_rank_per_level.assign(nl, 0);
  // Host results: per level, the couplings of every CSR entry (r_t x r_s, mirrors too) and
  // the transfers of its nodes (r_t x r_parent); the leaf bases.
  std::vector<std::vector<RowMat>> S(nl), E(nl);
  std::vector<RowMat> leafU(T.numLeaves());
  if (top >= 0) {
    i64 nb = 0;
    for (int l = top; l <= L; ++l) nb += ClusterTree::levelSize(l);
    const double tau = params.eps * st.norm_estimate / std::sqrt(2.0 * params.kappa * static_cast<double>(nb));
    const NearPairs near = nearPairs(T, B);
    ColMat Uprev;                      // explicit bases of level l-1 (rows of t, columns 0..rank(t))
    std::vector<Eigen::VectorXd> Zprev;  // their far-field weights (singular values)
    for (int l = top; l <= L; ++l) {
      const i64 b0 = ClusterTree::levelBegin(l), nlev = ClusterTree::levelSize(l);
      const i64 pb0 = l > 0 ? ClusterTree::levelBegin(l - 1) : 0;
      const auto& cptr = B.couplingRowPtr(l);
      const auto& ccol = B.couplingCol(l);
      std::vector<char> sampled;
      std::vector<int> color;
      const int ncol = colorCouplingLevel(B, near, l, sampled, color);
      st.colors_per_level[l] = ncol;
      // mirror entry of every CSR entry (t, s) -> (s, t)
      std::vector<i64> mirror(ccol.size(), -1);
      for (i64 i = 0; i < nlev; ++i)
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
          const i64 j = ccol[k] - b0;
          const auto it = std::lower_bound(ccol.begin() + cptr[j], ccol.begin() + cptr[j + 1], b0 + i);
          if (it == ccol.begin() + cptr[j + 1] || *it != b0 + i)
            throw std::logic_error("sampleH2: the block tree is not symmetric");
          mirror[k] = it - ccol.begin();
        }
      // Coarse part X_{<l} Om: the couplings of levels < l through the explicit bases of
      // level l-1 and the transfers above it.
      auto subtractCoarse = [&](const ColMat& Om, ColMat& Y) {
        if (l == top) return;
        const int nvv = static_cast<int>(Om.cols());
        std::vector<std::vector<ColMat>> xh(nl), yh(nl);
        for (int lev = top; lev < l; ++lev) {
          xh[lev].resize(ClusterTree::levelSize(lev));
          yh[lev].resize(ClusterTree::levelSize(lev));
        }
        hostParallelFor(0, ClusterTree::levelSize(l - 1), [&](i64 i) {
          const i64 t = pb0 + i;
          xh[l - 1][i] = Uprev.block(T.begin(t), 0, T.size(t), rank[t]).transpose() * Om.middleRows(T.begin(t), T.size(t));
        });
        for (int lev = l - 2; lev >= top; --lev) {
          const i64 c0 = ClusterTree::levelBegin(lev + 1), p0 = ClusterTree::levelBegin(lev);
          for (i64 i = 0; i < ClusterTree::levelSize(lev); ++i) {
            const i64 p = p0 + i;
            ColMat acc = ColMat::Zero(rank[p], nvv);
            for (int c = 0; c < 2; ++c) {
              const i64 ch = 2 * p + 1 + c;
              if (rank[ch] > 0 && rank[p] > 0) acc.noalias() += E[lev + 1][ch - c0].transpose() * xh[lev + 1][ch - c0];
            }
            xh[lev][i] = acc;
          }
        }
        for (int lev = top; lev < l; ++lev) {
          const i64 q0 = ClusterTree::levelBegin(lev);
          const auto& p2 = B.couplingRowPtr(lev);
          const auto& c2 = B.couplingCol(lev);
          hostParallelFor(0, ClusterTree::levelSize(lev), [&](i64 i) {
            ColMat acc = ColMat::Zero(rank[q0 + i], nvv);
            for (i64 k = p2[i]; k < p2[i + 1]; ++k) acc.noalias() += S[lev][k] * xh[lev][c2[k] - q0];
            yh[lev][i] = acc;
          });
        }
        for (int lev = top + 1; lev < l; ++lev) {
          const i64 c0 = ClusterTree::levelBegin(lev);
          for (i64 i = 0; i < ClusterTree::levelSize(lev); ++i) {
            const i64 c = c0 + i, p = ClusterTree::parent(c);
            if (rank[c] > 0 && rank[p] > 0)
              yh[lev][i].noalias() += E[lev][i] * yh[lev - 1][p - ClusterTree::levelBegin(lev - 1)];
          }
        }
        hostParallelFor(0, ClusterTree::levelSize(l - 1), [&](i64 i) {
          const i64 t = pb0 + i;
          if (rank[t] > 0)
            Y.middleRows(T.begin(t), T.size(t)).noalias() -= Uprev.block(T.begin(t), 0, T.size(t), rank[t]) * yh[l - 1][i];
        });
      };
      // Sketches: per CSR entry (t, s), Y_ts = M(t, s) G_s (|t| x k), batches appended.
      std::vector<ColMat> G(nlev), Ysk(ccol.size());
      for (i64 s2 = 0; s2 < nlev; ++s2) G[s2].resize(T.size(b0 + s2), 0);
      for (std::size_t k = 0; k < ccol.size(); ++k) Ysk[k].resize(0, 0);
      int ktot = 0;
      std::vector<ColMat> Ul(nlev);        // new bases of the level
      std::vector<Eigen::VectorXd> Zl(nlev);
      for (int batch = 0;; ++batch) {
        const int kb = params.samples_per_batch;
        for (i64 s2 = 0; s2 < nlev; ++s2)
          if (sampled[s2]) {
            G[s2].conservativeResize(Eigen::NoChange, ktot + kb);
            for (int j = 0; j < kb; ++j)
              for (i64 r = 0; r < G[s2].rows(); ++r) G[s2](r, ktot + j) = nd(gen);
          }
        const int per_call = std::max(1, params.block_size / kb);
        for (int c0 = 0; c0 < ncol; c0 += per_call) {
          const int c1 = std::min(ncol, c0 + per_call);
          ColMat Om = ColMat::Zero(N, static_cast<i64>(c1 - c0) * kb);
          for (i64 s2 = 0; s2 < nlev; ++s2)
            if (sampled[s2] && color[s2] >= c0 && color[s2] < c1)
              Om.block(T.begin(b0 + s2), static_cast<i64>(color[s2] - c0) * kb, T.size(b0 + s2), kb) =
                  G[s2].rightCols(kb);
          ColMat Yh;
          sampler.residual(nullptr, Om, Yh);
          subtractCoarse(Om, Yh);
          st.columns_per_level[l] += static_cast<int>(Om.cols());
          hostParallelFor(0, nlev, [&](i64 i) {
            const i64 t = b0 + i;
            for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
              const int cs = color[ccol[k] - b0];
              if (cs < c0 || cs >= c1) continue;
              Ysk[k].conservativeResize(T.size(t), ktot + kb);
              Ysk[k].rightCols(kb) = Yh.block(T.begin(t), static_cast<i64>(cs - c0) * kb, T.size(t), kb);
            }
          });
        }
        ktot += kb;
        st.batches_per_level[l] = batch + 1;
        // Bases: U_t from [ (basis of the parent on t) diag(Z_parent), sketches / sqrt(k) ].
        std::vector<int> needMore(nlev, 0);
        const double sk = 1.0 / std::sqrt(static_cast<double>(ktot));
        hostParallelFor(0, nlev, [&](i64 i) {
          const i64 t = b0 + i;
          const i64 nt = T.size(t);
          const i64 p = ClusterTree::parent(t);
          const int rp = (l > top && p >= 0) ? rank[p] : 0;
          const i64 ncoup = cptr[i + 1] - cptr[i];
          ColMat Bt(nt, rp + ncoup * ktot);
          if (rp > 0) Bt.leftCols(rp) = Uprev.block(T.begin(t), 0, nt, rp) * Zprev[p - pb0].asDiagonal();
          for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
            Bt.middleCols(rp + (k - cptr[i]) * ktot, ktot) = sk * Ysk[k];
            // adaptivity: this block's sketch must not be of full numerical rank
            const Eigen::VectorXd sv = singularValuesOf(sk * Ysk[k]);
            int r = 0;
            for (int q = 0; q < sv.size(); ++q) r += sv(q) > tau;
            if (r > ktot - params.oversampling) needMore[i] = 1;
          }
          ColMat Ut;
          Eigen::VectorXd sig;
          if (Bt.cols() == 0 || nt == 0) {
            Ut.resize(nt, 0);
            sig.resize(0);
          } else if (nt <= Bt.cols()) {  // Gram matrix |t| x |t|
            Eigen::SelfAdjointEigenSolver<ColMat> es(Bt * Bt.transpose());
            const auto ev = es.eigenvalues();
            sig = ev.reverse().cwiseMax(0.0).cwiseSqrt();
            Ut = es.eigenvectors().rowwise().reverse();
          } else {  // QR, then the SVD of R
            Eigen::HouseholderQR<ColMat> qr(Bt);
            const ColMat R = qr.matrixQR().topRows(Bt.cols()).template triangularView<Eigen::Upper>();
            Eigen::BDCSVD<ColMat> sv(R, Eigen::ComputeThinU);
            const ColMat Q = qr.householderQ() * ColMat::Identity(nt, Bt.cols());
            Ut = Q * sv.matrixU();
            sig = sv.singularValues();
          }
          int r = 0;
          while (r < sig.size() && sig(r) > tau) ++r;
          Ul[i] = Ut.leftCols(r);
          Zl[i] = sig.head(r);
        });
        int maxr = 0, need = 0;
        for (i64 i = 0; i < nlev; ++i) {
          maxr = std::max<int>(maxr, static_cast<int>(Ul[i].cols()));
          need |= needMore[i];
        }
        if (need && batch + 1 >= params.max_batches) st.capped_levels.push_back(l);
        if (!need || batch + 1 >= params.max_batches) break;
      }
      // Ranks, transfers, explicit bases of the level.
      int rmax = 0;
      for (i64 i = 0; i < nlev; ++i) {
        rank[b0 + i] = static_cast<int>(Ul[i].cols());
        rmax = std::max(rmax, rank[b0 + i]);
      }
      st.max_rank_per_level[l] = rmax;
      E[l].assign(nlev, RowMat());
      if (l > top)
        hostParallelFor(0, nlev, [&](i64 i) {
          const i64 t = b0 + i, p = ClusterTree::parent(t);
          E[l][i] = Ul[i].transpose() * Uprev.block(T.begin(t), 0, T.size(t), rank[p]);
        });
      // Couplings (generalised Nystrom, no least squares against the bases): with Q an
      // orthonormal basis of Y_ts = M(t,s) G_s, M(t,s) ~ Q (G_t^T Q)^+ Y_st^T, Y_st = M(s,t) G_t.
      S[l].assign(ccol.size(), RowMat());
      hostParallelFor(0, nlev, [&](i64 i) {
        const i64 t = b0 + i;
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
          const i64 s2 = ccol[k] - b0;
          const ColMat& Yts = Ysk[k];
          const ColMat& Yst = Ysk[mirror[k]];
          Eigen::BDCSVD<ColMat> sv(Yts, Eigen::ComputeThinU);
          const auto& sg = sv.singularValues();
          int q = 0;
          // q <= k - oversampling: G_t^T Q is then a tall Gaussian-like matrix (well
          // conditioned); a square one is occasionally near singular (rare, but it spoils the
          // whole matrix: benchmarks/NOTES.md).  The adaptivity guarantees the block's
          // numerical rank at the threshold is <= k - oversampling.
          const int qmax = std::max(1, static_cast<int>(Yts.cols()) - params.oversampling);
          while (q < sg.size() && q < qmax && sg(q) > 1e-13 * sg(0)) ++q;
          if (q == 0 || rank[t] == 0 || rank[b0 + s2] == 0) {
            S[l][k] = RowMat::Zero(rank[t], rank[b0 + s2]);
            continue;
          }
          const ColMat Q = sv.matrixU().leftCols(q);
          const ColMat GQ = G[i].transpose() * Q;  // k x q (G_t: the Gaussian of column cluster t)
          // C = (G_t^T Q)^+ Y_st^T  (q x |s|), least squares
          const ColMat C = GQ.colPivHouseholderQr().solve(Yst.transpose());
          S[l][k] = (Ul[i].transpose() * Q) * (C * Ul[s2]);
        }
      });
      // Symmetrise: S_ts <- (S_ts + S_st^T) / 2.
      for (i64 i = 0; i < nlev; ++i)
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
          if (ccol[k] > b0 + i) {
            const RowMat avg = 0.5 * (S[l][k] + S[l][mirror[k]].transpose());
            S[l][k] = avg;
            S[l][mirror[k]] = avg.transpose();
          }
      // Explicit bases of this level for the next one.
      ColMat Unew = ColMat::Zero(N, rmax);
      Zprev.assign(nlev, Eigen::VectorXd());
      for (i64 i = 0; i < nlev; ++i) {
        const i64 t = b0 + i;
        if (rank[t] > 0) Unew.block(T.begin(t), 0, T.size(t), rank[t]) = Ul[i];
        Zprev[i] = Zl[i];
        if (l == L) leafU[i] = Ul[i];
      }
      Uprev.swap(Unew);
    }
  }

  // Assemble the H^2 matrix (symmetric: pairs stored once).
  H2Matrix<Device> X(tree, blocks, rank, true, 0, true);
  {
    auto Uh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.basis());
    auto Uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.basisOffset());
    for (i64 i = 0; i < T.numLeaves(); ++i)
      if (rank[lb + i] > 0) Eigen::Map<RowMat>(Uh.data() + Uoff(i), T.size(lb + i), rank[lb + i]) = leafU[i];
    Kokkos::deep_copy(X.basis(), Uh);
    for (int l = std::max(top + 1, 1); l <= L && top >= 0; ++l) {
      auto Eh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.transfer(l));
      auto Eoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.transferOffset(l));
      const i64 b0 = ClusterTree::levelBegin(l);
      for (i64 i = 0; i < ClusterTree::levelSize(l); ++i) {
        const i64 p = ClusterTree::parent(b0 + i);
        if (rank[b0 + i] > 0 && rank[p] > 0) Eigen::Map<RowMat>(Eh.data() + Eoff(i), rank[b0 + i], rank[p]) = E[l][i];
      }
      Kokkos::deep_copy(X.transfer(l), Eh);
    }
    for (int l = std::max(top, 0); l <= L && top >= 0; ++l) {
      auto Sh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.coupling(l));
      const auto& off = X.couplingOffsetHost(l);
      const auto& cptr = B.couplingRowPtr(l);
      const auto& ccol = B.couplingCol(l);
      const i64 b0 = ClusterTree::levelBegin(l);
      for (i64 i = 0; i < ClusterTree::levelSize(l); ++i)
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
          if (ccol[k] > b0 + i && rank[b0 + i] > 0 && rank[ccol[k]] > 0)
            Eigen::Map<RowMat>(Sh.data() + off[k], rank[b0 + i], rank[ccol[k]]) = S[l][k];
      Kokkos::deep_copy(X.coupling(l), Sh);
    }
    Kokkos::fence();
  }
  sampleDenseBlocks(X, sampler, params, st);
  st.estimated_error = sampler.probeError(X, params.check_vectors, params.seed + 1);
  st.t_products = sampler.t_products;
  st.t_other = samplingClock() - t_start - st.t_products;
  if (stats) *stats = st;
  return X;
}

}  // namespace frach2

#endif
