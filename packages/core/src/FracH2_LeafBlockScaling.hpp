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
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_HostParallel.hpp"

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
  LeafBlockScaling(const H2Matrix<Device>& K, double scale, double sigma, const std::string& what) {
    const ClusterTree& T = K.clusterTree();
    if (!K.share().whole())
      throw std::invalid_argument(what + " needs the whole operator, not a part of a distributed one");
    const i64 N = K.numRows();
    const int L = T.leafLevel();
    const i64 lb = ClusterTree::levelBegin(L), nl = T.numLeaves();
    auto dh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.dense());
    auto ph = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.denseRowPtr());
    auto ch = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), K.denseCol());
    const auto& doff = K.denseOffsetHost();
    auto offh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::off", nl + 1);
    auto begh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::begin", nl + 1);
    auto leafh = Kokkos::View<i64*, Kokkos::HostSpace>("frach2::leaf_scaling::leaf", N);
    for (i64 l = 0; l < nl; ++l) {
      const i64 n = T.size(lb + l);
      offh(l + 1) = offh(l) + n * n;
      begh(l) = T.begin(lb + l);
      for (i64 i = T.begin(lb + l); i < T.end(lb + l); ++i) leafh(i) = l;
    }
    begh(nl) = N;
    auto isqh = Kokkos::View<double*, Kokkos::HostSpace>("frach2::leaf_scaling::isqrt", offh(nl));
    lambda_min_ = std::numeric_limits<double>::infinity();
    lambda_max_ = 0;
    for (i64 l = 0; l < nl; ++l) {
      const i64 t = lb + l, n = T.size(t);
      if (n == 0) continue;
      i64 diag = -1;
      for (i64 b = ph(l); b < ph(l + 1); ++b)
        if (ch(b) == t) diag = b;
      if (diag < 0)
        throw std::invalid_argument(what + ": leaf " + std::to_string(l) +
                                    " has no dense diagonal block in the operator's near field");
      Eigen::MatrixXd D(n, n);
      for (i64 p = 0; p < n; ++p)
        for (i64 q = 0; q < n; ++q) D(p, q) = scale * dh(doff[diag] + p * n + q) + (p == q ? sigma : 0.0);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (D + D.transpose()));
      const Eigen::VectorXd ev = es.eigenvalues();
      if (!(ev(0) > 0) || !std::isfinite(ev(n - 1))) {
        std::ostringstream os;
        os << what << ": the diagonal block of leaf " << l << " (" << n
           << " points) of scale*K + sigma I has the eigenvalue " << ev(0) << " (Regularization sigma = " << sigma
           << "): the operator is not positive definite there; raise sigma";
        throw std::runtime_error(os.str());
      }
      lambda_min_ = std::min(lambda_min_, ev(0));
      lambda_max_ = std::max(lambda_max_, ev(n - 1));
      const Eigen::MatrixXd& Q = es.eigenvectors();
      const Eigen::MatrixXd Ds = Q * ev.cwiseSqrt().cwiseInverse().asDiagonal() * Q.transpose();
      for (i64 p = 0; p < n; ++p)
        for (i64 q = 0; q < n; ++q) isqh(offh(l) + p * n + q) = Ds(p, q);
    }
    if (!(lambda_max_ > 0)) lambda_max_ = 1.0;  // (no leaf with points: D = I)
    num_blocks_ = nl;
    off_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), offh);
    begin_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), begh);
    leaf_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), leafh);
    isqrt_ = Kokkos::create_mirror_view_and_copy(typename Device::memory_space(), isqh);
  }

  i64 numBlocks() const { return num_blocks_; }
  double lambdaMin() const { return lambda_min_; }  ///< smallest eigenvalue of the D_t
  double lambdaMax() const { return lambda_max_; }  ///< largest eigenvalue of the D_t

  /// Y = D^{-1/2} Z (cluster order).  Host: one GEMM per leaf on the host threads (a Serial
  /// Kokkos loop here cost as much as the H^2 products it wraps).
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
  /// the top of the file).  On the host, then copied back to X's memory space.
  void scaleInPlace(H2Matrix<Device>& X) const {
    using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    const ClusterTree& T = X.clusterTree();
    const i64 lb = ClusterTree::levelBegin(T.leafLevel()), nl = T.numLeaves();
    if (!X.isSymmetric())
      throw std::logic_error("frach2::LeafBlockScaling: scaleInPlace needs a symmetric H2 matrix (V = U)");
    if (nl != num_blocks_)
      throw std::logic_error("frach2::LeafBlockScaling: the matrix has another cluster tree than the scaling");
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
      return Eigen::Map<const RowMat>(isq.data() + joff(t - lb), n, n);
    };
    {  // each stored block is transformed once: storage shared between blocks would be scaled twice
      std::vector<i64> stored;
      for (i64 i = 0; i < nl; ++i)
        for (i64 b = ptr(i); b < ptr(i + 1); ++b)
          if (col(b) >= lb + i) stored.push_back(doff[b]);
      std::sort(stored.begin(), stored.end());
      if (std::adjacent_find(stored.begin(), stored.end()) != stored.end())
        throw std::logic_error("frach2::LeafBlockScaling: the matrix's dense blocks share storage");
    }
    for (i64 i = 0; i < nl; ++i) {
      const i64 t = lb + i, n = T.size(t);
      if (n == 0) continue;
      const int r = rk[t];
      if (r > 0) {
        Eigen::Map<RowMat> Ut(U.data() + uoff(i), n, r);
        const RowMat tmp = S(t) * Ut;
        Ut = tmp;
      }
      for (i64 b = ptr(i); b < ptr(i + 1); ++b) {
        const i64 s2 = col(b);
        if (s2 < t) continue;  // (t, s) with s < t is (s, t)'s storage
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
  i64 num_blocks_ = 0;
  double lambda_min_ = 0, lambda_max_ = 1;
};

}  // namespace detail
}  // namespace frach2

#endif
