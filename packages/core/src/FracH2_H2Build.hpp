// FracH2_H2Build.hpp -- H^2 matrix by tensor Chebyshev interpolation (paper §3.2).
//
// For every cluster t (box Omega_t from the ClusterTree) a tensor grid of m^d Chebyshev
// points (first kind) is laid over the box.  Then
//   U_t  (leaf, |t| x m^d):   (U_t)_{p,i}  = L_{t,i}(x_p)              Lagrange basis at the points
//   E_c  (m^d x m^d):         (E_c)_{k,i}  = L_{parent,i}(xi_{c,k})    parent basis at child's grid
//   S_ts (m^d x m^d):         (S_ts)_{i,j} = k(xi_{t,i}, xi_{s,j})      kernel at the two grids
//   D_ts (|t| x |s|):         (D_ts)_{p,q} = k(x_p, x_q)                near field
// so that U_t = [U_t1 E_t1; U_t2 E_t2] (nested) and K_ts ~ U_t S_ts U_s^T.
// POINT NODES: a cluster with |t| <= m^d points gets its own points as its "grid" instead
// (rank |t|, detail::interpolationRanks): U_t = I for a leaf, E_c = the parent's Lagrange
// basis at the child's points (or the selection of the child's rows if the parent is a point
// node too), S_ts = k at the points.  Exact where it applies and never larger: with the
// default leaves of 64 points and m = 10 in 2D (rank 100) or m = 6 in 3D (rank 216), the
// leaf level's couplings shrink from m^d x m^d to 64 x 64 (2D: 2.4x fewer entries; 3D: 11x,
// and the level above: 2.8x).
// A symmetric kernel (Kernel::is_symmetric == true) is evaluated once per pair of blocks
// (t,s)/(s,t), and only the block with s >= t is stored (the H2Matrix reads it transposed
// for the other; see FracH2_H2Matrix.hpp).
//
// Everything after the tree construction runs as Kokkos kernels in Device's execution
// space (kernel functor copied by value), so the same code builds on a GPU; on a Serial
// host the kernel evaluations run on all host cores (detail::forBlockRows).  Either way the
// functor's const operator() is called concurrently: it must not modify shared state.
#ifndef FRACH2_H2BUILD_HPP
#define FRACH2_H2BUILD_HPP

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <type_traits>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_Chebyshev.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_H2Params.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_KernelTraits.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {

/// Seconds spent in each phase of fillByInterpolation (fenced).
struct H2BuildTimings {
  double setup = 0, grids = 0, bases = 0, transfers = 0, couplings = 0, dense = 0;
  double total() const { return setup + grids + bases + transfers + couplings + dense; }
};

namespace detail {
/// What every interpolation of the kernel reads on Device: the Chebyshev reference nodes and
/// barycentric weights of m points, the boxes of every node (3 doubles per corner, as the tree
/// stores them) and the points in cluster order.  One upload, for the interpolation builder
/// (fillByInterpolation) and the compressed builder alike.
template <class Mem>
struct InterpolationGeometry {
  Kokkos::View<double*, Mem> nodes, weights, lo, hi, points;
};

template <class Mem>
InterpolationGeometry<Mem> uploadInterpolationGeometry(const ClusterTree& T, int m) {
  InterpolationGeometry<Mem> g;
  g.nodes = Kokkos::View<double*, Mem>("frach2::cheb_nodes", m);
  g.weights = Kokkos::View<double*, Mem>("frach2::cheb_weights", m);
  {
    auto nh = Kokkos::create_mirror_view(g.nodes);
    auto wh = Kokkos::create_mirror_view(g.weights);
    for (int k = 0; k < m; ++k) {
      nh(k) = cheb::node(k, m);
      wh(k) = cheb::weight(k, m);
    }
    Kokkos::deep_copy(g.nodes, nh);
    Kokkos::deep_copy(g.weights, wh);
  }
  const std::int64_t nn = T.numNodes();
  g.lo = Kokkos::View<double*, Mem>("frach2::box_lo", nn * 3);
  g.hi = Kokkos::View<double*, Mem>("frach2::box_hi", nn * 3);
  {
    auto loh = Kokkos::create_mirror_view(g.lo);
    auto hih = Kokkos::create_mirror_view(g.hi);
    for (std::int64_t i = 0; i < nn * 3; ++i) {
      loh(i) = T.boxLoArray()[i];
      hih(i) = T.boxHiArray()[i];
    }
    Kokkos::deep_copy(g.lo, loh);
    Kokkos::deep_copy(g.hi, hih);
  }
  g.points = Kokkos::View<double*, Mem>("frach2::points", T.numPoints() * T.dim());
  {
    Kokkos::View<const double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> xh(
        T.clusterCoords().data(), T.clusterCoords().size());
    Kokkos::deep_copy(g.points, xh);
  }
  return g;
}

inline double wallSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// The dense layout of a new matrix built from `Kernel` on (T, B): congruent blocks shared
/// when allowed and the kernel is translation-invariant (else the plain layout).
template <class Kernel>
std::vector<std::int64_t> denseLayoutFor(const Kernel& kernel, const ClusterTree& T, const BlockTree& B,
                                         bool share_congruent) {
  constexpr bool sym = kernel_is_symmetric<Kernel>::value;
  if (share_congruent && kernelIsTranslationInvariant(kernel))
    return congruentDenseBlockOffsets(T, B, sym);
  return denseBlockOffsets(T, B, sym);
}

/// The ranks of the interpolation H2 matrix on T with m points per dimension: m^d, or |t|
/// for a point node (|t| <= m^d: its points are its grid; see the top of the file).
inline std::vector<int> interpolationRanks(const ClusterTree& T, int m) {
  const double r = std::pow(double(m), T.dim());
  std::vector<int> ranks(T.numNodes());
  for (std::int64_t t = 0; t < T.numNodes(); ++t)
    ranks[t] = double(T.size(t)) <= r ? static_cast<int>(T.size(t)) : static_cast<int>(std::min(r, double(INT_MAX)));
  return ranks;
}

inline void checkChebPoints(int m) {
  if (m < 1) {
    std::ostringstream os;
    os << "frach2::buildH2Matrix: \"Chebyshev points per dimension\" m = " << m
       << ", expected an integer >= 1";
    throw std::invalid_argument(os.str());
  }
}

// Blocks with storage of their own ("primary"; symmetric: (t, s) with s >= t) and their
// block rows t.
struct PrimaryBlocks {
  std::vector<std::int64_t> block, row;
};
inline PrimaryBlocks primaryBlocks(const std::vector<std::int64_t>& ptr,
                                   const std::vector<std::int64_t>& col, std::int64_t row0,
                                   bool symmetric) {
  PrimaryBlocks P;
  for (std::int64_t i = 0; i + 1 < static_cast<std::int64_t>(ptr.size()); ++i)
    for (std::int64_t b = ptr[i]; b < ptr[i + 1]; ++b) {
      if (symmetric && col[b] < row0 + i) continue;  // shares the storage of (s, t)
      P.block.push_back(b);
      P.row.push_back(row0 + i);
    }
  return P;
}
template <class Exec>
struct is_serial : std::false_type {};
#if defined(KOKKOS_ENABLE_SERIAL)
template <>
struct is_serial<Kokkos::Serial> : std::true_type {};
#endif

/// body(q, a) for every block q < nblocks and row a < rows(q): the kernel evaluations of
/// the construction (most of its time).  On a Serial host the blocks are spread over
/// hostThreads() std::threads (Debian's Kokkos has only the Serial backend, which would use
/// one core); elsewhere one team per block, rows over its threads.  The kernel functor is
/// called concurrently either way, as any Kokkos backend does.
template <class Exec, class Rows, class Body>
void forBlockRows(const char* label, std::int64_t nblocks, const Rows& rows, const Body& body) {
  if (is_serial<Exec>::value) {  // (not if constexpr: nvcc's extended lambdas, below)
    Kokkos::Profiling::pushRegion(label);  // (profiling tools still see the phase)
    hostParallelFor(0, nblocks, [&](const std::int64_t q) {
      const int n = rows(q);
      for (int a = 0; a < n; ++a) body(q, a);
    });
    Kokkos::Profiling::popRegion();
    return;
  }
  using team_policy = Kokkos::TeamPolicy<Exec>;
  Kokkos::parallel_for(
      label, team_policy(nblocks, Kokkos::AUTO), KOKKOS_LAMBDA(const typename team_policy::member_type& team) {
        const std::int64_t q = team.league_rank();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rows(q)), [&](const int a) { body(q, a); });
      });
}

