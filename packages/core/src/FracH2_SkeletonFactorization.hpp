// FracH2_SkeletonFactorization.hpp -- a strong recursive skeletonization factorization of the
// SPD matrix At = scale K + sigma I on K's own cluster tree and block tree: an approximate
// Cholesky factorization At ~ F F^T, built bottom-up from K's H^2 data alone (no products, no
// samples; O(N) for bounded skeletons, more where they grow with the depth: benchmarks/inverse.md
// session 13), whose inverse F^{-T} F^{-1} preconditions CG.
//
//   SkeletonFactorization<Device> F(K, scale, sigma, params);   // host execution spaces
//   F.applyClusterOrder(X, Y);   // Y = (F F^T)^{-1} X, cluster order (apply(): input order)
//
// WHY (benchmarks/inverse.md, session 13): the hierarchical factorization (weak admissibility)
// has off-diagonal ranks that grow with the interface between two halves, so its construction
// grows faster than N.  With strong admissibility -- the near field of a
// cluster is the clusters its block tree does not couple it to -- the ranks stay bounded, as in
// K itself (Minden, Ho, Damle, Ying, "A recursive skeletonization factorization based on strong
// admissibility", MMS 2017).
//
// ALGORITHM, level by level from the leaves up (the active unknowns of a cluster: its points at
// the leaves, its children's skeletons above).  For each cluster t of the level, in order:
//  1 far field: the rows of the current matrix outside t's near field, restricted to t's active
//    unknowns, are (a) K's own far field, which is G_t U_t^T with U_t t's nested basis, compressed
//    exactly by its weight: G_t^T G_t = E_t (G_p^T G_p) E_t^T + sum_s S_ts Q_s S_ts^T (p the
//    parent, E_t the transfer, S_ts the coupling blocks of t's level, Q_s = U_s^T U_s), and (b) the
//    fill the eliminations before put between t and clusters not near it, stored explicitly;
//  2 skeleton: a column-pivoted QR of [R_t U_t(a)^T; fill rows] picks the skeleton S (pivots
//    above Tolerance x the largest diagonal entry of At) and T with far(:, R) ~ far(:, S) T for
//    the rest R of t's unknowns;
//  3 the congruence x_S += T x_R (P = [I -T; 0 I] on (S, R)) moves the far field off R (what
//    is left, below the tolerance, is dropped); R then couples only to t's near field N;
//  4 Cholesky of the pivot At'(R, R) = L L^T and the Schur update of (S u N) by
//    W^T W, W = L^{-1} At'(R, S u N): fill between clusters of N that are not near each
//    other is kept as a fill block (step 1b of later clusters).
// When a level is done its clusters' skeletons merge into their parents' unknowns (near blocks
// and fill blocks assemble; children coupled at this level add scale B_c S_cc' B_c'^T, B the
// basis rows of the skeleton).  Above K's top coupling level nothing is far: the root's block
// (the last active unknowns) gets a dense Cholesky factor.
// INVERSE: At^{-1} ~ P_1 E_1^{-T} ... root^{-1} ... E_1^{-1} P_1^T, E_i = [L 0; W^T I] on
// (R, S u N): two passes over the stored steps.
// POSITIVE DEFINITE: every pivot block is factored by Cholesky; one that is not numerically
// positive definite (the tolerance too coarse for the matrix's condition) has its eigenvalues
// raised to 1e-3 of its largest and is counted (stats().repaired_pivots), so F F^T is always
// SPD and CG never breaks down.
#ifndef FRACH2_SKELETON_FACTORIZATION_HPP
#define FRACH2_SKELETON_FACTORIZATION_HPP

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_SkeletonFactorizationStats.hpp"

namespace frach2 {

/// Parameters ("Skeleton factorization" sublist; defaults measured, benchmarks/inverse.md).
struct SkeletonFactorizationParams {
  /// Far-field directions of a cluster at or below this fraction of At's largest diagonal entry
  /// are dropped (in (0, 1)): smaller gives larger skeletons and fewer CG iterations.
  double tolerance = 1e-4;
};

template <class Device>
class SkeletonFactorization {
 public:
  using i64 = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;
  using ColMat = Eigen::MatrixXd;
  using RowMap = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  /// A pivot block's eigenvalues are raised to this fraction of its largest where it is not
  /// numerically positive definite.
  static constexpr double kPivotFloor = 1e-3;
  /// At most this many active unknowns in one cluster (a dense block of 3.2 GB): beyond it the
  /// tolerance is far too fine to be useful, and the next allocations would exhaust the memory.
  static constexpr i64 kMaxActive = 20000;

