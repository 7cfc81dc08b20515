// FracH2_LeafBlockScaling.hpp -- the block-diagonal scaling D^{-1/2} on the leaves of an H^2
// matrix's cluster tree, D = diag(D_t), D_t = scale K_tt + sigma I (K_tt: K's dense diagonal
// block of leaf t).  The block-Jacobi start of hyperpowerInverse (FracH2_Hyperpower.hpp) runs
// its iteration on B = D^{-1/2} At D^{-1/2} and maps the result back with scaleInPlace.
//
//   detail::LeafBlockScaling<Device> D(K, scale, sigma, what);   // eigendecomposes every D_t
//   D.apply(Z, Y);        // Y = D^{-1/2} Z (cluster order)
//   D.scaleInPlace(X);    // X <- D^{-1/2} X D^{-1/2}, exactly, in X's own H^2 format
//
// Why the second is exact: X's leaf bases U_t become D_t^{-1/2} U_t and its dense blocks
// N_ts become D_t^{-1/2} N_ts D_s^{-1/2}; transfers and couplings do not change (the
// block-diagonal factor acts on the leaf rows only).
#ifndef FRACH2_LEAFBLOCKSCALING_HPP
#define FRACH2_LEAFBLOCKSCALING_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {
namespace detail {

template <class Device>
class LeafBlockScaling {
 public:
  using i64 = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;