/// D[offs[q] + p |s| + j] = k(x_p of t, x_j of s) for the blocks (t, s) = (rows[q], cols[q]):
/// one team per block (|t| x |s| row-major at offs[q]).  X: the points in cluster order,
/// point-major; nbeg/nend: the node ranges.
template <class Exec, class Mem, class Kernel>
void fillDenseBlockList(const Kernel& kernel, int d, const std::vector<std::int64_t>& rows,
                        const std::vector<std::int64_t>& cols, const std::vector<std::int64_t>& offs,
                        const Kokkos::View<double*, Mem>& X, const Kokkos::View<std::int64_t*, Mem>& nbeg,
                        const Kokkos::View<std::int64_t*, Mem>& nend, const Kokkos::View<double*, Mem>& D) {
  using i64 = std::int64_t;
  if (rows.empty()) return;
  auto pr = toDevice<Mem>(rows, "frach2::dense_stored_row");
  auto pc = toDevice<Mem>(cols, "frach2::dense_stored_col");
  auto po = toDevice<Mem>(offs, "frach2::dense_stored_offset");
  forBlockRows<Exec>(
      "frach2::build_dense", static_cast<i64>(rows.size()),
      KOKKOS_LAMBDA(const i64 q) { return static_cast<int>(nend(pr(q)) - nbeg(pr(q))); },
      KOKKOS_LAMBDA(const i64 q, const int p) {
        const i64 t = pr(q), s = pc(q);
        const i64 bs = nbeg(s);
        const int ns = static_cast<int>(nend(s) - bs);
        const double* xp = &X((nbeg(t) + p) * d);
        double* row = &D(po(q) + static_cast<i64>(p) * ns);
        for (int j = 0; j < ns; ++j) row[j] = kernel(xp, &X((bs + j) * d));
      });
}