  SkeletonFactorization(const H2Matrix<Device>& K, double scale, double sigma,
                        const SkeletonFactorizationParams& params)
      : tree_(K.clusterTreePtr()) {
    static_assert(Kokkos::SpaceAccessibility<Kokkos::HostSpace, typename Device::memory_space>::accessible,
                  "frach2::SkeletonFactorization: host memory spaces only");
    if (!(params.tolerance > 0.0 && params.tolerance < 1.0))
      throw std::invalid_argument("Skeleton factorization: \"Tolerance\" = " + std::to_string(params.tolerance) +
                                  ", expected a number in (0, 1)");
    if (K.numRows() == 0) throw std::invalid_argument("Skeleton factorization: the operator is empty");
    if (!K.isSymmetric())
      throw std::invalid_argument("Skeleton factorization: the operator's H2 matrix is not symmetric");
    if (!K.share().whole())
      throw std::invalid_argument("Skeleton factorization: a part of a distributed operator (it needs the whole matrix)");
    if (!(scale != 0) || !std::isfinite(scale) || !(sigma >= 0) || !std::isfinite(sigma))
      throw std::invalid_argument("Skeleton factorization: expected a finite nonzero scale and sigma >= 0");
    requireFiniteValues(K, "Skeleton factorization: the operator's H2 matrix");  // (NaN would pass the pivots)
    const auto t_start = std::chrono::steady_clock::now();
    tolerance_ = params.tolerance;
    const ClusterTree& T = *tree_;
    n_ = T.numPoints();
    {
      const auto p = K.perm();
      perm_.assign(p.data(), p.data() + n_);
    }
    build(K, scale, sigma, params);
    st_.seconds_total = secondsSince(t_start);
  }

  i64 numRows() const { return n_; }
  const SkeletonFactorizationStats& stats() const { return st_; }

  /// Y = (F F^T)^{-1} X, cluster order (N x nv each; X and Y may be the same View).
  void applyClusterOrder(const CMV& X, const MV& Y) const {
    checkShapes(X, Y, "applyClusterOrder");
    const int nv = static_cast<int>(X.extent(1));
    ColMat x(n_, nv);
    for (int v = 0; v < nv; ++v)
      for (i64 i = 0; i < n_; ++i) x(i, v) = X(i, v);
    solveInPlace(x);
    for (int v = 0; v < nv; ++v)
      for (i64 i = 0; i < n_; ++i) Y(i, v) = x(i, v);
  }
  /// The same in the points' input order (K's permutation: cluster position c is input perm[c]).
  void apply(const CMV& X, const MV& Y) const {
    checkShapes(X, Y, "apply");
    const int nv = static_cast<int>(X.extent(1));
    ColMat x(n_, nv);
    for (int v = 0; v < nv; ++v)
      for (i64 c = 0; c < n_; ++c) x(c, v) = X(perm_[c], v);
    solveInPlace(x);
    for (int v = 0; v < nv; ++v)
      for (i64 c = 0; c < n_; ++c) Y(perm_[c], v) = x(c, v);
  }

 private:
  struct Step {  // one cluster's elimination (see INVERSE above)
    std::vector<i64> R, S, nbr;  // cluster-order unknowns: eliminated, kept, the near ones W reaches (S first)
    ColMat T, L, W;              // |S| x |R|, |R| x |R| lower, |R| x |nbr|
  };
  struct Block {
    ColMat M;           // rows: the first cluster's active unknowns, columns: the second's
    bool near = false;  // near pair (full values) or fill only (K's own part is in the bases)
  };
  using BlockMap = std::unordered_map<std::uint64_t, Block>;
  static std::uint64_t key(i64 t, i64 s) {  // t <= s
    return (static_cast<std::uint64_t>(t) << 32) | static_cast<std::uint64_t>(s);
  }
  static double secondsSince(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }

  void checkShapes(const CMV& X, const MV& Y, const char* what) const {
    if (static_cast<i64>(X.extent(0)) != n_ || static_cast<i64>(Y.extent(0)) != n_ || X.extent(1) != Y.extent(1)) {
      std::ostringstream os;
      os << "frach2::SkeletonFactorization::" << what << ": X is " << X.extent(0) << " x " << X.extent(1) << ", Y is "
         << Y.extent(0) << " x " << Y.extent(1) << ", expected " << n_ << " rows each and equal columns";
      throw std::invalid_argument(os.str());
    }
  }

