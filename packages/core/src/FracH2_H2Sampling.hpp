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
// Then the dense near field as above.  Tested: A rebuilt from its products to 2 eps with
// the ranks of compress(A, eps), A*A, and the dense inverse of a small operator to ~eps.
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
  unsigned seed = 2718;     ///< seed of the probes and of the random samples
  // sampleH2 (adaptive bases) only:
  double eps = 1e-6;         ///< relative (Frobenius) tolerance of the bases, in (0, 1)
  int samples_per_batch = 16;  ///< Gaussian columns per column cluster and batch (>= 1)
  int max_batches = 8;       ///< at most this many batches per level (>= 1)
  int oversampling = 6;      ///< a block's sketch must have numerical rank <= samples - oversampling (>= 1)
  double kappa = 8.0;        ///< threshold constant, as CompressionParams::kappa
};

struct SamplingStats {
  std::int64_t product_columns = 0;  ///< columns multiplied by M (probes included)
  std::int64_t product_calls = 0;
  std::vector<int> colors_per_level;   ///< colours of the coupling pass per level (0: none)
  std::vector<int> columns_per_level;  ///< product columns per level
  std::vector<int> batches_per_level;  ///< sampleH2: Gaussian batches per level
  std::vector<int> max_rank_per_level; ///< sampleH2: ranks found
  std::vector<int> capped_levels;      ///< sampleH2: levels that hit max_batches with some block's
                                       ///< sketch still of full rank (bases there may miss eps)
  double norm_estimate = 0;            ///< sampleH2: ||M||_F estimate behind the threshold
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

/// Singular values of a (tall) sketch: Householder QR, then the divide-and-conquer SVD of
/// the small R (measured: Eigen's JacobiSVD on the sketches was 11 % of an inversion's time).
inline Eigen::VectorXd singularValuesOf(const Eigen::MatrixXd& Y) {
  if (Y.rows() == 0 || Y.cols() == 0) return Eigen::VectorXd();
  if (Y.rows() > Y.cols()) {
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(Y);
    const Eigen::MatrixXd R = qr.matrixQR().topRows(Y.cols()).template triangularView<Eigen::Upper>();
    return Eigen::BDCSVD<Eigen::MatrixXd>(R).singularValues();
  }
  return Eigen::BDCSVD<Eigen::MatrixXd>(Y).singularValues();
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
  void residual(const H2Matrix<Device>* X, const Eigen::MatrixXd& Om, Eigen::MatrixXd& Yh) {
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
      X->applyClusterOrder(om, xo);
      subtractColumns<typename Device::execution_space>(y, xo, nv);
    }
    Yh.resize(n_, nv);
    Kokkos::deep_copy(HostMV(Yh.data(), n_, nv), y);
  }
  /// ||M W - X W||_F / ||M W||_F for nvec Gaussian W (seeded).
  double probeError(const H2Matrix<Device>& X, int nvec, unsigned seed) {
    if (nvec <= 0) return -1;
    std::mt19937_64 gen(seed);
    std::normal_distribution<double> nd;
    Eigen::MatrixXd W(n_, nvec), MW, R;
    for (std::int64_t j = 0; j < W.cols(); ++j)
      for (std::int64_t i = 0; i < n_; ++i) W(i, j) = nd(gen);
    residual(nullptr, W, MW);
    residual(&X, W, R);
    st_.product_columns -= nvec;  // the second product repeats the first
    const double den = MW.norm();
    return den > 0 ? R.norm() / den : (R.norm() > 0 ? 1.0 : 0.0);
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
template <class Device, class Sampler>
void sampleDenseBlocks(H2Matrix<Device>& X, Sampler& S, const SamplingParams& params, SamplingStats& st) {
  using i64 = std::int64_t;
  using ColMat = Eigen::MatrixXd;
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const ClusterTree& T = X.clusterTree();
  const BlockTree& B = X.blockTree();
  const i64 N = T.numPoints();
  const i64 lb = ClusterTree::levelBegin(T.leafLevel());
  const bool sym = X.isSymmetric();
  const auto& dptr = B.denseRowPtr();
  const auto& dcol = B.denseCol();
  const i64 nleaves = T.numLeaves();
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
    for (i64 s = 0; s < nleaves; ++s)
      if (color[s] >= c0 && color[s] < c1)
        for (i64 j = 0; j < T.size(lb + s); ++j) Om(T.begin(lb + s) + j, static_cast<i64>(color[s] - c0) * wmax + j) = 1.0;
    ColMat Yh;
    S.residual(&X, Om, Yh);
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
          // conditioned); a square one is occasionally near singular (measured: one block in
          // ~1,000 spoilt the whole matrix at k = 16).  The adaptivity guarantees the block's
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