/// Kernel values of the dense near field into D, laid out by `off` (denseBlockOffsets(T, B,
/// pairs_once) or congruentDenseBlockOffsets): one team per block with storage of its own;
/// with pairs_once only blocks (t, s) with s >= t have storage (the rest read it
/// transposed), and a block whose offset an earlier one holds (congruent) is not evaluated
/// again.  X: the points in cluster order, point-major; nbeg/nend: the node ranges.
template <class Exec, class Mem, class Kernel>
void fillDenseBlocks(const Kernel& kernel, const ClusterTree& T, const BlockTree& B, bool pairs_once,
                       const std::vector<std::int64_t>& off, const Kokkos::View<double*, Mem>& X,
                       const Kokkos::View<std::int64_t*, Mem>& nbeg, const Kokkos::View<std::int64_t*, Mem>& nend,
                       const Kokkos::View<double*, Mem>& D) {
  using i64 = std::int64_t;
  if (B.numDense() == 0) return;
  const auto& ptr = B.denseRowPtr();
  const auto& col = B.denseCol();
  const i64 lb = ClusterTree::levelBegin(T.leafLevel());
  std::vector<i64> rows, cols, offs;  // the blocks with storage of their own
  std::unordered_set<i64> filled;  // offsets already claimed
  for (i64 i = 0; i + 1 < static_cast<i64>(ptr.size()); ++i)
    for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
      if (pairs_once && col[b] < lb + i) continue;
      if (!filled.insert(off[b]).second) continue;
      rows.push_back(lb + i);
      cols.push_back(col[b]);
      offs.push_back(off[b]);
    }
  fillDenseBlockList<Exec, Mem>(kernel, T.dim(), rows, cols, offs, X, nbeg, nend, D);
}