  // ---- the factorization ----
  void build(const H2Matrix<Device>& K, double scale, double sigma, const SkeletonFactorizationParams& params) {
    const ClusterTree& T = *tree_;
    const BlockTree& BT = K.blockTree();
    const int L = T.leafLevel();
    const int top = K.topCouplingLevel();  // -1: nothing is far anywhere (one dense factor)
    const auto& rank = K.rankHost();
    st_.max_skeleton_per_level.assign(L + 1, 0);
    st_.max_active_per_level.assign(L + 1, 0);
    st_.mean_skeleton_per_level.assign(L + 1, 0.0);
    st_.seconds_per_level.assign(L + 1, 0.0);

    // Near pairs per level, from the block tree: the children of near pairs that the level does
    // not couple (the root with itself at level 0).
    std::vector<std::vector<std::vector<i64>>> near(L + 1);
    near[0] = {{0}};
    for (int l = 1; l <= L; ++l) {
      const i64 lb = ClusterTree::levelBegin(l), n = ClusterTree::levelSize(l);
      const auto& ptr = BT.couplingRowPtr(l);
      const auto& col = BT.couplingCol(l);
      near[l].assign(n, {});
      for (i64 i = 0; i < n; ++i) {
        const i64 t = lb + i, p = ClusterTree::parent(t);
        if (T.size(t) == 0) continue;  // (an empty cluster is in no block)
        const auto& pn = near[l - 1][p - ClusterTree::levelBegin(l - 1)];
        for (i64 q : pn)
          for (i64 s : {2 * q + 1, 2 * q + 2}) {
            if (T.size(s) == 0) continue;
            bool coupled = false;
            for (i64 b = ptr[i]; b < ptr[i + 1] && !coupled; ++b) coupled = col[b] == s;
            if (!coupled) near[l][i].push_back(s);
          }
        std::sort(near[l][i].begin(), near[l][i].end());
      }
    }
    {  // the leaves' near pairs are K's dense blocks: a check of the derivation above
      const auto& dp = BT.denseRowPtr();
      const auto& dc = BT.denseCol();
      const i64 lb = ClusterTree::levelBegin(L);
      for (i64 i = 0; i < ClusterTree::levelSize(L); ++i) {
        std::vector<i64> d(dc.begin() + dp[i], dc.begin() + dp[i + 1]);
        std::sort(d.begin(), d.end());
        if (d != near[L][i]) {
          std::ostringstream os;
          os << "frach2::SkeletonFactorization: leaf " << lb + i
             << "'s dense blocks are not the near pairs its block tree implies";
          throw std::logic_error(os.str());
        }
      }
    }

    // Far-field weights R_t (R_t^T R_t = scale^2 G_t^T G_t, see the top), levels top .. L.
    const auto tw = std::chrono::steady_clock::now();
    std::vector<ColMat> weight(T.numNodes());
    if (top >= 0) {
      // Q_s = U_s^T U_s bottom-up (identity for compressed, orthonormal bases; interpolation
      // bases are not orthonormal), then G_t^T G_t top-down with ||U_s S y||^2 = y^T S^T Q_s S y.
      std::vector<ColMat> basisGram(T.numNodes());
      {
        const double* basis = K.basis().data();
        const auto boff = K.basisOffset();
        const i64 lb = ClusterTree::levelBegin(L);
        for (i64 i = 0; i < ClusterTree::levelSize(L); ++i) {
          const i64 t = lb + i;
          if (rank[t] == 0) continue;
          const RowMap U(basis + boff(i), T.size(t), rank[t]);
          basisGram[t] = U.transpose() * U;
        }
        for (int l = L; l > top; --l) {
          const double* tr = K.transfer(l).data();
          const auto troff = K.transferOffset(l);
          const i64 cb = ClusterTree::levelBegin(l);
          for (i64 p = ClusterTree::levelBegin(l - 1); p < ClusterTree::levelEnd(l - 1); ++p) {
            if (rank[p] == 0) continue;
            ColMat Q = ColMat::Zero(rank[p], rank[p]);
            for (i64 c : {2 * p + 1, 2 * p + 2})
              if (rank[c] > 0 && basisGram[c].size() > 0) {
                const RowMap E(tr + troff(c - cb), rank[c], rank[p]);
                Q.noalias() += E.transpose() * basisGram[c] * E;
              }
            basisGram[p] = std::move(Q);
          }
        }
      }
      std::vector<ColMat> gram(T.numNodes());
      for (int l = top; l <= L; ++l) {
        const i64 lb = ClusterTree::levelBegin(l);
        const auto& ptr = BT.couplingRowPtr(l);
        const auto& col = BT.couplingCol(l);
        const auto& off = K.couplingOffsetHost(l);
        const double* cpl = K.coupling(l).data();
        const double* tr = K.transfer(l).data();
        const auto troff = K.transferOffset(l);
        for (i64 i = 0; i < ClusterTree::levelSize(l); ++i) {
          const i64 t = lb + i;
          const int kt = rank[t];
          ColMat G = ColMat::Zero(kt, kt);
          if (kt == 0) continue;
          const i64 p = ClusterTree::parent(t);
          if (l > top && rank[p] > 0 && gram[p].size() > 0) {
            const RowMap E(tr + troff(i), kt, rank[p]);
            G.noalias() += E * gram[p] * E.transpose();
          }
          for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
            const i64 s = col[b];
            if (rank[s] == 0) continue;
            if (basisGram[s].size() == 0) continue;
            if (s < t) {  // stored as (s, t): rank(s) x rank(t), S_ts = its transpose
              const RowMap Sst(cpl + off[b], rank[s], kt);
              G.noalias() += Sst.transpose() * basisGram[s] * Sst;
            } else {
              const RowMap Sts(cpl + off[b], kt, rank[s]);
              G.noalias() += Sts * basisGram[s] * Sts.transpose();
            }
          }
          gram[t] = G;
          Eigen::SelfAdjointEigenSolver<ColMat> es(G);
          const Eigen::VectorXd lam = es.eigenvalues().cwiseMax(0.0).cwiseSqrt() * std::fabs(scale);
          weight[t] = lam.asDiagonal() * es.eigenvectors().transpose();
        }
        if (l > top)
          for (i64 q = ClusterTree::levelBegin(l - 1); q < ClusterTree::levelEnd(l - 1); ++q) gram[q] = ColMat();
      }
    }
    st_.seconds_weights = secondsSince(tw);

