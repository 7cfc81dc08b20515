// FracH2_SamplingPeeling.hpp -- the top-down peeling both samplers run (FracH2_H2Sampling.hpp
// lists them): which column clusters one product may sample together (the near pairs and the
// greedy colourings), the products with M less the part of the result known so far
// (ProductSampler), and the dense near field from products (sampleDenseBlocks).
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
#ifndef FRACH2_SAMPLING_PEELING_HPP
#define FRACH2_SAMPLING_PEELING_HPP

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_SamplingParams.hpp"

namespace frach2 {
namespace detail {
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

/// The colouring of a coupling level l (both samplers): Cand(t) = the coupling blocks of row
/// t plus its near pairs of level l; the sampled columns are those with a coupling block.
/// Level-local indices; returns the number of colours.
inline int colorCouplingLevel(const BlockTree& B, const NearPairs& near, int l, std::vector<char>& sampled,
                              std::vector<int>& color) {
  const std::int64_t b0 = ClusterTree::levelBegin(l), nlev = ClusterTree::levelSize(l);
  const auto& cptr = B.couplingRowPtr(l);
  const auto& ccol = B.couplingCol(l);
  std::vector<std::vector<std::int64_t>> cand(nlev);
  sampled.assign(nlev, 0);
  for (std::int64_t i = 0; i < nlev; ++i) {
    for (std::int64_t k = cptr[i]; k < cptr[i + 1]; ++k) {
      cand[i].push_back(ccol[k] - b0);
      sampled[ccol[k] - b0] = 1;
    }
    for (std::int64_t k = near.ptr[l][i]; k < near.ptr[l][i + 1]; ++k) cand[i].push_back(near.col[l][k] - b0);
  }
  return colorColumns(nlev, cand, sampled, color);
}

inline double samplingClock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// y(:, 0:nv) -= x(:, 0:nv) on the views' execution space.  A function of its own, not inside
/// ProductSampler: that class is a template on the product's type (a lambda), and CUDA cannot
/// name a device lambda whose enclosing function's template arguments hold a closure type.
template <class Exec, class Y, class X>
void subtractColumns(const Y& y, const X& x, int nv) {
  Kokkos::parallel_for(
      "frach2::sample::subtract", Kokkos::RangePolicy<Exec>(0, static_cast<std::int64_t>(y.extent(0))),
      KOKKOS_LAMBDA(const std::int64_t i) {
        for (int v = 0; v < nv; ++v) y(i, v) -= x(i, v);
      });
}

/// Products with M on host column-major blocks (N x nv): Om is copied to Device, M applied,
/// optionally X Om subtracted (X: the part of the result known so far), the result copied
/// back.  Counts columns and calls and times M.
template <class Device, class Product>
class ProductSampler {
 public:
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;
  using HostCMV = Kokkos::View<const double**, Kokkos::LayoutLeft, Kokkos::HostSpace,
                               Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
  using HostMV = Kokkos::View<double**, Kokkos::LayoutLeft, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;

  ProductSampler(const Product& M, std::int64_t n, SamplingStats& st) : M_(M), n_(n), st_(st) {}

  /// Yh = M Om - (X ? X Om : 0).
  /// A part of a distributed sampling (SamplingParams::partition): its rows [begin, end) of
  /// the cluster order, and the exchange that sums norms over the parts (null: the whole).
  void setRows(std::int64_t begin, std::int64_t end, PartExchange* ex) {
    rb_ = begin;
    re_ = end;
    ex_ = ex;
  }
  /// Yh = M Om (- X Om when X is given: through XA, X's part apply, when X is a part).
  void residual(const H2Matrix<Device>* X, const Eigen::MatrixXd& Om, Eigen::MatrixXd& Yh,
                const PartApply<Device>* XA = nullptr) {
    const int nv = static_cast<int>(Om.cols());
    ensure(nv);
    auto om = Kokkos::subview(omega_, Kokkos::ALL(), std::make_pair(0, nv));
    auto y = Kokkos::subview(y_, Kokkos::ALL(), std::make_pair(0, nv));
    auto xo = Kokkos::subview(xo_, Kokkos::ALL(), std::make_pair(0, nv));
    Kokkos::deep_copy(om, HostCMV(Om.data(), n_, nv));
    Kokkos::fence();
    const double t0 = samplingClock();
    M_(CMV(om), MV(y));
    Kokkos::fence();
    t_products += samplingClock() - t0;
    st_.product_columns += nv;
    st_.product_calls += 1;
    if (X) {
      if (XA)
        XA->apply(om, xo);
      else
        X->applyClusterOrder(om, xo);
      subtractColumns<typename Device::execution_space>(y, xo, nv);
    }
    Yh.resize(n_, nv);
    Kokkos::deep_copy(HostMV(Yh.data(), n_, nv), y);
  }
  /// ||M W - X W||_F / ||M W||_F for nvec Gaussian W (seeded).
  double probeError(const H2Matrix<Device>& X, int nvec, unsigned seed, const PartApply<Device>* XA = nullptr) {
    if (nvec <= 0) return -1;
    std::mt19937_64 gen(seed);
    std::normal_distribution<double> nd;
    Eigen::MatrixXd W(n_, nvec), MW, R;
    for (std::int64_t j = 0; j < W.cols(); ++j)
      for (std::int64_t i = 0; i < n_; ++i) W(i, j) = nd(gen);
    residual(nullptr, W, MW);
    residual(&X, W, R, XA);
    st_.product_columns -= nvec;  // the second product repeats the first
    const std::int64_t re = re_ < 0 ? n_ : re_;
    std::vector<double> sq = {MW.middleRows(rb_, re - rb_).squaredNorm(), R.middleRows(rb_, re - rb_).squaredNorm()};
    if (ex_) ex_->sumAll(sq);
    const double den = std::sqrt(sq[0]), num = std::sqrt(sq[1]);
    return den > 0 ? num / den : (num > 0 ? 1.0 : 0.0);
  }
  double t_products = 0;