/// ||K_near||_F^2 over ALL dense blocks of storage D laid out by `off` as in fillDenseBlocks:
/// each stored block counts once per block that reads it (a symmetric pair twice, a block
/// shared by congruent ones once for each).  [leaf_begin, leaf_end) (node ids; default all
/// leaves): only those block rows, `off` then over their CSR entries (a part of a distributed
/// matrix: the sum over the parts is the whole one's).
template <class Exec, class Mem>
double denseNormSquared(const ClusterTree& T, const BlockTree& B, const std::vector<std::int64_t>& off,
                        const Kokkos::View<double*, Mem>& D, std::int64_t leaf_begin = -1,
                        std::int64_t leaf_end = -1) {
  using i64 = std::int64_t;
  if (B.numDense() == 0) return 0.0;
  const auto& ptr = B.denseRowPtr();
  const auto& col = B.denseCol();
  const i64 lb = ClusterTree::levelBegin(T.leafLevel());
  const i64 i0 = leaf_begin < 0 ? 0 : leaf_begin - lb;
  const i64 i1 = leaf_end < 0 ? static_cast<i64>(ptr.size()) - 1 : leaf_end - lb;
  const i64 g0 = ptr[i0];
  std::unordered_map<i64, i64> slot;  // storage offset -> index into the lists below
  std::vector<i64> so, sz;             // each distinct storage block: offset, size
  std::vector<i64> w;                  // ... and the number of blocks reading it
  for (i64 i = i0; i < i1; ++i)
    for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
      auto it = slot.emplace(off[b - g0], static_cast<i64>(so.size()));
      if (it.second) {
        so.push_back(off[b - g0]);
        sz.push_back(T.size(lb + i) * T.size(col[b]));
        w.push_back(0);
      }
      w[it.first->second] += 1;
    }
  auto po = toDevice<Mem>(so, "frach2::dense_norm_offset");
  auto ps = toDevice<Mem>(sz, "frach2::dense_norm_size");
  auto pw = toDevice<Mem>(w, "frach2::dense_norm_weight");
  double all = 0.0;
  Kokkos::parallel_reduce(
      "frach2::dense_norm", Kokkos::RangePolicy<Exec>(0, static_cast<i64>(so.size())),
      KOKKOS_LAMBDA(const i64 q, double& acc) {
        double a = 0.0;
        for (i64 k = 0; k < ps(q); ++k) a += D(po(q) + k) * D(po(q) + k);
        acc += static_cast<double>(pw(q)) * a;
      },
      all);
  return all;
}

}  // namespace detail