    // The leaves: active unknowns = the points, blocks = scale K's dense blocks (+ sigma I).
    std::vector<std::vector<i64>> act(T.numNodes());
    std::vector<ColMat> basisRows(T.numNodes());  // U_t(a(t), :) for levels >= top
    BlockMap blocks;
    std::vector<std::vector<i64>> partners(T.numNodes());  // other clusters t shares a block with
    double diagMax = 0;
    {
      const i64 lb = ClusterTree::levelBegin(L);
      const auto& dp = BT.denseRowPtr();
      const auto& dc = BT.denseCol();
      const auto& doff = K.denseOffsetHost();
      const double* dense = K.dense().data();
      const double* basis = K.basis().data();
      const auto boff = K.basisOffset();
      for (i64 i = 0; i < ClusterTree::levelSize(L); ++i) {
        const i64 t = lb + i, nt = T.size(t);
        act[t].resize(nt);
        for (i64 j = 0; j < nt; ++j) act[t][j] = T.begin(t) + j;
        if (top >= 0 && rank[t] > 0) basisRows[t] = RowMap(basis + boff(i), nt, rank[t]);
        for (i64 b = dp[i]; b < dp[i + 1]; ++b) {
          const i64 s = dc[b];
          if (s < t) continue;  // (the pair is stored at its smaller cluster)
          Block blk;
          blk.near = true;
          blk.M = scale * ColMat(RowMap(dense + doff[b], nt, T.size(s)));
          if (s == t) {
            blk.M.diagonal().array() += sigma;
            for (i64 j = 0; j < nt; ++j) diagMax = std::max(diagMax, blk.M(j, j));
          } else {
            partners[t].push_back(s);
            partners[s].push_back(t);
          }
          blocks[key(t, s)] = std::move(blk);
        }
      }
    }
    if (!(diagMax > 0) || !std::isfinite(diagMax))
      throw std::invalid_argument("Skeleton factorization: At = scale K + sigma I has no positive diagonal entry "
                                  "(expected an SPD matrix)");
    const double tolAbs = params.tolerance * diagMax;

