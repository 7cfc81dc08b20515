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
#include <map>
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
#include "FracH2_H2Slice.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_PartExchange.hpp"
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
namespace detail {
/// The seed of the Gaussian block of column cluster `node` in batch `batch` (splitmix64 of
/// the three): each cluster's samples depend on nothing else, so a part of a distributed
/// sampling draws the same numbers as the whole one.
inline std::uint64_t clusterSampleSeed(unsigned seed, std::int64_t node, int batch) {
  std::uint64_t z = (static_cast<std::uint64_t>(seed) << 32) ^ (static_cast<std::uint64_t>(node) * 0x9E3779B97F4A7C15ull) ^
                    (static_cast<std::uint64_t>(batch) + 0x632BE59BD9B4E019ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace detail

/// An H^2 matrix from products with a SYMMETRIC M on the given trees, bases found from the
/// samples (adaptive; see "ADAPTIVE BASES" at the top).  M(X, Y): Y = M X, N x nv Views in
/// CLUSTER order, nv <= params.block_size.
/// DISTRIBUTED (params.partition, params.exchange): each part samples, stores and returns its
/// own rows only (the part of the TreePartition, as sliceH2Matrix would cut it from the whole
/// result).  The parts exchange per cluster, never a block row: the ranks of each level, the
/// coarse levels' x^ of their coupling columns (per product), W = U_s^T Y_st (r_s x k) for the
/// Nystrom couplings of pairs across parts, those pairs' couplings and dense blocks for the
/// symmetrisation, and sums of norms.  The split level must lie at or above the top coupling
/// level (std::invalid_argument otherwise: the shared levels would need distributed bases).
/// The Gaussian samples are drawn per cluster, so the result equals the whole sampling's up to
/// rounding (and the rank choices rounding can tip).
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
  // The part (DISTRIBUTED above) or the whole tree.
  const bool part = params.partition && params.exchange && params.partition->parts > 1;
  if (params.partition && params.exchange &&
      (params.exchange->parts() != params.partition->parts || params.partition->point_begin.back() != N))
    throw std::invalid_argument("sampleH2: the exchange and the partition are not of this tree's parts");
  PartExchange* ex = part ? params.exchange : nullptr;
  const int me = part ? ex->part() : 0, P = part ? ex->parts() : 1;
  const TreeShare sh = part ? shareOf(T, *params.partition, me) : wholeTreeShare(T);
  auto owner = [&](i64 t) { return part ? params.partition->ownerOf(t) : 0; };
  auto sumAll = [&](double v) { return part ? ex->sumAll(v) : v; };
  ProductSampler<Device, Product> sampler(M, N, st);
  sampler.setRows(sh.point_begin, sh.point_end, ex);
  std::mt19937_64 gen(params.seed);
  std::normal_distribution<double> nd;

  // ||M||_F from 8 Gaussian probes (E ||M w||^2 = ||M||_F^2); every part draws all of W.
  {
    ColMat W(N, 8), MW;
    for (i64 j = 0; j < 8; ++j)
      for (i64 i = 0; i < N; ++i) W(i, j) = nd(gen);
    sampler.residual(nullptr, W, MW);
    st.norm_estimate = std::sqrt(sumAll(MW.middleRows(sh.point_begin, sh.point_end - sh.point_begin).squaredNorm()) / 8.0);
  }
  int top = -1;
  for (int l = 0; l < nl; ++l)
    if (B.numCoupling(l) > 0) {
      top = l;
      break;
    }
  if (part && top >= 0 && top < params.partition->level)
    throw std::invalid_argument("sampleH2: the partition's split level " + std::to_string(params.partition->level) +
                                " lies below the top coupling level " + std::to_string(top) +
                                " (fewer parts, or the whole matrix on every part)");
  std::vector<int> rank(T.numNodes(), 0);
  st.colors_per_level.assign(nl, 0);
  st.columns_per_level.assign(nl, 0);
  st.batches_per_level.assign(nl, 0);
  st.max_rank_per_level.assign(nl, 0);
  // Host results: per level, the couplings of every CSR entry of the part's rows (r_t x r_s,
  // mirrors too) and the transfers of its nodes (r_t x r_parent); the leaf bases.
  std::vector<std::vector<RowMat>> S(nl), E(nl);
  std::vector<RowMat> leafU(T.numLeaves());
  // DISTRIBUTED: per level, the coupling columns of each part's rows that another part owns
  // (sorted; every part computes every part's list alike).
  std::vector<std::vector<std::vector<i64>>> halo(P, std::vector<std::vector<i64>>(nl));
  if (part && top >= 0)
    for (int q = 0; q < P; ++q) {
      const TreeShare sq = shareOf(T, *params.partition, q);
      for (int l = top; l <= L; ++l) {
        const i64 b0 = ClusterTree::levelBegin(l);
        const auto& cptr = B.couplingRowPtr(l);
        const auto& ccol = B.couplingCol(l);
        auto& h = halo[q][l];
        for (i64 k = cptr[sq.row_begin[l] - b0]; k < cptr[sq.row_end[l] - b0]; ++k)
          if (!sq.ownsRow(l, ccol[k])) h.push_back(ccol[k]);
        std::sort(h.begin(), h.end());
        h.erase(std::unique(h.begin(), h.end()), h.end());
      }
    }
  if (top >= 0) {
    i64 nb = 0;
    for (int l = top; l <= L; ++l) nb += ClusterTree::levelSize(l);
    const double tau = params.eps * st.norm_estimate / std::sqrt(2.0 * params.kappa * static_cast<double>(nb));
    const NearPairs near = nearPairs(T, B);
    ColMat Uprev;                      // explicit bases of level l-1 (the part's rows, columns 0..rank(t))
    std::vector<Eigen::VectorXd> Zprev;  // their far-field weights (singular values)
    for (int l = top; l <= L; ++l) {
      const i64 b0 = ClusterTree::levelBegin(l), nlev = ClusterTree::levelSize(l);
      const i64 pb0 = l > 0 ? ClusterTree::levelBegin(l - 1) : 0;
      const i64 r0 = sh.row_begin[l] - b0, r1 = sh.row_end[l] - b0;  // the part's rows of the level
      const auto& cptr = B.couplingRowPtr(l);
      const auto& ccol = B.couplingCol(l);
      std::vector<char> sampled;
      std::vector<int> color;
      const int ncol = colorCouplingLevel(B, near, l, sampled, color);
      st.colors_per_level[l] = ncol;
      // mirror entry of every CSR entry (t, s) -> (s, t) (every row: the check of the block
      // tree's symmetry then fails on every part alike)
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
      // level l-1 and the transfers above it (the part's rows; its halo's x^ from their owners).
      auto subtractCoarse = [&](const ColMat& Om, ColMat& Y) {
        if (l == top) return;
        const int nvv = static_cast<int>(Om.cols());
        std::vector<std::vector<ColMat>> xh(nl), yh(nl);
        for (int lev = top; lev < l; ++lev) {
          xh[lev].resize(ClusterTree::levelSize(lev));
          yh[lev].resize(ClusterTree::levelSize(lev));
        }
        hostParallelFor(sh.row_begin[l - 1] - pb0, sh.row_end[l - 1] - pb0, [&](i64 i) {
          const i64 t = pb0 + i;
          xh[l - 1][i] = Uprev.block(T.begin(t), 0, T.size(t), rank[t]).transpose() * Om.middleRows(T.begin(t), T.size(t));
        });
        for (int lev = l - 2; lev >= top; --lev) {
          const i64 c0 = ClusterTree::levelBegin(lev + 1), p0 = ClusterTree::levelBegin(lev);
          for (i64 p = sh.row_begin[lev]; p < sh.row_end[lev]; ++p) {
            ColMat acc = ColMat::Zero(rank[p], nvv);
            for (int c = 0; c < 2; ++c) {
              const i64 ch = 2 * p + 1 + c;
              if (rank[ch] > 0 && rank[p] > 0) acc.noalias() += E[lev + 1][ch - c0].transpose() * xh[lev + 1][ch - c0];
            }
            xh[lev][p - p0] = acc;
          }
        }
        if (part) {  // the halo's x^, level by level, in each list's order
          std::vector<std::vector<double>> send(P);
          for (int q = 0; q < P; ++q)
            for (int lev = top; lev < l && q != me; ++lev)
              for (i64 t : halo[q][lev])
                if (owner(t) == me) {
                  const ColMat& x = xh[lev][t - ClusterTree::levelBegin(lev)];
                  send[q].insert(send[q].end(), x.data(), x.data() + x.size());
                }
          const auto recv = ex->allToAll(send);
          std::vector<std::size_t> at(P, 0);
          for (int lev = top; lev < l; ++lev)
            for (i64 t : halo[me][lev]) {
              const int p = owner(t);
              ColMat& x = xh[lev][t - ClusterTree::levelBegin(lev)];
              x.resize(rank[t], nvv);
              if (at[p] + x.size() > recv[p].size()) throw std::logic_error("sampleH2: a part sent too few x^");
              std::copy(recv[p].begin() + at[p], recv[p].begin() + at[p] + x.size(), x.data());
              at[p] += x.size();
            }
        }
        for (int lev = top; lev < l; ++lev) {
          const i64 q0 = ClusterTree::levelBegin(lev);
          const auto& p2 = B.couplingRowPtr(lev);
          const auto& c2 = B.couplingCol(lev);
          hostParallelFor(sh.row_begin[lev] - q0, sh.row_end[lev] - q0, [&](i64 i) {
            ColMat acc = ColMat::Zero(rank[q0 + i], nvv);
            for (i64 k = p2[i]; k < p2[i + 1]; ++k) acc.noalias() += S[lev][k] * xh[lev][c2[k] - q0];
            yh[lev][i] = acc;
          });
        }
        for (int lev = top + 1; lev < l; ++lev) {
          const i64 c0 = ClusterTree::levelBegin(lev);
          for (i64 c = sh.row_begin[lev]; c < sh.row_end[lev]; ++c) {
            const i64 p = ClusterTree::parent(c);
            if (rank[c] > 0 && rank[p] > 0)
              yh[lev][c - c0].noalias() += E[lev][c - c0] * yh[lev - 1][p - ClusterTree::levelBegin(lev - 1)];
          }
        }
        hostParallelFor(sh.row_begin[l - 1] - pb0, sh.row_end[l - 1] - pb0, [&](i64 i) {
          const i64 t = pb0 + i;
          if (rank[t] > 0)
            Y.middleRows(T.begin(t), T.size(t)).noalias() -= Uprev.block(T.begin(t), 0, T.size(t), rank[t]) * yh[l - 1][i];
        });
      };
      // Sketches: per CSR entry (t, s) of the part's rows, Y_ts = M(t, s) G_s (|t| x k), batches appended.
      std::vector<ColMat> G(nlev), Ysk(ccol.size());
      for (i64 s2 = 0; s2 < nlev; ++s2) G[s2].resize(T.size(b0 + s2), 0);
      int ktot = 0;
      std::vector<ColMat> Ul(nlev);        // new bases of the level (the part's rows)
      std::vector<Eigen::VectorXd> Zl(nlev);
      for (int batch = 0;; ++batch) {
        const int kb = params.samples_per_batch;
        for (i64 s2 = r0; s2 < r1; ++s2)
          if (sampled[s2]) {
            G[s2].conservativeResize(Eigen::NoChange, ktot + kb);
            std::mt19937_64 g(clusterSampleSeed(params.seed, b0 + s2, batch));
            for (int j = 0; j < kb; ++j)
              for (i64 r = 0; r < G[s2].rows(); ++r) G[s2](r, ktot + j) = nd(g);
          }
        const int per_call = std::max(1, params.block_size / kb);
        for (int c0 = 0; c0 < ncol; c0 += per_call) {
          const int c1 = std::min(ncol, c0 + per_call);
          ColMat Om = ColMat::Zero(N, static_cast<i64>(c1 - c0) * kb);
          for (i64 s2 = r0; s2 < r1; ++s2)
            if (sampled[s2] && color[s2] >= c0 && color[s2] < c1)
              Om.block(T.begin(b0 + s2), static_cast<i64>(color[s2] - c0) * kb, T.size(b0 + s2), kb) =
                  G[s2].rightCols(kb);
          ColMat Yh;
          sampler.residual(nullptr, Om, Yh);
          subtractCoarse(Om, Yh);
          st.columns_per_level[l] += static_cast<int>(Om.cols());
          hostParallelFor(r0, r1, [&](i64 i) {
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
        hostParallelFor(r0, r1, [&](i64 i) {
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
        int need = 0;
        for (i64 i = r0; i < r1; ++i) need |= needMore[i];
        need = sumAll(need) > 0 ? 1 : 0;  // (every part samples as many batches)
        if (need && batch + 1 >= params.max_batches) st.capped_levels.push_back(l);
        if (!need || batch + 1 >= params.max_batches) break;
      }
      // Ranks (every part learns every part's), transfers, explicit bases of the level.
      for (i64 i = r0; i < r1; ++i) rank[b0 + i] = static_cast<int>(Ul[i].cols());
      if (part) {
        std::vector<double> mine;
        for (i64 i = r0; i < r1; ++i) mine.push_back(rank[b0 + i]);
        const auto recv = ex->allToAll(std::vector<std::vector<double>>(P, mine));
        for (int q = 0; q < P; ++q) {
          const TreeShare sq = shareOf(T, *params.partition, q);
          if (recv[q].size() != static_cast<std::size_t>(sq.numRows(l)))
            throw std::logic_error("sampleH2: a part sent another number of ranks than it has rows");
          for (i64 t = sq.row_begin[l]; t < sq.row_end[l]; ++t) rank[t] = static_cast<int>(recv[q][t - sq.row_begin[l]]);
        }
      }
      int rmax = 0;
      for (i64 i = 0; i < nlev; ++i) rmax = std::max(rmax, rank[b0 + i]);
      st.max_rank_per_level[l] = rmax;
      E[l].assign(nlev, RowMat());
      if (l > top)
        hostParallelFor(r0, r1, [&](i64 i) {
          const i64 t = b0 + i, p = ClusterTree::parent(t);
          E[l][i] = Ul[i].transpose() * Uprev.block(T.begin(t), 0, T.size(t), rank[p]);
        });
      // Couplings (generalised Nystrom, no least squares against the bases): with Q an
      // orthonormal basis of Y_ts = M(t,s) G_s, M(t,s) ~ Q (G_t^T Q)^+ Y_st^T, Y_st = M(s,t) G_t,
      // so S_ts = (U_t^T Q) (G_t^T Q)^+ W_st with W_st = Y_st^T U_s (k x r_s): computed by the
      // part owning s, sent to t's where that is another.
      std::map<std::pair<i64, i64>, ColMat> Wfar;  // (t, s) -> W_st from s's part
      if (part) {
        std::vector<std::vector<double>> send(P);
        for (i64 i = r0; i < r1; ++i)
          for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
            if (!sh.ownsRow(l, ccol[k])) packBlockForPart(send[owner(ccol[k])], ccol[k], b0 + i, ColMat(Ysk[k].transpose() * Ul[i]));
        unpackBlocksFromParts(ex->allToAll(send), [&](i64 t, i64 s2, const Eigen::Map<const ColMat>& W) { Wfar[{t, s2}] = W; });
      }
      S[l].assign(ccol.size(), RowMat());
      hostParallelFor(r0, r1, [&](i64 i) {
        const i64 t = b0 + i;
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k) {
          const i64 s2 = ccol[k] - b0;
          const ColMat& Yts = Ysk[k];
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
          ColMat W;
          if (sh.ownsRow(l, b0 + s2)) {
            W = Ysk[mirror[k]].transpose() * Ul[s2];
          } else {
            const auto it = Wfar.find({t, b0 + s2});
            if (it == Wfar.end()) throw std::logic_error("sampleH2: a coupling's W from another part is missing");
            W = it->second;
          }
          // (G_t^T Q)^+ W (q x r_s), least squares
          S[l][k] = (Ul[i].transpose() * Q) * GQ.colPivHouseholderQr().solve(W);
        }
      });
      // Symmetrise: S_ts <- (S_ts + S_st^T) / 2 (pairs across parts: both parts alike, from
      // each other's S).
      for (i64 i = r0; i < r1; ++i)
        for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
          if (ccol[k] > b0 + i && sh.ownsRow(l, ccol[k])) {
            const RowMat avg = 0.5 * (S[l][k] + S[l][mirror[k]].transpose());
            S[l][k] = avg;
            S[l][mirror[k]] = avg.transpose();
          }
      if (part) {
        std::vector<std::vector<double>> send(P);
        for (i64 i = r0; i < r1; ++i)
          for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
            if (!sh.ownsRow(l, ccol[k])) packBlockForPart(send[owner(ccol[k])], ccol[k], b0 + i, ColMat(S[l][k]));
        std::map<std::pair<i64, i64>, ColMat> Sfar;  // (t, s) -> S_st from s's part
        unpackBlocksFromParts(ex->allToAll(send), [&](i64 t, i64 s2, const Eigen::Map<const ColMat>& X) { Sfar[{t, s2}] = X; });
        for (i64 i = r0; i < r1; ++i)
          for (i64 k = cptr[i]; k < cptr[i + 1]; ++k)
            if (!sh.ownsRow(l, ccol[k])) {
              const auto it = Sfar.find({b0 + i, ccol[k]});
              if (it == Sfar.end()) throw std::logic_error("sampleH2: a coupling from another part is missing");
              S[l][k] = 0.5 * (S[l][k] + RowMat(it->second.transpose()));
            }
      }
      // Explicit bases of this level for the next one.
      ColMat Unew = ColMat::Zero(N, rmax);
      Zprev.assign(nlev, Eigen::VectorXd());
      for (i64 i = r0; i < r1; ++i) {
        const i64 t = b0 + i;
        if (rank[t] > 0) Unew.block(T.begin(t), 0, T.size(t), rank[t]) = Ul[i];
        Zprev[i] = Zl[i];
        if (l == L) leafU[i] = Ul[i];
      }
      Uprev.swap(Unew);
    }
  }

  // Assemble the H^2 matrix (symmetric: pairs stored once; a part: its rows, as sliceH2Matrix
  // stores them -- pairs with another part's row in full, in its own row's orientation).
  std::vector<i64> dense_offsets;
  if (part) dense_offsets = partDenseLayout(T, B, sh, denseBlockOffsets(T, B, true), true).offsets;
  H2Matrix<Device> X(tree, blocks, rank, true, 0, true, dense_offsets, sh);
  {
    auto Uh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.basis());
    auto Uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.basisOffset());
    for (i64 t = sh.row_begin[L]; t < sh.row_end[L]; ++t)
      if (rank[t] > 0)
        Eigen::Map<RowMat>(Uh.data() + Uoff(t - sh.row_begin[L]), T.size(t), rank[t]) = leafU[t - lb];
    Kokkos::deep_copy(X.basis(), Uh);
    for (int l = std::max(top + 1, 1); l <= L && top >= 0; ++l) {
      auto Eh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.transfer(l));
      auto Eoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.transferOffset(l));
      const i64 b0 = ClusterTree::levelBegin(l);
      // (the transfers at and above the split, which a part stores for every node, have
      // rank-0 parents: the split lies at or above the top coupling level)
      for (i64 c = sh.transfer_begin[l]; c < sh.transfer_end[l]; ++c) {
        const i64 p = ClusterTree::parent(c);
        if (rank[c] > 0 && rank[p] > 0) {
          if (!sh.ownsRow(l, c)) throw std::logic_error("sampleH2: a shared transfer with a basis above");
          Eigen::Map<RowMat>(Eh.data() + Eoff(c - sh.transfer_begin[l]), rank[c], rank[p]) = E[l][c - b0];
        }
      }
      Kokkos::deep_copy(X.transfer(l), Eh);
    }
    for (int l = std::max(top, 0); l <= L && top >= 0; ++l) {
      auto Sh = Kokkos::create_mirror_view(Kokkos::HostSpace(), X.coupling(l));
      const auto& off = X.couplingOffsetHost(l);
      const auto& cptr = B.couplingRowPtr(l);
      const auto& ccol = B.couplingCol(l);
      const i64 b0 = ClusterTree::levelBegin(l);
      const i64 g0 = cptr[sh.row_begin[l] - b0];
      for (i64 t = sh.row_begin[l]; t < sh.row_end[l]; ++t)
        for (i64 k = cptr[t - b0]; k < cptr[t - b0 + 1]; ++k) {
          const i64 s2 = ccol[k];
          if (sh.ownsRow(l, s2) && s2 < t) continue;  // the partner's storage
          if (rank[t] > 0 && rank[s2] > 0) Eigen::Map<RowMat>(Sh.data() + off[k - g0], rank[t], rank[s2]) = S[l][k];
        }
      Kokkos::deep_copy(X.coupling(l), Sh);
    }
    Kokkos::fence();
  }
  {
    const PartApply<Device> XA(X, params.partition, ex);
    sampleDenseBlocks(X, sampler, params, st, &XA);
    st.estimated_error = sampler.probeError(X, params.check_vectors, params.seed + 1, &XA);
  }
  st.t_products = sampler.t_products;
  st.t_other = samplingClock() - t_start - st.t_products;
  if (stats) *stats = st;
  return X;
}

}  // namespace frach2

#endif