/// Fill the storage of `A` (allocated on its trees with detail::interpolationRanks(T, m)) by
/// Chebyshev interpolation of `kernel`.  A part of a distributed matrix (A.share()) gets only
/// its rows' values: its leaves' bases, its transfers, the couplings of its block rows and the
/// dense blocks of `part_dense` (partDenseLayout of its share; required for a part).
template <class Device, class Kernel>
void fillByInterpolation(H2Matrix<Device>& A, const Kernel& kernel, int m,
                         H2BuildTimings* timings = nullptr, const PartDenseLayout* part_dense = nullptr) {
  H2BuildTimings tm;
  double tick = detail::wallSeconds();
  auto lap = [&](double& slot) {
    Kokkos::fence();
    const double t = detail::wallSeconds();
    slot += t - tick;
    tick = t;
  };
  using exec = typename H2Matrix<Device>::execution_space;
  using mem = typename H2Matrix<Device>::memory_space;
  using team_policy = Kokkos::TeamPolicy<exec>;
  using member_type = typename team_policy::member_type;
  using index_type = std::int64_t;
  constexpr bool symmetric = detail::kernel_is_symmetric<Kernel>::value;

  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  const int d = T.dim();
  const int L = T.leafLevel();
  const index_type nn = T.numNodes();

  const auto geometry = detail::uploadInterpolationGeometry<mem>(T, m);
  // (plain Views for the kernels' captures)
  const auto nodes = geometry.nodes, weights = geometry.weights, lo = geometry.lo, hi = geometry.hi;
  const auto X = geometry.points;
  auto rank = A.rank();
  auto hoff = A.hatOffset();
  auto nbeg = A.nodeBegin();
  auto nend = A.nodeEnd();
  const TreeShare& sh = A.share();
  if (!sh.whole() && part_dense == nullptr)
    throw std::logic_error("frach2::fillByInterpolation: a part needs its dense layout");
  if (A.rankHost() != detail::interpolationRanks(T, m))
    throw std::logic_error("frach2::fillByInterpolation: the matrix's ranks are not detail::interpolationRanks(T, m)");
  // A point node (its own points as its grid) has rank |t| <= m^d; every other node rank m^d.
  const index_type full_rank = static_cast<index_type>(std::llround(std::pow(double(m), d)));

  lap(tm.setup);
  // Chebyshev grids of all nodes.
  Kokkos::View<double*, mem> G(Kokkos::view_alloc("frach2::cheb_grids", Kokkos::WithoutInitializing),
                               A.hatSize() * d);
  Kokkos::parallel_for(
      "frach2::build_grids", team_policy(nn, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
        const index_type t = team.league_rank();
        const index_type o = hoff(t);
        const bool pt = (nend(t) - nbeg(t) <= full_rank);
        const index_type b = nbeg(t);
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rank(t)), [&](const int k) {
          if (pt)
            for (int q = 0; q < d; ++q) G((o + k) * d + q) = X((b + k) * d + q);
          else
            cheb::tensorNode(k, d, m, nodes.data(), &lo(3 * t), &hi(3 * t), &G((o + k) * d));
        });
      });

  lap(tm.grids);
  // Leaf bases.
  {
    auto U = A.basis();
    auto uoff = A.basisOffset();
    const index_type lb = sh.row_begin[L];
    Kokkos::parallel_for(
        "frach2::build_bases", team_policy(sh.numRows(L), Kokkos::AUTO),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type i = team.league_rank();
          const index_type t = lb + i;
          const index_type b = nbeg(t);
          const int n = static_cast<int>(nend(t) - b);
          const int r = rank(t);
          const bool pt = (nend(t) - nbeg(t) <= full_rank);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, n), [&](const int p) {
            double* row = &U(uoff(i) + static_cast<index_type>(p) * r);
            if (pt) {  // U_t = I
              for (int k = 0; k < r; ++k) row[k] = k == p ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&X((b + p) * d), d, &lo(3 * t), &hi(3 * t), xi);
            cheb::allTensorLagrange(xi, d, m, nodes.data(), weights.data(), row, r);
          });
        });
  }
  lap(tm.bases);
  // Transfers.
  for (int l = 1; l <= L; ++l) {
    auto E = A.transfer(l);
    auto eoff = A.transferOffset(l);
    const index_type b0 = sh.transfer_begin[l];
    Kokkos::parallel_for(
        "frach2::build_transfers", team_policy(sh.transfer_end[l] - sh.transfer_begin[l], Kokkos::AUTO),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type c = b0 + team.league_rank();
          const index_type p = (c - 1) / 2;
          const int rc = rank(c), rp = rank(p);
          const index_type oc = hoff(c);
          const bool parent_pt = (nend(p) - nbeg(p) <= full_rank);
          const index_type shift = nbeg(c) - nbeg(p);  // the child's rows within the parent's
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rc), [&](const int k) {
            double* row = &E(eoff(team.league_rank()) + static_cast<index_type>(k) * rp);
            if (parent_pt) {  // both point nodes: U_p restricted to c is the selection of c's rows
              for (int j = 0; j < rp; ++j) row[j] = j == shift + k ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&G((oc + k) * d), d, &lo(3 * p), &hi(3 * p), xi);
            cheb::allTensorLagrange(xi, d, m, nodes.data(), weights.data(), row, rp);
          });
        });
  }
  lap(tm.transfers);
  // Couplings.
  for (int l = 0; l <= L; ++l) {
    if (B.numCoupling(l) == 0) continue;
    // The blocks with storage of their own: of the whole, or of the part's rows (its CSR, from
    // the first block of its first row; a symmetric pair of two of its rows stored once).
    detail::PrimaryBlocks P;
    if (sh.whole()) {
      P = detail::primaryBlocks(B.couplingRowPtr(l), B.couplingCol(l), ClusterTree::levelBegin(l), symmetric);
    } else {
      const auto& ptr = B.couplingRowPtr(l);
      const auto& col = B.couplingCol(l);
      const index_type lv = ClusterTree::levelBegin(l);
      const index_type gfirst = ptr[sh.row_begin[l] - lv];
      for (index_type t = sh.row_begin[l]; t < sh.row_end[l]; ++t)
        for (index_type g = ptr[t - lv]; g < ptr[t - lv + 1]; ++g) {
          const index_type s = col[g];
          if (symmetric && sh.ownsRow(l, s) && s < t) continue;  // the partner's storage
          P.block.push_back(g - gfirst);
          P.row.push_back(t);
        }
      if (P.block.empty()) continue;
    }
    auto pb = detail::toDevice<mem>(P.block, "frach2::prim_block");
    auto pr = detail::toDevice<mem>(P.row, "frach2::prim_row");
    auto S = A.coupling(l);
    auto off = A.couplingOffset(l);
    auto col = A.couplingCol(l);
    // Symmetric: only (t, s) with s >= t has storage (the mirror shares it).
    detail::forBlockRows<exec>(
        "frach2::build_couplings", static_cast<index_type>(P.block.size()),
        KOKKOS_LAMBDA(const index_type q) { return rank(pr(q)); },
        KOKKOS_LAMBDA(const index_type q, const int a) {
          const index_type b = pb(q), s = col(b);
          const int rs = rank(s);
          const index_type os = hoff(s);
          const double* xa = &G((hoff(pr(q)) + a) * d);
          double* row = &S(off(b) + static_cast<index_type>(a) * rs);
          for (int j = 0; j < rs; ++j) row[j] = kernel(xa, &G((os + j) * d));
        });
  }
  lap(tm.couplings);
  // Dense near field (symmetric kernels: each pair once; a part: one block per run of its storage).
  if (sh.whole()) {
    detail::fillDenseBlocks<exec, mem>(kernel, T, B, symmetric, A.denseOffsetHost(), X, nbeg, nend, A.dense());
  } else {
    std::vector<index_type> rows, cols, offs;
    for (const auto& run : part_dense->runs) {
      rows.push_back(run.row);
      cols.push_back(run.col);
      offs.push_back(run.at);
    }
    detail::fillDenseBlockList<exec, mem>(kernel, d, rows, cols, offs, X, nbeg, nend, A.dense());
  }
  lap(tm.dense);
  if (isDeviceOnlyMemory<mem>()) checkDeviceErrors("frach2::buildH2Matrix (the interpolation's kernels)");
  if (timings) *timings = tm;
}