    for (int l = L; l >= 0; --l) {
      const auto tl = std::chrono::steady_clock::now();
      const i64 lb = ClusterTree::levelBegin(l);
      if (l >= top && top >= 0 && l > 0) {
        double sum = 0;
        i64 count = 0;
        for (i64 t = lb; t < ClusterTree::levelEnd(l); ++t) {
          st_.max_active_per_level[l] = std::max<int>(st_.max_active_per_level[l], static_cast<int>(act[t].size()));
          skeletonize(t, act, basisRows[t], weight[t], blocks, partners, tolAbs);
          st_.max_skeleton_per_level[l] = std::max<int>(st_.max_skeleton_per_level[l], static_cast<int>(act[t].size()));
          sum += act[t].size();
          ++count;
        }
        st_.mean_skeleton_per_level[l] = count ? sum / count : 0.0;
      }
      if (l == 0) break;
      const auto ta = std::chrono::steady_clock::now();
      mergeIntoParents(K, scale, l, top, near, act, basisRows, blocks, partners);
      st_.seconds_assembly += secondsSince(ta);
      st_.seconds_per_level[l] = secondsSince(tl);
    }
    // The root: what is left, one dense Cholesky factor.
    root_ = act[0];
    st_.root_unknowns = static_cast<i64>(root_.size());
    if (!root_.empty()) {
      ColMat M = blocks[key(0, 0)].M;
      root_L_ = choleskyOrRepair(M);
    }
    i64 bytes = 8 * (root_L_.size() + static_cast<i64>(root_.size()));
    for (const auto& s : steps_)
      bytes += 8 * (s.T.size() + s.L.size() + s.W.size() + static_cast<i64>(s.R.size() + s.S.size() + s.nbr.size()));
    st_.bytes = bytes;
  }

  /// L with L L^T = M (M symmetrized first); a matrix that is not numerically positive definite
  /// gets its eigenvalues raised to kPivotFloor of its largest (counted).
  ColMat choleskyOrRepair(ColMat M) {
    M = 0.5 * (M + M.transpose()).eval();
    Eigen::LLT<ColMat> llt(M);
    if (llt.info() == Eigen::Success) return llt.matrixL();
    ++st_.repaired_pivots;
    Eigen::SelfAdjointEigenSolver<ColMat> es(M);
    const double floor = kPivotFloor * std::max(std::fabs(es.eigenvalues().maxCoeff()), 1e-300);
    const Eigen::VectorXd lam = es.eigenvalues().cwiseMax(floor);
    const ColMat R = es.eigenvectors() * lam.asDiagonal() * es.eigenvectors().transpose();
    Eigen::LLT<ColMat> l2(0.5 * (R + R.transpose()));
    if (l2.info() != Eigen::Success)
      throw std::runtime_error("Skeleton factorization: a pivot block could not be made positive definite (NaN in K?)");
    return l2.matrixL();
  }

  /// Block (t, s) in t's orientation (|a(t)| x |a(s)|), a copy.
  static ColMat oriented(const BlockMap& blocks, i64 t, i64 s) {
    const auto it = blocks.find(key(std::min(t, s), std::max(t, s)));
    if (it == blocks.end()) throw std::logic_error("frach2::SkeletonFactorization: missing block");
    return t <= s ? it->second.M : ColMat(it->second.M.transpose());
  }
  static void storeOriented(BlockMap& blocks, i64 t, i64 s, const ColMat& M) {
    auto& b = blocks[key(std::min(t, s), std::max(t, s))];
    if (t <= s)
      b.M = M;
    else
      b.M = M.transpose();
  }