  /// D_t = scale K_tt + sigma I for every leaf t of K.  `what` names the caller's setting in
  /// the errors (a leaf without a dense diagonal block, or a D_t that is not positive definite).
  /// A part of a distributed K (K.share(); `partition` and `exchange` of its parts, every part
  /// alike): the part's leaves, lambdaMin/lambdaMax over all parts, and the D_s^{-1/2} of the
  /// other parts' leaves its dense blocks reach (for scaleInPlace); a failure on one part is
  /// thrown on every part.
  LeafBlockScaling(const H2Matrix<Device>& K, double scale, double sigma, const std::string& what,
                   const TreePartition* partition = nullptr, PartExchange* exchange = nullptr) {
    const ClusterTree& T = K.clusterTree();
    const TreeShare& sh = K.share();
    const bool part = !sh.whole();
    if (part && (!partition || !exchange))
      throw std::invalid_argument(what + ": a part of a distributed operator needs its partition and exchange");
    const i64 N = K.numRows();
    const int L = T.leafLevel();
    const i64 lb = ClusterTree::levelBegin(L);
    r0_ = sh.row_begin[L] - lb;
    const i64 nl = sh.row_end[L] - lb - r0_;  // the part's leaves r0_ .. r0_ + nl
    auto dh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.dense());
    auto ph = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.denseRowPtr());
    auto ch = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.denseCol());
    const auto& doff = K.denseOffsetHost();
    auto offh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::off", nl + 1);
    auto begh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::begin", nl + 1);
    auto leafh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::leaf", N);
    for (i64 l = 0; l < nl; ++l) {
      const i64 n = T.size(lb + r0_ + l);
      offh(l + 1) = offh(l) + n * n;
      begh(l) = T.begin(lb + r0_ + l);
      for (i64 i = T.begin(lb + r0_ + l); i < T.end(lb + r0_ + l); ++i) leafh(i) = l;
    }
    begh(nl) = nl > 0 ? T.end(lb + r0_ + nl - 1) : 0;
    auto isqh = Kokkos::View<double*, Kokkos::HostSpace>("frach2::leaf_scaling::isqrt", offh(nl));
    lambda_min_ = std::numeric_limits<double>::infinity();
    lambda_max_ = 0;
    std::string failure;
    for (i64 l = 0; l < nl && failure.empty(); ++l) {
      const i64 t = lb + r0_ + l, n = T.size(t);
      if (n == 0) continue;
      i64 diag = -1;
      for (i64 b = ph(l); b < ph(l + 1); ++b)
        if (ch(b) == t) diag = b;
      if (diag < 0) {
        failure = what + ": leaf " + std::to_string(r0_ + l) + " has no dense diagonal block in the operator's near field";
        break;
      }
      Eigen::MatrixXd D(n, n);
      for (i64 p = 0; p < n; ++p)
        for (i64 q = 0; q < n; ++q) D(p, q) = scale * dh(doff[diag] + p * n + q) + (p == q ? sigma : 0.0);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (D + D.transpose()));
      const Eigen::VectorXd ev = es.eigenvalues();
      if (!(ev(0) > 0) || !std::isfinite(ev(n - 1))) {
        std::ostringstream os;
        os << what << ": the diagonal block of leaf " << r0_ + l << " (" << n
           << " points) of scale*K + sigma I has the eigenvalue " << ev(0) << " (Regularization sigma = " << sigma
           << "): the operator is not positive definite there; raise sigma";
        failure = os.str();
        break;
      }
      lambda_min_ = std::min(lambda_min_, ev(0));
      lambda_max_ = std::max(lambda_max_, ev(n - 1));
      const Eigen::MatrixXd& Q = es.eigenvectors();
      const Eigen::MatrixXd Ds = Q * ev.cwiseSqrt().cwiseInverse().asDiagonal() * Q.transpose();
      for (i64 p = 0; p < n; ++p)
        for (i64 q = 0; q < n; ++q) isqh(offh(l) + p * n + q) = Ds(p, q);
    }
    if (part) {
      if (exchange->anyFailed(!failure.empty())) {
        if (!failure.empty()) throw std::runtime_error(failure);
        throw std::runtime_error(what + ": the diagonal blocks of another rank's leaves failed (its message names the leaf)");
      }
      std::vector<double> ext = {-lambda_min_, lambda_max_};
      exchange->maxAll(ext);
      lambda_min_ = -ext[0];
      lambda_max_ = ext[1];
      // D_s^{-1/2} of the other parts' leaves in this part's dense blocks (every part computes
      // every part's list alike: no request round).
      const auto& dptr = K.blockTree().denseRowPtr();
      const auto& dcol = K.blockTree().denseCol();
      const int P = exchange->parts(), me = exchange->part();
      auto haloLeaves = [&](int q) {
        const TreeShare sq = shareOf(T, *partition, q);
        std::vector<i64> h;
        for (i64 t = sq.row_begin[L]; t < sq.row_end[L]; ++t)
          for (i64 g = dptr[t - lb]; g < dptr[t - lb + 1]; ++g)
            if (!sq.ownsRow(L, dcol[g])) h.push_back(dcol[g]);
        std::sort(h.begin(), h.end());
        h.erase(std::unique(h.begin(), h.end()), h.end());
        return h;
      };
      std::vector<std::vector<double>> send(P);
      for (int q = 0; q < P; ++q)
        if (q != me)
          for (i64 s : haloLeaves(q))
            if (partition->ownerOf(s) == me) {
              const i64 l = s - lb - r0_;
              send[q].insert(send[q].end(), isqh.data() + offh(l), isqh.data() + offh(l + 1));
            }
      const auto recv = exchange->allToAll(send);
      std::vector<std::size_t> at(P, 0);
      for (i64 s : haloLeaves(me)) {
        const int p = partition->ownerOf(s);
        const std::size_t n2 = static_cast<std::size_t>(T.size(s) * T.size(s));
        if (at[p] + n2 > recv[p].size()) throw std::logic_error("frach2::LeafBlockScaling: a part sent too few blocks");
        halo_[s].assign(recv[p].begin() + at[p], recv[p].begin() + at[p] + n2);
        at[p] += n2;
      }
    } else if (!failure.empty()) {
      if (failure.find("has no dense diagonal") != std::string::npos) throw std::invalid_argument(failure);
      throw std::runtime_error(failure);
    }
    if (!(lambda_max_ > 0)) lambda_max_ = 1.0;  // (no leaf with points: D = I)
    num_blocks_ = nl;
    num_leaves_ = T.numLeaves();
    off_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), offh);
    begin_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), begh);
    leaf_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), leafh);
    isqrt_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), isqh);
  }

  i64 numBlocks() const { return num_blocks_; }
  double lambdaMin() const { return lambda_min_; }  ///< smallest eigenvalue of the D_t
  double lambdaMax() const { return lambda_max_; }  ///< largest eigenvalue of the D_t

  /// Y = D^{-1/2} Z (cluster order; a part: its rows).  Host: one GEMM per leaf on the host
  /// threads (a Serial Kokkos loop here cost as much as the H^2 products it wraps).
  void apply(const CMV& Z, const MV& Y) const {
    const int nv = static_cast<int>(Z.extent(1));
    auto M = isqrt_;
    auto off = off_;
    auto beg = begin_;
    if constexpr (Kokkos::SpaceAccessibility<Kokkos::HostSpace, typename Device::memory_space>::accessible) {
      using ColMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
      using Stride = Eigen::OuterStride<>;
      const Eigen::Index ldz = static_cast<Eigen::Index>(Z.stride(1)), ldy = static_cast<Eigen::Index>(Y.stride(1));
      hostParallelFor(0, num_blocks_, [&](i64 l) {
        const i64 b = beg(l), n = beg(l + 1) - b;
        if (n == 0) return;
        Eigen::Map<const ColMat> St(M.data() + off(l), n, n);  // symmetric
        Eigen::Map<const ColMat, 0, Stride> Zt(Z.data() + b, n, nv, Stride(ldz));
        Eigen::Map<ColMat, 0, Stride> Yt(Y.data() + b, n, nv, Stride(ldy));
        Yt.noalias() = St * Zt;
      });
    } else {
      if (num_blocks_ != num_leaves_)
        throw std::logic_error("frach2::LeafBlockScaling: a part's scaling applies on the host only");
      auto leaf = leaf_;
      Kokkos::parallel_for(
          "frach2::leaf_scaling::apply", Kokkos::RangePolicy<typename Device::execution_space>(0, Z.extent(0)),
          KOKKOS_LAMBDA(const i64 i) {
            const i64 l = leaf(i), b = beg(l), n = beg(l + 1) - b;
            const double* row = M.data() + off(l) + (i - b) * n;
            for (int v = 0; v < nv; ++v) {
              double acc = 0;
              for (i64 j = 0; j < n; ++j) acc += row[j] * Z(b + j, v);
              Y(i, v) = acc;
            }
          });
    }
  }

  /// X <- D^{-1/2} X D^{-1/2} for a symmetric X (V = U) on the same cluster tree (exact: see
  /// the top of the file); a part X of the same partition as K's.  On the host, then copied
  /// back to X's memory space.
  void scaleInPlace(H2Matrix<Device>& X) const {
    using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const ClusterTree& T = X.clusterTree();
    const TreeShare& sh = X.share();
    const int L = T.leafLevel();
    const i64 lb = ClusterTree::levelBegin(L);
    const i64 nl = sh.row_end[L] - sh.row_begin[L];
    if (!X.isSymmetric())
      throw std::logic_error("frach2::LeafBlockScaling: scaleInPlace needs a symmetric H2 matrix (V = U)");
    if (nl != num_blocks_ || sh.row_begin[L] - lb != r0_ || T.numLeaves() != num_leaves_)
      throw std::logic_error("frach2::LeafBlockScaling: the matrix has another cluster tree or part than the scaling");
    auto isq = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), isqrt_);
    auto joff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), off_);
    auto U = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.basis());
    auto uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.basisOffset());
    auto Dn = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.dense());
    auto ptr = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.denseRowPtr());
    auto col = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), X.denseCol());
    const auto& doff = X.denseOffsetHost();
    const auto& rk = X.rankHost();
    auto S = [&](i64 t) {
      const i64 n = T.size(t);
      if (!sh.ownsRow(L, t)) {
        const auto it = halo_.find(t);
        if (it == halo_.end()) throw std::logic_error("frach2::LeafBlockScaling: another part's leaf is missing");
        return Eigen::Map<const RowMat>(it->second.data(), n, n);
      }
      return Eigen::Map<const RowMat>(isq.data() + joff(t - lb - r0_), n, n);
    };
    // (t, s) with s < t of two of the part's rows is (s, t)'s storage
    auto stored = [&](i64 t, i64 s2) { return !(sh.ownsRow(L, s2) && s2 < t); };
    {  // each stored block is transformed once: storage shared between blocks would be scaled twice
      std::vector<i64> offs;
      for (i64 i = 0; i < nl; ++i)
        for (i64 b = ptr(i); b < ptr(i + 1); ++b)
          if (stored(sh.row_begin[L] + i, col(b))) offs.push_back(doff[b]);
      std::sort(offs.begin(), offs.end());
      if (std::adjacent_find(offs.begin(), offs.end()) != offs.end())
        throw std::logic_error("frach2::LeafBlockScaling: the matrix's dense blocks share storage");
    }
    for (i64 i = 0; i < nl; ++i) {
      const i64 t = sh.row_begin[L] + i, n = T.size(t);
      if (n == 0) continue;
      const int r = rk[t];
      if (r > 0) {
        Eigen::Map<RowMat> Ut(U.data() + uoff(i), n, r);
        const RowMat tmp = S(t) * Ut;
        Ut = tmp;
      }
      for (i64 b = ptr(i); b < ptr(i + 1); ++b) {
        const i64 s2 = col(b);
        if (!stored(t, s2)) continue;
        Eigen::Map<RowMat> M(Dn.data() + doff[b], n, T.size(s2));
        const RowMat tmp = S(t) * M * S(s2);
        M = tmp;
      }
    }
    Kokkos::deep_copy(X.basis(), U);
    Kokkos::deep_copy(X.dense(), Dn);
  }

 private:
  Kokkos::View<double*, typename Device::memory_space> isqrt_;  ///< D_t^{-1/2}, n_t x n_t each, at off_(t)
  Kokkos::View<i64*, typename Device::memory_space> off_, begin_, leaf_;  ///< offsets, first rows, row -> leaf
  i64 num_blocks_ = 0, num_leaves_ = 0, r0_ = 0;  ///< the part's leaves r0_ .. r0_ + num_blocks_ of num_leaves_
  std::map<i64, std::vector<double>> halo_;       ///< other parts' D_s^{-1/2} (row-major), by leaf node
  double lambda_min_ = 0, lambda_max_ = 1;
};

}  // namespace detail
}  // namespace frach2

#endif