/// Build on given trees (e.g. shared with other matrices of the same problem).
template <class Device, class Kernel>
H2Matrix<Device> buildH2Matrix(std::shared_ptr<const ClusterTree> tree,
                               std::shared_ptr<const BlockTree> blocks, const Kernel& kernel,
                               int cheb_points, H2BuildTimings* timings = nullptr,
                               bool share_congruent_dense = true) {
  detail::checkChebPoints(cheb_points);
  if (!tree || !blocks) throw std::invalid_argument("frach2::buildH2Matrix: null tree");
  if (kernel.dim() != tree->dim()) {
    std::ostringstream os;
    os << "frach2::buildH2Matrix: kernel dimension " << kernel.dim()
       << " does not match the points' dimension, expected " << tree->dim();
    throw std::invalid_argument(os.str());
  }
  const double r = std::pow(double(cheb_points), tree->dim());
  // (no rank can exceed the number of points: a larger m^d only makes more point nodes)
  const std::vector<int> ranks = detail::interpolationRanks(*tree, cheb_points);
  const std::vector<double> rd(ranks.begin(), ranks.end());
  std::ostringstream what;
  what << "\"Chebyshev points per dimension\" m = " << cheb_points << " (rank " << r << ")";
  checkH2MemoryFits(estimateH2Memory(*tree, *blocks, rd, detail::kernel_is_symmetric<Kernel>::value), what.str(),
                    isDeviceOnlyMemory<typename Device::memory_space>());
  // Every entry is written by fillByInterpolation: skip the zero fill (a pass over all of
  // the matrix's memory for nothing).
  const double t0 = detail::wallSeconds();
  H2Matrix<Device> A(tree, blocks, ranks, detail::kernel_is_symmetric<Kernel>::value, cheb_points,
                     /*zero_fill=*/false, detail::denseLayoutFor(kernel, *tree, *blocks, share_congruent_dense));
  const double t_alloc = detail::wallSeconds() - t0;
  fillByInterpolation(A, kernel, cheb_points, timings);
  if (timings) timings->setup += t_alloc;  // offsets + (lazy) allocation
  requireFiniteValues(A, "the kernel");
  return A;
}