 private:
  void ensure(int nv) {
    if (static_cast<int>(omega_.extent(1)) < nv) {
      omega_ = MV(Kokkos::view_alloc("frach2::sample::omega", Kokkos::WithoutInitializing), n_, nv);
      y_ = MV(Kokkos::view_alloc("frach2::sample::y", Kokkos::WithoutInitializing), n_, nv);
      xo_ = MV(Kokkos::view_alloc("frach2::sample::xo", Kokkos::WithoutInitializing), n_, nv);
    }
  }
  const Product& M_;
  std::int64_t n_;
  std::int64_t rb_ = 0, re_ = -1;  // the part's rows (-1: all)
  PartExchange* ex_ = nullptr;
  SamplingStats& st_;
  MV omega_, y_, xo_;
};

/// The colouring of the dense sampling pass: leaves coloured so that each row meets at most
/// one sampled leaf of a colour (Cand(t) = the dense blocks of row t).  color: per leaf (-1:
/// in no dense block); returns the number of colours.
inline int colorDenseLeaves(const ClusterTree& T, const BlockTree& B, std::vector<int>& color) {
  using i64 = std::int64_t;
  const i64 lb = ClusterTree::levelBegin(T.leafLevel());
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
  return colorColumns(nleaves, cand, sampled, color);
}

}  // namespace detail
/// Product columns of the dense sampling pass (colours x the largest leaf): what every
/// iterate of the approximate inverse spends on its near field alone (the cost model of
/// "Preconditioner = Automatic", FracH2_PreconditionerChoice.hpp, starts from it).
template <class Device>
std::int64_t denseSamplingColumns(const H2Matrix<Device>& M) {
  const ClusterTree& T = M.clusterTree();
  std::vector<int> color;
  const int ncol = detail::colorDenseLeaves(T, M.blockTree(), color);
  std::int64_t wmax = 0;
  for (std::int64_t t = ClusterTree::levelBegin(T.leafLevel()); t < T.numNodes(); ++t) wmax = std::max(wmax, T.size(t));
  return static_cast<std::int64_t>(ncol) * wmax;
}

namespace detail {
/// The dense near field of X from products: D_ts = (M - X) restricted to (t, s), X holding
/// every coupling block (its dense part zero).  Colours: colorDenseLeaves; Omega = the
/// identity on the rows of the leaves of one colour.
/// Keyed blocks between parts: each record is (key1, key2, rows, cols, values column-major);
/// unpackBlocksFromParts calls f(key1, key2, matrix) for every record received.
inline void packBlockForPart(std::vector<double>& to, std::int64_t a, std::int64_t b, const Eigen::MatrixXd& M) {
  to.push_back(static_cast<double>(a));
  to.push_back(static_cast<double>(b));
  to.push_back(static_cast<double>(M.rows()));
  to.push_back(static_cast<double>(M.cols()));
  to.insert(to.end(), M.data(), M.data() + M.size());
}
template <class F>
void unpackBlocksFromParts(const std::vector<std::vector<double>>& recv, F&& f) {
  for (const auto& r : recv)
    for (std::size_t at = 0; at < r.size();) {
      if (at + 4 > r.size()) throw std::logic_error("frach2: a truncated block message between parts");
      const auto a = static_cast<std::int64_t>(r[at]), b = static_cast<std::int64_t>(r[at + 1]);
      const auto m = static_cast<Eigen::Index>(r[at + 2]), n = static_cast<Eigen::Index>(r[at + 3]);
      at += 4;
      if (at + static_cast<std::size_t>(m * n) > r.size())
        throw std::logic_error("frach2: a truncated block message between parts");
      f(a, b, Eigen::Map<const Eigen::MatrixXd>(r.data() + at, m, n));
      at += static_cast<std::size_t>(m * n);
    }
}

template <class Device, class Sampler>
void sampleDenseBlocks(H2Matrix<Device>& X, Sampler& S, const SamplingParams& params, SamplingStats& st,
                       const PartApply<Device>* XA = nullptr) {
  using i64 = std::int64_t;
  using ColMat = Eigen::MatrixXd;
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const ClusterTree& T = X.clusterTree();
  const BlockTree& B = X.blockTree();
  const i64 N = T.numPoints();
  const int L = T.leafLevel();
  const i64 lb = ClusterTree::levelBegin(L);
  const bool sym = X.isSymmetric();
  const auto& dptr = B.denseRowPtr();
  const auto& dcol = B.denseCol();
  const i64 nleaves = T.numLeaves();
  // A part (X.share()): its leaves' rows only; its dense CSR starts at entry g0 of B's.
  const TreeShare& sh = X.share();
  const bool part = !sh.whole();
  if (part && (!XA || !params.exchange || !params.partition))
    throw std::invalid_argument("frach2::sampleDenseBlocks: a part needs its partition, exchange and part apply");
  if (part && !sym) throw std::invalid_argument("frach2::sampleDenseBlocks: a part must be symmetric");
  const i64 r0 = sh.row_begin[L] - lb, r1 = sh.row_end[L] - lb;
  const i64 g0 = dptr[r0];
  std::vector<int> color;
  const int ncol = colorDenseLeaves(T, B, color);
  st.dense_colors = ncol;
  i64 wmax = 0;
  for (i64 t = lb; t < T.numNodes(); ++t) wmax = std::max(wmax, T.size(t));
  auto Dd = X.dense();
  Kokkos::View<double*, Kokkos::HostSpace> Dh("frach2::sample::D", Dd.extent(0));  // not aliasing X: X is applied below
  const auto& off = X.denseOffsetHost();
  const int per_call = std::max<int>(1, static_cast<int>(params.block_size / std::max<i64>(1, wmax)));
  for (int c0 = 0; c0 < ncol && wmax > 0; c0 += per_call) {
    const int c1 = std::min(ncol, c0 + per_call);
    ColMat Om = ColMat::Zero(N, static_cast<i64>(c1 - c0) * wmax);
    for (i64 s = r0; s < r1; ++s)
      if (color[s] >= c0 && color[s] < c1)
        for (i64 j = 0; j < T.size(lb + s); ++j) Om(T.begin(lb + s) + j, static_cast<i64>(color[s] - c0) * wmax + j) = 1.0;
    ColMat Yh;
    S.residual(&X, Om, Yh, XA);
    st.dense_columns += Om.cols();
    for (i64 i = r0; i < r1; ++i) {
      const i64 t = lb + i;
      const i64 nt = T.size(t);
      for (i64 k = dptr[i]; k < dptr[i + 1]; ++k) {
        const i64 s = dcol[k];
        const int cs = color[s - lb];
        if (cs < c0 || cs >= c1) continue;
        const i64 ns = T.size(s);
        const RowMat Dts = Yh.block(T.begin(t), static_cast<i64>(cs - c0) * wmax, nt, ns);
        double* at = Dh.data() + off[k - g0];
        if (!sym) {
          Eigen::Map<RowMat>(at, nt, ns) = Dts;
        } else if (s == t) {
          Eigen::Map<RowMat>(at, nt, ns) = 0.5 * (Dts + Dts.transpose());
        } else if (!sh.ownsRow(L, s)) {
          Eigen::Map<RowMat>(at, nt, ns) = Dts;  // (a pair across parts: averaged below)
        } else if (s > t) {
          Eigen::Map<RowMat>(at, nt, ns) += 0.5 * Dts;
        } else {
          Eigen::Map<RowMat>(at, ns, nt) += 0.5 * Dts.transpose();
        }
      }
    }
  }
  if (part) {  // pairs across parts: D_ts <- (D_ts + D_st^T) / 2 on both sides, from each other's blocks
    PartExchange& ex = *params.exchange;
    std::vector<std::vector<double>> send(ex.parts());
    for (i64 i = r0; i < r1; ++i)
      for (i64 k = dptr[i]; k < dptr[i + 1]; ++k) {
        const i64 s = dcol[k], t = lb + i;
        if (sh.ownsRow(L, s)) continue;
        const ColMat Dts = Eigen::Map<const RowMat>(Dh.data() + off[k - g0], T.size(t), T.size(s));
        packBlockForPart(send[params.partition->ownerOf(s)], s, t, Dts);
      }
    std::map<std::pair<i64, i64>, ColMat> far;  // (t, s) -> D_st from s's part
    unpackBlocksFromParts(ex.allToAll(send), [&](i64 t, i64 s, const Eigen::Map<const ColMat>& D) { far[{t, s}] = D; });
    for (i64 i = r0; i < r1; ++i)
      for (i64 k = dptr[i]; k < dptr[i + 1]; ++k) {
        const i64 s = dcol[k], t = lb + i;
        if (sh.ownsRow(L, s)) continue;
        const auto it = far.find({t, s});
        if (it == far.end()) throw std::logic_error("frach2::sampleDenseBlocks: a dense block from another part is missing");
        Eigen::Map<RowMat> Dts(Dh.data() + off[k - g0], T.size(t), T.size(s));
        const RowMat avg = 0.5 * (Dts + RowMat(it->second.transpose()));
        Dts = avg;
      }
  }
  Kokkos::deep_copy(Dd, Dh);
  Kokkos::fence();
}

}  // namespace detail
}  // namespace frach2

#endif