  void skeletonize(i64 t, std::vector<std::vector<i64>>& act, ColMat& Bt, const ColMat& Rw, BlockMap& blocks,
                   std::vector<std::vector<i64>>& partners, double tolAbs) {
    const std::vector<i64> a = act[t];
    const i64 na = static_cast<i64>(a.size());
    if (na == 0) return;
    const auto ts = std::chrono::steady_clock::now();
    std::vector<i64>& ys = partners[t];
    std::sort(ys.begin(), ys.end());
    ys.erase(std::unique(ys.begin(), ys.end()), ys.end());
    std::vector<ColMat> By(ys.size());
    std::vector<char> isNear(ys.size());
    i64 fillRows = 0;
    for (std::size_t j = 0; j < ys.size(); ++j) {
      By[j] = oriented(blocks, t, ys[j]);
      isNear[j] = blocks[key(std::min(t, ys[j]), std::max(t, ys[j]))].near;
      if (!isNear[j]) fillRows += By[j].cols();
    }
    // 1-2: the far field's rows and its pivoted QR.
    const i64 kw = Bt.size() > 0 && Rw.size() > 0 ? Rw.rows() : 0;
    ColMat Z(kw + fillRows, na);
    if (kw > 0) Z.topRows(kw).noalias() = Rw * Bt.transpose();
    {
      i64 r0 = kw;
      for (std::size_t j = 0; j < ys.size(); ++j)
        if (!isNear[j]) {
          Z.middleRows(r0, By[j].cols()) = By[j].transpose();
          r0 += By[j].cols();
        }
    }
    std::vector<i64> order(na);
    i64 r = 0;
    ColMat Tm;
    if (Z.rows() > 0) {
      Eigen::ColPivHouseholderQR<ColMat> qr(Z);
      const auto& QR = qr.matrixQR();
      const i64 kmax = std::min<i64>(Z.rows(), na);
      while (r < kmax && std::fabs(QR(r, r)) > tolAbs) ++r;
      for (i64 j = 0; j < na; ++j) order[j] = qr.colsPermutation().indices()(j);
      if (r > 0 && r < na)
        Tm = QR.topLeftCorner(r, r).template triangularView<Eigen::Upper>().solve(QR.block(0, r, r, na - r));
    } else {
      for (i64 j = 0; j < na; ++j) order[j] = j;
    }
    st_.seconds_skeletons += secondsSince(ts);
    if (r == na) return;  // nothing is redundant: every unknown stays active
    const auto te = std::chrono::steady_clock::now();
    const i64 nr = na - r;
    if (r == 0) Tm = ColMat(0, nr);
    // 3: the congruence, in (S, R) order.
    ColMat Mtt = oriented(blocks, t, t);
    ColMat Mp(na, na);
    for (i64 j = 0; j < na; ++j)
      for (i64 i = 0; i < na; ++i) Mp(i, j) = Mtt(order[i], order[j]);
    if (r > 0) {
      Mp.rightCols(nr).noalias() -= Mp.leftCols(r) * Tm;
      Mp.bottomRows(nr).noalias() -= Tm.transpose() * Mp.topRows(r);
    }
    std::vector<ColMat> Bp(ys.size());
    for (std::size_t j = 0; j < ys.size(); ++j) {
      ColMat P(na, By[j].cols());
      for (i64 i = 0; i < na; ++i) P.row(i) = By[j].row(order[i]);
      if (isNear[j] && r > 0) P.bottomRows(nr).noalias() -= Tm.transpose() * P.topRows(r);
      Bp[j] = std::move(P);
    }
    // 4: the pivot and the Schur update of (S u near).
    Step step;
    step.L = choleskyOrRepair(Mp.bottomRightCorner(nr, nr));
    const auto Lv = step.L.template triangularView<Eigen::Lower>();
    std::vector<std::size_t> nearIdx;
    i64 nbrCols = r;
    for (std::size_t j = 0; j < ys.size(); ++j)
      if (isNear[j] && Bp[j].cols() > 0) {
        nearIdx.push_back(j);
        nbrCols += Bp[j].cols();
      }
    step.W.resize(nr, nbrCols);
    step.W.leftCols(r) = Mp.bottomLeftCorner(nr, r);
    {
      i64 c0 = r;
      for (std::size_t j : nearIdx) {
        step.W.middleCols(c0, Bp[j].cols()) = Bp[j].bottomRows(nr);
        c0 += Bp[j].cols();
      }
    }
    Lv.solveInPlace(step.W);
    const ColMat WS = step.W.leftCols(r);
    ColMat Sk = Mp.topLeftCorner(r, r);
    Sk.noalias() -= WS.transpose() * WS;
    std::vector<ColMat> Wy(nearIdx.size());
    {
      i64 c0 = r;
      for (std::size_t q = 0; q < nearIdx.size(); ++q) {
        const i64 w = Bp[nearIdx[q]].cols();
        Wy[q] = step.W.middleCols(c0, w);
        c0 += w;
      }
    }
    for (std::size_t q = 0; q < nearIdx.size(); ++q) Bp[nearIdx[q]].topRows(r).noalias() -= WS.transpose() * Wy[q];
    for (std::size_t q1 = 0; q1 < nearIdx.size(); ++q1)
      for (std::size_t q2 = q1; q2 < nearIdx.size(); ++q2) {
        const i64 y1 = ys[nearIdx[q1]], y2 = ys[nearIdx[q2]];  // ys ascending: y1 <= y2
        auto it = blocks.find(key(y1, y2));
        if (it == blocks.end()) {
          Block f;
          f.near = false;
          f.M = ColMat::Zero(Wy[q1].cols(), Wy[q2].cols());
          it = blocks.emplace(key(y1, y2), std::move(f)).first;
          partners[y1].push_back(y2);
          partners[y2].push_back(y1);
          ++st_.fill_blocks;
        }
        it->second.M.noalias() -= Wy[q1].transpose() * Wy[q2];
      }
    // Keep the skeleton: t's blocks shrink to S (fill rows of R dropped: below the tolerance).
    blocks[key(t, t)].M = Sk;
    for (std::size_t j = 0; j < ys.size(); ++j) storeOriented(blocks, t, ys[j], ColMat(Bp[j].topRows(r)));
    step.S.resize(r);
    step.R.resize(nr);
    for (i64 i = 0; i < r; ++i) step.S[i] = a[order[i]];
    for (i64 i = 0; i < nr; ++i) step.R[i] = a[order[r + i]];
    step.nbr = step.S;
    for (std::size_t j : nearIdx) step.nbr.insert(step.nbr.end(), act[ys[j]].begin(), act[ys[j]].end());
    step.T = std::move(Tm);
    if (Bt.size() > 0) {
      ColMat Bs(r, Bt.cols());
      for (i64 i = 0; i < r; ++i) Bs.row(i) = Bt.row(order[i]);
      Bt = std::move(Bs);
    }
    act[t] = step.S;
    steps_.push_back(std::move(step));
    st_.seconds_elimination += secondsSince(te);
  }