namespace detail {
/// The cluster and block trees of H2Params on the points (checks m and eta; `who` names the
/// caller in the errors).
inline std::pair<std::shared_ptr<const ClusterTree>, std::shared_ptr<const BlockTree>> treesFor(
    const double* coords, std::int64_t n, int dim, const H2Params& params, const char* who) {
  checkChebPoints(params.cheb_points);
  if (!(params.eta > 0.0) || !std::isfinite(params.eta)) {
    std::ostringstream os;
    os << who << ": \"Eta\" = " << params.eta << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  ClusterTreeParams tp;
  tp.leaf_size = params.leaf_size;
  BlockTreeParams bp;
  bp.eta = params.eta;
  bp.admissibility = params.admissibility;
  bp.min_gap = params.min_gap;
  auto tree = std::make_shared<const ClusterTree>(coords, n, dim, tp);
  auto blocks = std::make_shared<const BlockTree>(*tree, bp);
  return {tree, blocks};
}
}  // namespace detail

/// Build from n points of dimension dim, point-major coords[i*dim + k], in input order.
template <class Device, class Kernel>
H2Matrix<Device> buildH2Matrix(const double* coords, std::int64_t n, int dim,
                               const Kernel& kernel, const H2Params& params = {}) {
  const auto trees = detail::treesFor(coords, n, dim, params, "frach2::buildH2Matrix");
  return buildH2Matrix<Device>(trees.first, trees.second, kernel, params.cheb_points, nullptr,
                               params.share_congruent_dense);
}

/// Part `part` of `parts` of the interpolation H2 matrix of buildH2Matrix(coords, n, dim, kernel,
/// params), built without the whole: the same tree and split on every part (partitionTree), and
/// only the part's values (the block rows of its subtrees and the shared levels above the split,
/// as sliceH2Matrix would cut them from the whole).  Errors: those of buildH2Matrix, parts not in
/// [1, number of leaves], part not in [0, parts).
template <class Device, class Kernel>
H2Matrix<Device> buildH2MatrixPart(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                   const H2Params& params, int parts, int part) {
  const auto trees = detail::treesFor(coords, n, dim, params, "frach2::buildH2MatrixPart");
  const auto& tree = trees.first;
  const auto& blocks = trees.second;
  if (kernel.dim() != tree->dim()) {
    std::ostringstream os;
    os << "frach2::buildH2MatrixPart: kernel dimension " << kernel.dim()
       << " does not match the points' dimension, expected " << tree->dim();
    throw std::invalid_argument(os.str());
  }
  const TreePartition partition = partitionTree(*tree, parts);  // (more parts than leaves: its error)
  const TreeShare sh = shareOf(*tree, partition, part);
  const double r = std::pow(double(params.cheb_points), tree->dim());
  const std::vector<int> ranks = detail::interpolationRanks(*tree, params.cheb_points);
  {  // the part's share of the whole's estimate (1 / parts of it: balanced parts), before any allocation
    H2MemoryEstimate est = estimateH2Memory(*tree, *blocks, std::vector<double>(ranks.begin(), ranks.end()),
                                            detail::kernel_is_symmetric<Kernel>::value);
    for (double* f : {&est.dense, &est.basis, &est.transfer, &est.coupling, &est.workspace}) *f /= parts;
    std::ostringstream what;
    what << "\"Chebyshev points per dimension\" m = " << params.cheb_points << " (rank " << r << ", part " << part
         << " of " << parts << ")";
    checkH2MemoryFits(est, what.str(), isDeviceOnlyMemory<typename Device::memory_space>());
  }
  constexpr bool symmetric = detail::kernel_is_symmetric<Kernel>::value;
  const PartDenseLayout layout = partDenseLayout(
      *tree, *blocks, sh, detail::denseLayoutFor(kernel, *tree, *blocks, params.share_congruent_dense), symmetric);
  H2Matrix<Device> A(tree, blocks, ranks, symmetric, params.cheb_points, /*zero_fill=*/false, layout.offsets, sh);
  fillByInterpolation(A, kernel, params.cheb_points, nullptr, &layout);
  requireFiniteValues(A, "the kernel");
  return A;
}

/// Build from an N x d host View of points (LayoutRight), in input order.
template <class Device, class Kernel>
H2Matrix<Device> buildH2Matrix(
    Kokkos::View<const double**, Kokkos::LayoutRight, Kokkos::HostSpace> points,
    const Kernel& kernel, const H2Params& params = {}) {
  return buildH2Matrix<Device>(points.data(), static_cast<std::int64_t>(points.extent(0)),
                               static_cast<int>(points.extent(1)), kernel, params);
}

}  // namespace frach2

#endif