  void mergeIntoParents(const H2Matrix<Device>& K, double scale, int l, int top,
                        const std::vector<std::vector<std::vector<i64>>>& near, std::vector<std::vector<i64>>& act,
                        std::vector<ColMat>& basisRows, BlockMap& blocks, std::vector<std::vector<i64>>& partners) {
    const auto& rank = K.rankHost();
    const BlockTree& BT = K.blockTree();
    const i64 pb = ClusterTree::levelBegin(l - 1);
    std::vector<i64> split(ClusterTree::levelSize(l - 1));  // |a(c1)| of each parent
    for (i64 p = pb; p < ClusterTree::levelEnd(l - 1); ++p) {
      const i64 c1 = 2 * p + 1, c2 = 2 * p + 2;
      split[p - pb] = static_cast<i64>(act[c1].size());
      act[p] = act[c1];
      act[p].insert(act[p].end(), act[c2].begin(), act[c2].end());
      if (static_cast<i64>(act[p].size()) > kMaxActive) {
        std::ostringstream os;
        os << "Skeleton factorization: \"Tolerance\" = " << tolerance_ << " leaves " << act[p].size()
           << " unknowns active in one cluster of level " << l - 1 << " (its dense block alone "
           << 8.0 * act[p].size() * act[p].size() / 1e9 << " GB; at most " << kMaxActive
           << " are allowed): raise \"Tolerance\"";
        throw std::invalid_argument(os.str());
      }
      if (l - 1 >= top && top >= 0 && rank[p] > 0) {
        const double* tr = K.transfer(l).data();
        const auto troff = K.transferOffset(l);
        const i64 lb = ClusterTree::levelBegin(l);
        ColMat B = ColMat::Zero(static_cast<i64>(act[p].size()), rank[p]);
        i64 r0 = 0;
        for (i64 c : {c1, c2}) {
          const i64 nc = static_cast<i64>(act[c].size());
          if (nc > 0 && rank[c] > 0 && basisRows[c].size() > 0)
            B.middleRows(r0, nc).noalias() = basisRows[c] * RowMap(tr + troff(c - lb), rank[c], rank[p]);
          r0 += nc;
        }
        basisRows[p] = std::move(B);
      }
    }
    auto offsetIn = [&](i64 c) { return (c % 2 == 1) ? i64(0) : split[ClusterTree::parent(c) - pb]; };
    BlockMap up;
    std::vector<std::vector<i64>> upPartners(ClusterTree::levelEnd(l - 1));
    auto parentBlock = [&](i64 p, i64 q, bool nearPair) -> Block& {
      auto it = up.find(key(p, q));
      if (it == up.end()) {
        Block b;
        b.near = nearPair;
        b.M = ColMat::Zero(static_cast<i64>(act[p].size()), static_cast<i64>(act[q].size()));
        it = up.emplace(key(p, q), std::move(b)).first;
        if (p != q) {
          upPartners[p].push_back(q);
          upPartners[q].push_back(p);
        }
        if (!nearPair) ++st_.fill_blocks;
      }
      return it->second;
    };
    // Add V (|a(c)| x |a(d)|, c <= d) at child pair (c, d) into the parents' block.
    auto addChild = [&](i64 c, i64 d, const ColMat& V) {
      if (V.size() == 0) return;
      const i64 p = ClusterTree::parent(c), q = ClusterTree::parent(d);
      const bool nearPair = std::binary_search(near[l - 1][p - pb].begin(), near[l - 1][p - pb].end(), q);
      Block& B = parentBlock(p, q, nearPair);
      B.M.block(offsetIn(c), offsetIn(d), V.rows(), V.cols()) += V;
      if (p == q && c != d) B.M.block(offsetIn(d), offsetIn(c), V.cols(), V.rows()) += V.transpose();
    };
    for (i64 p = pb; p < ClusterTree::levelEnd(l - 1); ++p)
      for (i64 q : near[l - 1][p - pb])
        if (q >= p) parentBlock(p, q, true);
    for (const auto& kv : blocks) {
      const i64 c = static_cast<i64>(kv.first >> 32), d = static_cast<i64>(kv.first & 0xffffffffu);
      addChild(c, d, kv.second.M);
    }
    {  // children coupled at level l: K's own values between their skeletons
      const i64 lb = ClusterTree::levelBegin(l);
      const auto& ptr = BT.couplingRowPtr(l);
      const auto& col = BT.couplingCol(l);
      const auto& off = K.couplingOffsetHost(l);
      const double* cpl = K.coupling(l).data();
      for (i64 i = 0; i < ClusterTree::levelSize(l); ++i) {
        const i64 c = lb + i;
        if (act[c].empty() || rank[c] == 0 || basisRows[c].size() == 0) continue;
        for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
          const i64 d = col[b];
          if (d < c || act[d].empty() || rank[d] == 0 || basisRows[d].size() == 0) continue;
          const RowMap S(cpl + off[b], rank[c], rank[d]);
          addChild(c, d, ColMat(scale * (basisRows[c] * S * basisRows[d].transpose())));
        }
      }
    }
    blocks = std::move(up);
    for (i64 p = pb; p < ClusterTree::levelEnd(l - 1); ++p) partners[p] = std::move(upPartners[p]);
    for (i64 c = ClusterTree::levelBegin(l); c < ClusterTree::levelEnd(l); ++c) {
      partners[c].clear();
      partners[c].shrink_to_fit();
      basisRows[c] = ColMat();
    }
  }

  // ---- the inverse ----
  void solveInPlace(ColMat& x) const {
    const i64 nv = x.cols();
    auto gather = [&](const std::vector<i64>& idx) {
      ColMat g(static_cast<i64>(idx.size()), nv);
      for (i64 v = 0; v < nv; ++v)
        for (std::size_t i = 0; i < idx.size(); ++i) g(i, v) = x(idx[i], v);
      return g;
    };
    for (const Step& s : steps_) {
      ColMat xR = gather(s.R);
      if (!s.S.empty()) xR.noalias() -= s.T.transpose() * gather(s.S);
      s.L.template triangularView<Eigen::Lower>().solveInPlace(xR);
      const ColMat d = s.W.transpose() * xR;
      for (i64 v = 0; v < nv; ++v) {
        for (std::size_t i = 0; i < s.R.size(); ++i) x(s.R[i], v) = xR(i, v);
        for (std::size_t i = 0; i < s.nbr.size(); ++i) x(s.nbr[i], v) -= d(i, v);
      }
    }
    if (!root_.empty()) {
      ColMat xr = gather(root_);
      root_L_.template triangularView<Eigen::Lower>().solveInPlace(xr);
      root_L_.transpose().template triangularView<Eigen::Upper>().solveInPlace(xr);
      for (i64 v = 0; v < nv; ++v)
        for (std::size_t i = 0; i < root_.size(); ++i) x(root_[i], v) = xr(i, v);
    }
    for (auto it = steps_.rbegin(); it != steps_.rend(); ++it) {
      const Step& s = *it;
      ColMat xR = gather(s.R);
      xR.noalias() -= s.W * gather(s.nbr);
      s.L.transpose().template triangularView<Eigen::Upper>().solveInPlace(xR);
      const ColMat d = s.T * xR;
      for (i64 v = 0; v < nv; ++v) {
        for (std::size_t i = 0; i < s.R.size(); ++i) x(s.R[i], v) = xR(i, v);
        for (std::size_t i = 0; i < s.S.size(); ++i) x(s.S[i], v) -= d(i, v);
      }
    }
  }

  std::shared_ptr<const ClusterTree> tree_;
  double tolerance_ = 0;
  i64 n_ = 0;
  std::vector<i64> perm_;
  std::vector<Step> steps_;
  std::vector<i64> root_;
  ColMat root_L_;
  SkeletonFactorizationStats st_;
};

}  // namespace frach2

#endif
