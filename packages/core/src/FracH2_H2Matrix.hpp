// FracH2_H2Matrix.hpp -- H^2 matrix storage on a Kokkos device and its apply (paper §3.1, §3.4).
//
// The matrix represented is K_ij = k(x_i, x_j) over the points of a ClusterTree, with the
// block structure of a BlockTree:
//   K = sum_dense-blocks D_ts  +  sum_levels sum_coupling-blocks U_t S_ts V_s^T.
// Row and column bases are the same (V = U, stored once): with interpolation the bases
// only depend on the cluster, whatever the kernel; a symmetric kernel additionally has
// S_st = S_ts^T and D_st = D_ts^T, and both are stored ONCE per pair (issue 4 item 4): block
// (t, s) with s < t is the storage of (s, t) read transposed.  The apply reads every stored
// block ONCE and needs no atomics: the row team of s, with the block (s, t) in cache, adds
// S x^_t to its own rows and writes S^T x^_s into a small per-pair slot of the buffer w_
// (rank(t) or |t| values per vector); a gather phase then adds each slot to row t
// (detail::addBlockProduct does both products; on the host, for fewer than 8 vectors,
// detail::blockProduct1 does both in one prefetching pass over the block).
//
// Storage (all in Device's memory space, flat Views, 64-bit offsets):
//   rank(t)                  rank of node t (per node: compression will make it vary)
//   hatOffset(t)             offset of node t's coefficients in the x^/y^ work arrays
//   basis, basisOffset(i)    leaf i's U_t, |t| x rank(t), row-major (point-major)
//   per level l >= 1:
//     transfer(l), transferOffset(l)(i)   E_t of node t = levelBegin(l)+i, rank(t) x rank(parent)
//   per level l:
//     coupling(l)             all coupling blocks of level l, block b at couplingOffset(l)(b),
//                             rank(t) x rank(s) row-major; rows in CSR couplingRowPtr(l)
//                             over the nodes of the level, columns couplingCol(l) (node ids).
//                             Symmetric: (t, s) with s < t shares the storage of (s, t),
//                             as the dense blocks below
//   dense, denseOffset(b)     near-field blocks |t| x |s| row-major, CSR denseRowPtr over
//                             the leaves, columns denseCol (node ids).  Symmetric: block
//                             b = (t, s) with s < t has no storage of its own,
//                             denseOffset(b) is that of (s, t) (|s| x |t|, read transposed);
//                             denseOffset(numDense) = the stored size (denseBlockOffsets)
//
// Apply (Y = beta Y + alpha K X), phases, each a Kokkos TeamPolicy with one team per
// output node, so no two teams write the same entries (no atomics):
//   1 leaf upsweep     x^_t = U_t^T x_t
//   2 transfer upsweep x^_t = sum_c E_c^T x^_c           (levels L-1 .. top)
//   3 coupling         y^_t = sum_s S_ts x^_s            (one team per block row)
//   4 downsweep        y^_c += E_c y^_parent             (levels top+1 .. L)
//   5 leaves           z_t = U_t y^_t + sum_s D_ts x_s   (one team per leaf row)
//   6 combine          Y = beta Y + alpha z  (beta == 0 overwrites: NaN in Y is dropped)
// "top" is the coarsest level holding a coupling block; levels above it are skipped.
//
// BUILDERS: interpolation (FracH2_H2Build.hpp), compression (FracH2_H2Compress.hpp) and
// sampling from products (FracH2_H2Sampling.hpp) all construct an H2Matrix on given trees
// and per-node ranks (constructor below) and fill its Views; the type is not templated on
// the kernel for this reason.  apply() reuses per-object work arrays: it is not
// re-entrant, and shallow copies share them.
// STILL TO COME: the distributed (MPI) tree -- split at a level into subtrees per rank;
// each rank owns block rows (the per-level CSR is row-distributed already) and needs the x^
// of remote column clusters (one exchange per level) and a halo of x for the dense blocks.
#ifndef FRACH2_H2MATRIX_HPP
#define FRACH2_H2MATRIX_HPP

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_H2Stats.hpp"
#include "FracH2_Memory.hpp"

namespace frach2 {

/// Estimated bytes of an H2 matrix on given trees and ranks (computed in floating point
/// so absurd ranks do not overflow).  Includes the apply work arrays for one vector.
struct H2MemoryEstimate {
  double dense = 0, basis = 0, transfer = 0, coupling = 0, index = 0, workspace = 0;
  double total() const { return dense + basis + transfer + coupling + index + workspace; }
};
H2MemoryEstimate estimateH2Memory(const ClusterTree& tree, const BlockTree& blocks,
                                  const std::vector<double>& rank_per_node, bool symmetric);

/// Storage offset of every block of a block-row CSR (ptr over rows row0, row0+1, ...,
/// node ids in col), in CSR order, plus the total stored size as the last entry; block
/// (t, s) holds size(t, s) values.  pairs_once (symmetric kernels): block (t, s) with
/// s < t shares the storage of (s, t) -- see the layout above.
std::vector<std::int64_t> pairedBlockOffsets(const std::vector<std::int64_t>& ptr,
                                             const std::vector<std::int64_t>& col, std::int64_t row0,
                                             bool pairs_once,
                                             const std::function<std::int64_t(std::int64_t, std::int64_t)>& size);
/// Slots of the single-read apply (see H2Matrix::cpl_wslot_): for a symmetric CSR, the
/// stored entry (t, s), s > t, gets a slot of colsize(s) values, its mirror (s, t) the same
/// slot; every other entry -1.  Returns the slots and their total length (last entry).
std::vector<std::int64_t> pairSlots(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                    std::int64_t row0, bool pairs_once,
                                    const std::function<std::int64_t(std::int64_t)>& colsize);
/// pairedBlockOffsets of the dense near field (|t| x |s| blocks).
std::vector<std::int64_t> denseBlockOffsets(const ClusterTree& tree, const BlockTree& blocks,
                                            bool pairs_once);

/// Throws std::invalid_argument naming `parameter` if the estimate exceeds the host's
/// MemAvailable (when that can be read).
void checkH2MemoryFits(const H2MemoryEstimate& est, const std::string& parameter);

template <class Device>
class H2Matrix {
 public:
  using execution_space = typename Device::execution_space;
  using memory_space = typename Device::memory_space;
  using device_type = Kokkos::Device<execution_space, memory_space>;
  using index_type = std::int64_t;
  using values_type = Kokkos::View<double*, memory_space>;
  using offsets_type = Kokkos::View<index_type*, memory_space>;
  using ranks_type = Kokkos::View<int*, memory_space>;
  using multivector_type = Kokkos::View<double**, Kokkos::LayoutLeft, memory_space>;
  using const_multivector_type = Kokkos::View<const double**, Kokkos::LayoutLeft, memory_space>;
  using team_policy = Kokkos::TeamPolicy<execution_space>;
  using member_type = typename team_policy::member_type;

  H2Matrix() = default;

  /// Allocate storage for the given trees and per-node ranks (zero-filled unless
  /// zero_fill is false: then the builder must write every entry).  Builders
  /// (interpolation, later compression and sampling) fill the Views.
  H2Matrix(std::shared_ptr<const ClusterTree> tree, std::shared_ptr<const BlockTree> blocks,
           const std::vector<int>& rank_per_node, bool symmetric, int cheb_points = 0,
           bool zero_fill = true);

  index_type numRows() const { return tree_ ? tree_->numPoints() : 0; }
  index_type numCols() const { return numRows(); }
  int dim() const { return tree_ ? tree_->dim() : 0; }
  bool isSymmetric() const { return symmetric_; }
  int chebPoints() const { return cheb_points_; }
  const ClusterTree& clusterTree() const { return *tree_; }
  const BlockTree& blockTree() const { return *blocks_; }
  std::shared_ptr<const ClusterTree> clusterTreePtr() const { return tree_; }
  std::shared_ptr<const BlockTree> blockTreePtr() const { return blocks_; }

  /// Y = beta*Y + alpha*K*X, X and Y (N x nv) in the INPUT point order.  beta == 0
  /// overwrites Y (NaN/Inf in Y do not propagate); alpha == 0 does not read X.
  /// X and Y may be the same View.  Not safe to call concurrently on one object
  /// (it reuses internal work arrays).
  void apply(const const_multivector_type& X, const multivector_type& Y, double alpha = 1.0,
             double beta = 0.0) const;
  /// Same, X and Y in CLUSTER order (position c = tree.perm()[c] in input order).
  void applyClusterOrder(const const_multivector_type& X, const multivector_type& Y,
                         double alpha = 1.0, double beta = 0.0) const;

  H2MemoryStats memoryStats() const;
  H2Structure structure() const;

  // ---- storage access (for builders; see the layout above) ----
  ranks_type rank() const { return rank_; }
  offsets_type hatOffset() const { return hat_off_; }
  index_type hatSize() const { return hat_size_; }
  offsets_type nodeBegin() const { return node_begin_; }
  offsets_type nodeEnd() const { return node_end_; }
  offsets_type perm() const { return perm_; }
  values_type basis() const { return basis_; }
  offsets_type basisOffset() const { return basis_off_; }
  values_type transfer(int l) const { return transfer_[l]; }
  offsets_type transferOffset(int l) const { return transfer_off_[l]; }
  values_type coupling(int l) const { return coupling_[l]; }
  offsets_type couplingOffset(int l) const { return cpl_off_[l]; }
  offsets_type couplingRowPtr(int l) const { return cpl_ptr_[l]; }
  offsets_type couplingCol(int l) const { return cpl_col_[l]; }
  values_type dense() const { return dense_; }
  offsets_type denseOffset() const { return dense_off_; }
  offsets_type denseRowPtr() const { return dense_ptr_; }
  offsets_type denseCol() const { return dense_col_; }
  /// Host copies of the per-block data offsets (for builders).
  const std::vector<index_type>& couplingOffsetHost(int l) const { return cpl_off_h_[l]; }
  const std::vector<index_type>& denseOffsetHost() const { return dense_off_h_; }
  const std::vector<int>& rankHost() const { return rank_h_; }
  /// Coarsest level with coupling blocks, -1 if there are none.
  int topCouplingLevel() const { return top_; }

  /// Z = K X in cluster order (the core of the apply; Z is overwritten).  Public only
  /// because CUDA extended lambdas may not live in private member functions.
  void multiplyClusterOrder(const const_multivector_type& Xc, const multivector_type& Z) const;
  void combine(const multivector_type& Z, const multivector_type& Y, double alpha, double beta,
               bool permute) const;

 private:
  void ensureWorkspace(int nv) const;
  void checkShapes(const const_multivector_type& X, const multivector_type& Y) const;

  std::shared_ptr<const ClusterTree> tree_;
  std::shared_ptr<const BlockTree> blocks_;
  bool symmetric_ = true;
  int cheb_points_ = 0;
  int num_levels_ = 0;
  int top_ = -1;
  index_type hat_size_ = 0;
  index_type max_rank_ = 0, max_leaf_ = 0;
  std::vector<int> rank_h_;
  ranks_type rank_;
  offsets_type hat_off_, node_begin_, node_end_, perm_;
  values_type basis_;
  offsets_type basis_off_;
  std::vector<values_type> transfer_, coupling_;
  std::vector<offsets_type> transfer_off_, cpl_off_, cpl_ptr_, cpl_col_;
  std::vector<std::vector<index_type>> cpl_off_h_;
  values_type dense_;
  offsets_type dense_off_, dense_ptr_, dense_col_;
  std::vector<index_type> dense_off_h_;
  // Single-read apply of symmetric pairs: per CSR entry the offset of its slot in the
  // pair buffer w_ (stored off-diagonal entry: where it writes M^T x_t for the other row;
  // mirror entry: where it reads that; -1 otherwise), and the slots' total length.
  std::vector<offsets_type> cpl_wslot_;
  std::vector<index_type> cpl_wsize_;
  offsets_type dense_wslot_;
  index_type dense_wsize_ = 0, max_wsize_ = 0;
  // apply work arrays (capacity grows with the number of vectors)
  mutable multivector_type xhat_, yhat_, xc_, z_, w_;
};

// =====================================================================================
// Implementation
// =====================================================================================

namespace detail {
/// Dot product with 8 independent partial sums: no long dependency chain (the compiler
/// may not reassociate a plain reduction), so the host apply is bandwidth- not
/// latency-bound.
KOKKOS_INLINE_FUNCTION double dot8(const double* a, const double* b, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, s5 = 0, s6 = 0, s7 = 0;
  int j = 0;
  for (; j + 8 <= n; j += 8) {
    s0 += a[j] * b[j];
    s1 += a[j + 1] * b[j + 1];
    s2 += a[j + 2] * b[j + 2];
    s3 += a[j + 3] * b[j + 3];
    s4 += a[j + 4] * b[j + 4];
    s5 += a[j + 5] * b[j + 5];
    s6 += a[j + 6] * b[j + 6];
    s7 += a[j + 7] * b[j + 7];
  }
  for (; j < n; ++j) s0 += a[j] * b[j];
  return ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7));
}

/// Dot product of contiguous a[0..n) and b[0..n) by the calling thread of a team:
/// on host execution spaces the unrolled loop above, elsewhere a ThreadVectorRange
/// reduction over the vector lanes.  The result is valid on every lane.
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION double threadDot(const Member& team, const double* a, const double* b,
                                        int n) {
  if constexpr (HostExec) {
    (void)team;
    return dot8(a, b, n);
  } else {
    double r = 0.0;
    Kokkos::parallel_reduce(
        Kokkos::ThreadVectorRange(team, n), [&](const int j, double& acc) { acc += a[j] * b[j]; },
        r);
    return r;
  }
}

/// Four dot products of a[0..n) with b + q*ld (q = 0..3), two partial sums each:
/// a is loaded once for four vectors (register blocking for multi-vector applies).
KOKKOS_INLINE_FUNCTION void dot4(const double* a, const double* b, std::ptrdiff_t ld, int n,
                                 double* out) {
  const double* b0 = b;
  const double* b1 = b + ld;
  const double* b2 = b + 2 * ld;
  const double* b3 = b + 3 * ld;
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0, t0 = 0, t1 = 0, t2 = 0, t3 = 0;
  int j = 0;
  for (; j + 2 <= n; j += 2) {
    const double x = a[j], y = a[j + 1];
    s0 += x * b0[j];
    t0 += y * b0[j + 1];
    s1 += x * b1[j];
    t1 += y * b1[j + 1];
    s2 += x * b2[j];
    t2 += y * b2[j + 1];
    s3 += x * b3[j];
    t3 += y * b3[j + 1];
  }
  if (j < n) {
    s0 += a[j] * b0[j];
    s1 += a[j] * b1[j];
    s2 += a[j] * b2[j];
    s3 += a[j] * b3[j];
  }
  out[0] = s0 + t0;
  out[1] = s1 + t1;
  out[2] = s2 + t2;
  out[3] = s3 + t3;
}

/// For v < nv: add(v, dot(row[0..n), x + v*ldx)), by the calling thread of a team.
/// Host: blocks of four vectors (dot4), then dot8; device: one lane reduction per vector,
/// add() called once per thread (Kokkos::single PerThread).
template <bool HostExec, class Member, class Add>
KOKKOS_INLINE_FUNCTION void rowDots(const Member& team, const double* row, int n,
                                    const double* x, std::ptrdiff_t ldx, int nv, const Add& add) {
  if constexpr (HostExec) {
    (void)team;
    int v = 0;
    for (; v + 4 <= nv; v += 4) {
      double r4[4];
      dot4(row, x + v * ldx, ldx, n, r4);
      add(v, r4[0]);
      add(v + 1, r4[1]);
      add(v + 2, r4[2]);
      add(v + 3, r4[3]);
    }
    for (; v < nv; ++v) add(v, dot8(row, x + v * ldx, n));
  } else {
    for (int v = 0; v < nv; ++v) {
      const double* xv = x + v * ldx;
      double r = 0.0;
      Kokkos::parallel_reduce(
          Kokkos::ThreadVectorRange(team, n), [&](const int j, double& acc) { acc += row[j] * xv[j]; },
          r);
      Kokkos::single(Kokkos::PerThread(team), [&]() { add(v, r); });
    }
  }
}

/// Number of vectors handled together by the host multi-vector kernel below.
constexpr int kVecBlock = 8;

#if defined(__GNUC__) && !defined(__CUDACC__) && defined(__x86_64__)
#define FRACH2_HOST_AVX2_DISPATCH 1
/// Does the CPU running this have AVX2 and FMA (checked once; FRACH2_HOST_ISA=generic in the
/// environment says no, for comparisons and tests)?  The library is compiled for baseline
/// x86-64 (SSE2, no FMA) so that one build runs everywhere; the many-vector product is
/// compute-bound (each loaded block element feeds 8 vectors), so it picks its ISA at run time.
/// (Inline and cached: it is asked once per block product.)
bool detectHostAvx2Fma();
inline bool hostHasAvx2Fma() {
  static const bool yes = detectHostAvx2Fma();
  return yes;
}
/// out[a + q*ldo] += sum_j M(a, j) XT[j*kVecBlock + q] for a < nr, j < nc, q < kVecBlock,
/// with M(a, j) = B[a*rs + j*cs] (rs = nc, cs = 1: the stored row-major block; rs = 1,
/// cs = nr: its transpose, the mirror of a symmetric pair, read in place): the product of
/// blockTimesVectors8 below, compiled for AVX2/FMA (FracH2_H2Matrix.cpp), four rows of M
/// at a time so that each load of XT feeds four rows (8 FMA accumulators).
/// Call only if hostHasAvx2Fma().
void blockTimesVectors8Avx2(const double* B, std::ptrdiff_t rs, std::ptrdiff_t cs, int nr, int nc,
                            const double* XT, double* out, std::ptrdiff_t ldo);
#endif

/// Host multi-vector block product, columns [v0, v0 + kVecBlock):
///   out(a, v) += sum_j B[a*nc + j] * x[j + v*ldx]      for a < nr,
/// where out(a, v) is `add(a, v, value)`.  x is first transposed into the team scratch
/// XT (nc x kVecBlock, vectors contiguous), so the inner loop is an axpy over the
/// kVecBlock vectors (vectorisable, one broadcast of B per kVecBlock multiply-adds)
/// instead of kVecBlock separate dot products.  Any team size (barriers around XT).
template <class Member, class Add>
KOKKOS_INLINE_FUNCTION void blockTimesVectors8(const Member& team, const double* B, int nr, int nc,
                                               const double* x, std::ptrdiff_t ldx, int v0,
                                               double* XT, const Add& add) {
  team.team_barrier();
  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nc), [&](const int j) {
    for (int q = 0; q < kVecBlock; ++q) XT[j * kVecBlock + q] = x[j + (v0 + q) * ldx];
  });
  team.team_barrier();
  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
    double acc[kVecBlock];
    const double* row = B + static_cast<std::ptrdiff_t>(a) * nc;
#if defined(__GNUC__) && !defined(__CUDACC__) && !defined(__clang__)
    // GCC vector extension (host compilers only): without it GCC vectorises the j loop
    // (with in-order scalar adds) instead of the 8 independent vector lanes.
    typedef double v2d __attribute__((vector_size(16)));
    v2d c0 = {0, 0}, c1 = {0, 0}, c2 = {0, 0}, c3 = {0, 0};
    for (int j = 0; j < nc; ++j) {
      const v2d b = {row[j], row[j]};
      v2d x0, x1, x2, x3;
      __builtin_memcpy(&x0, XT + j * kVecBlock, 16);
      __builtin_memcpy(&x1, XT + j * kVecBlock + 2, 16);
      __builtin_memcpy(&x2, XT + j * kVecBlock + 4, 16);
      __builtin_memcpy(&x3, XT + j * kVecBlock + 6, 16);
      c0 += b * x0;
      c1 += b * x1;
      c2 += b * x2;
      c3 += b * x3;
    }
    for (int q = 0; q < 2; ++q) {
      acc[q] = c0[q];
      acc[q + 2] = c1[q];
      acc[q + 4] = c2[q];
      acc[q + 6] = c3[q];
    }
#else
    for (int q = 0; q < kVecBlock; ++q) acc[q] = 0.0;
    for (int j = 0; j < nc; ++j) {
      const double b = row[j];
      const double* xt = XT + j * kVecBlock;
      for (int q = 0; q < kVecBlock; ++q) acc[q] += b * xt[q];
    }
#endif
    for (int q = 0; q < kVecBlock; ++q) add(a, v0 + q, acc[q]);
  });
}

/// out[a + v*ldo] += sum_j M(a, j) x[j + v*ldx] for a < nr, v < nv: the product of one
/// stored block with nv vectors, by a whole team, no atomics.  M is the nr x nc row-major
/// block at Mp, or (transposed) the TRANSPOSE of the nc x nr row-major block at Mp -- the
/// mirror of a symmetric pair stored once.  XT: host scratch of nc x kVecBlock (or null),
/// MT: host scratch of nr x nc for a transposed block (or null).
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION void addBlockProduct(const Member& team, const double* Mp, bool transposed, int nr,
                                            int nc, const double* x, std::ptrdiff_t ldx, int nv, double* out,
                                            std::ptrdiff_t ldo, double* XT, double* MT) {
  using idx = std::ptrdiff_t;
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  if constexpr (HostExec) {
    if (XT != nullptr && nv >= kVecBlock && team.team_size() == 1 && hostHasAvx2Fma()) {
      // Blocks of kVecBlock vectors by the AVX2/FMA kernel (a transposed block read in
      // place, no scratch transpose); the nv % kVecBlock left over by the paths below.
      int v0 = 0;
      for (; v0 + kVecBlock <= nv; v0 += kVecBlock) {
        const double* xv = x + v0 * ldx;
        for (int j = 0; j < nc; ++j)
          for (int q = 0; q < kVecBlock; ++q) XT[j * kVecBlock + q] = xv[j + q * ldx];
        blockTimesVectors8Avx2(Mp, transposed ? 1 : nc, transposed ? nr : 1, nr, nc, XT, out + v0 * ldo, ldo);
      }
      if (v0 == nv) return;
      x += v0 * ldx;
      out += v0 * ldo;
      nv -= v0;
    }
  }
#endif
  if (transposed) {
    if constexpr (HostExec) {
      if (MT != nullptr && XT != nullptr && nv >= kVecBlock) {
        // Many vectors: transpose the block into scratch (from cache; cheap next to nv
        // products) and take the register-blocked direct path below.
        team.team_barrier();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
          for (int j = 0; j < nc; ++j) MT[static_cast<idx>(a) * nc + j] = Mp[static_cast<idx>(j) * nr + a];
        });
        team.team_barrier();
        Mp = MT;
        transposed = false;
      } else {
        // Few vectors: column sums of the stored block in register blocks of 8 output
        // rows (one contiguous 8-wide load per row of the block and 8 accumulators; no
        // stores until the end), one thread per vector.
        team.team_barrier();
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nv), [&](const int v) {
          double* z = out + v * ldo;
          const double* xv = x + v * ldx;
          int a0 = 0;
          for (; a0 + 8 <= nr; a0 += 8) {
            double c0 = 0, c1 = 0, c2 = 0, c3 = 0, c4 = 0, c5 = 0, c6 = 0, c7 = 0;
            const double* col = Mp + a0;
            for (int j = 0; j < nc; ++j) {
              const double xj = xv[j];
              const double* m = col + static_cast<idx>(j) * nr;
              c0 += m[0] * xj;
              c1 += m[1] * xj;
              c2 += m[2] * xj;
              c3 += m[3] * xj;
              c4 += m[4] * xj;
              c5 += m[5] * xj;
              c6 += m[6] * xj;
              c7 += m[7] * xj;
            }
            z[a0] += c0;
            z[a0 + 1] += c1;
            z[a0 + 2] += c2;
            z[a0 + 3] += c3;
            z[a0 + 4] += c4;
            z[a0 + 5] += c5;
            z[a0 + 6] += c6;
            z[a0 + 7] += c7;
          }
          for (int a = a0; a < nr; ++a) {
            double c = 0;
            for (int j = 0; j < nc; ++j) c += Mp[static_cast<idx>(j) * nr + a] * xv[j];
            z[a] += c;
          }
        });
        team.team_barrier();
        return;
      }
    } else {
      // Device: one thread per output row (coalesced across threads), lanes over j.
      Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
        for (int v = 0; v < nv; ++v) {
          double r = 0.0;
          Kokkos::parallel_reduce(
              Kokkos::ThreadVectorRange(team, nc),
              [&](const int j, double& acc) { acc += Mp[static_cast<idx>(j) * nr + a] * x[j + v * ldx]; }, r);
          Kokkos::single(Kokkos::PerThread(team), [&]() { out[a + v * ldo] += r; });
        }
      });
      return;
    }
  }
  (void)MT;
  int v0 = 0;
  if constexpr (HostExec) {
    if (XT != nullptr)
      for (; v0 + kVecBlock <= nv; v0 += kVecBlock)
        blockTimesVectors8(team, Mp, nr, nc, x, ldx, v0, XT,
                           [&](const int a, const int v, const double val) { out[a + v * ldo] += val; });
  }
  if (v0 < nv) {
    Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
      const double* row = Mp + static_cast<idx>(a) * nc;
      rowDots<HostExec>(team, row, nc, x + v0 * ldx, ldx, nv - v0,
                        [&](const int v, const double val) { out[a + (v0 + v) * ldo] += val; });
    });
  }
}

#if defined(__GNUC__) && !defined(__CUDACC__)
#define FRACH2_HOST_VECTOR_EXTENSIONS 1  // GCC/Clang vector types in the host kernels below
#endif

/// Software prefetch distance of the host block kernel: 8 KB ahead of the stream (the
/// best of 0-32 KB in a micro-benchmark on the 2-core EPYC VM, packages/core/bench/RESULTS.md).
constexpr int kPrefetchDoubles = 1024;

/// Host, one vector, one pass over a stored block (M: nr x nc, row-major, at Mp):
///   y[a] += sum_j M(a, j) xc[j]        (a < nr: the direct product)
/// and, if WithTranspose (the stored block of a symmetric pair (t, s): row s needs M^T),
///   w[j]  = sum_a M(a, j) xr[a]        (j < nc: the transposed product, overwritten).
/// Why: the two-pass form (direct dots, then column sums of the same block from cache)
/// ran at ~40 % of the memory stream, latency-bound; here every loaded element of M feeds
/// both products, four rows at a time (w loaded and stored once per four rows, four vector
/// accumulators for the direct product), and the stream is prefetched ahead.
template <bool WithTranspose>
KOKKOS_INLINE_FUNCTION void blockProduct1(const double* Mp, int nr, int nc, const double* xc, double* y,
                                          const double* xr = nullptr, double* w = nullptr) {
  using idx = std::ptrdiff_t;
  if constexpr (WithTranspose)
    for (int j = 0; j < nc; ++j) w[j] = 0.0;
  int a = 0;
#if defined(FRACH2_HOST_VECTOR_EXTENSIONS)
#if defined(__AVX__)
  constexpr int VW = 4;
#else
  constexpr int VW = 2;
#endif
  typedef double vd __attribute__((vector_size(8 * VW)));
  const int ncv = nc - nc % VW;
  auto load = [](const double* p) {
    vd v;
    __builtin_memcpy(&v, p, sizeof(vd));
    return v;
  };
  auto splat = [](const double x) {
    vd v;
    for (int q = 0; q < VW; ++q) v[q] = x;
    return v;
  };
  auto hsum = [](const vd& v) {
    double r = 0;
    for (int q = 0; q < VW; ++q) r += v[q];
    return r;
  };
  for (; a + 4 <= nr; a += 4) {
    const double* m0 = Mp + static_cast<idx>(a) * nc;
    const double* m1 = m0 + nc;
    const double* m2 = m1 + nc;
    const double* m3 = m2 + nc;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    if constexpr (WithTranspose) {
      s0 = xr[a];
      s1 = xr[a + 1];
      s2 = xr[a + 2];
      s3 = xr[a + 3];
    }
    const vd b0 = splat(s0), b1 = splat(s1), b2 = splat(s2), b3 = splat(s3);
    vd c0 = splat(0.0), c1 = c0, c2 = c0, c3 = c0;
    int j = 0;
    // Software prefetch of the stream kPrefetchDoubles ahead of these four rows (one
    // request per 64-byte line: an iteration reads 4*VW doubles): the hardware prefetcher
    // alone leaves the single-core product at ~40 % of the streaming bandwidth.
    const double* pf = m0 + kPrefetchDoubles;
    for (; j < ncv; j += VW) {
      for (int q = 0; q < 4 * VW; q += 8) __builtin_prefetch(pf + 4 * j + q);  // every 64-byte line
      const vd x = load(xc + j);
      const vd r0 = load(m0 + j), r1 = load(m1 + j), r2 = load(m2 + j), r3 = load(m3 + j);
      c0 += r0 * x;
      c1 += r1 * x;
      c2 += r2 * x;
      c3 += r3 * x;
      if constexpr (WithTranspose) {
        vd wv = load(w + j);
        wv += (r0 * b0 + r1 * b1) + (r2 * b2 + r3 * b3);
        __builtin_memcpy(w + j, &wv, sizeof(vd));
      }
    }
    double d0 = hsum(c0), d1 = hsum(c1), d2 = hsum(c2), d3 = hsum(c3);
    for (; j < nc; ++j) {
      const double x = xc[j];
      d0 += m0[j] * x;
      d1 += m1[j] * x;
      d2 += m2[j] * x;
      d3 += m3[j] * x;
      if constexpr (WithTranspose) w[j] += (m0[j] * s0 + m1[j] * s1) + (m2[j] * s2 + m3[j] * s3);
    }
    y[a] += d0;
    y[a + 1] += d1;
    y[a + 2] += d2;
    y[a + 3] += d3;
  }
#endif
  for (; a < nr; ++a) {
    const double* m = Mp + static_cast<idx>(a) * nc;
    if constexpr (WithTranspose) {
      const double s = xr[a];
      for (int j = 0; j < nc; ++j) w[j] += m[j] * s;
    }
    y[a] += dot8(m, xc, nc);
  }
}

/// Host, nv < kVecBlock vectors, team of one thread: blockProduct1 for each vector (the
/// block stays in cache after the first).  xr == nullptr: the direct product only; else
/// also the transposed product into the slot w (column strides ldx, ldy, ldw).
KOKKOS_INLINE_FUNCTION void blockProducts(const double* Mp, int nr, int nc, const double* xc, std::ptrdiff_t ldx,
                                          double* y, std::ptrdiff_t ldy, int nv, const double* xr = nullptr,
                                          double* w = nullptr, std::ptrdiff_t ldw = 0) {
  for (int v = 0; v < nv; ++v) {
    if (xr != nullptr)
      blockProduct1<true>(Mp, nr, nc, xc + v * ldx, y + v * ldy, xr + v * ldx, w + v * ldw);
    else
      blockProduct1<false>(Mp, nr, nc, xc + v * ldx, y + v * ldy);
  }
}

/// out = M^T x (overwritten, not added): the product one row team writes into a pair
/// slot for the other row of a symmetric pair (see addBlockProduct, transposed).
template <bool HostExec, class Member>
KOKKOS_INLINE_FUNCTION void setTransposedBlockProduct(const Member& team, const double* Mp, int nr, int nc,
                                                      const double* x, std::ptrdiff_t ldx, int nv, double* out,
                                                      std::ptrdiff_t ldo, double* XT, double* MT) {
  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, nr), [&](const int a) {
    for (int v = 0; v < nv; ++v) Kokkos::single(Kokkos::PerThread(team), [&]() { out[a + v * ldo] = 0.0; });
  });
  addBlockProduct<HostExec>(team, Mp, true, nr, nc, x, ldx, nv, out, ldo, XT, MT);
}

/// Gather phase of the single-read apply: for every entry (t, s), s < t, of a block-row
/// CSR over rows row0, row0 + 1, ... (nrows of them), out(begin(t) + a, v) += W(wslot(b) + a, v)
/// for a < end(t) - begin(t).  One team per row: no atomics.
template <class ExecSpace, class Offsets, class Begin, class End, class MV>
void gatherPairSlots(const char* label, std::int64_t nrows, std::int64_t row0, const Offsets& ptr,
                     const Offsets& col, const Offsets& wslot, const Begin& begin, const End& end, const MV& W,
                     const MV& out, int nv) {
  using policy = Kokkos::TeamPolicy<ExecSpace>;
  Kokkos::parallel_for(
      label, policy(nrows, Kokkos::AUTO), KOKKOS_LAMBDA(const typename policy::member_type& team) {
        const std::int64_t i = team.league_rank();
        const std::int64_t t = row0 + i;
        const std::int64_t o = begin(t);
        const int n = static_cast<int>(end(t) - o);
        for (std::int64_t bb = ptr(i); bb < ptr(i + 1); ++bb) {
          if (col(bb) >= t) continue;
          const std::int64_t ws = wslot(bb);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, n), [&](const int a) {
            for (int v = 0; v < nv; ++v)
              Kokkos::single(Kokkos::PerThread(team), [&]() { out(o + a, v) += W(ws + a, v); });
          });
        }
      });
}

template <class MemSpace>
Kokkos::View<std::int64_t*, MemSpace> toDevice(const std::vector<std::int64_t>& v,
                                               const std::string& label) {
  Kokkos::View<std::int64_t*, MemSpace> d(Kokkos::view_alloc(label, Kokkos::WithoutInitializing),
                                          v.size());
  Kokkos::View<const std::int64_t*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>
      h(v.data(), v.size());
  Kokkos::deep_copy(d, h);
  return d;
}
}  // namespace detail

template <class Device>
H2Matrix<Device>::H2Matrix(std::shared_ptr<const ClusterTree> tree,
                           std::shared_ptr<const BlockTree> blocks,
                           const std::vector<int>& rank_per_node, bool symmetric,
                           int cheb_points, bool zero_fill)
    : tree_(std::move(tree)), blocks_(std::move(blocks)), symmetric_(symmetric),
      cheb_points_(cheb_points) {
  if (!tree_ || !blocks_) throw std::invalid_argument("frach2::H2Matrix: null tree");
  const ClusterTree& T = *tree_;
  const BlockTree& B = *blocks_;
  const index_type nn = T.numNodes();
  if (static_cast<index_type>(rank_per_node.size()) != nn)
    throw std::invalid_argument("frach2::H2Matrix: rank_per_node must have one entry per node");
  num_levels_ = T.numLevels();
  const int L = T.leafLevel();
  rank_h_ = rank_per_node;
  max_rank_ = 0;
  for (int r : rank_h_) max_rank_ = std::max<index_type>(max_rank_, r);
  max_leaf_ = 0;
  for (index_type t = ClusterTree::levelBegin(L); t < ClusterTree::levelEnd(L); ++t)
    max_leaf_ = std::max(max_leaf_, T.size(t));
  auto alloc = [zero_fill](const std::string& label, index_type n) {
    values_type v(Kokkos::view_alloc(label, Kokkos::WithoutInitializing), n);
    if (std::is_same<memory_space, Kokkos::HostSpace>::value)
      adviseHugePages(v.data(), static_cast<std::size_t>(n) * sizeof(double));
    if (zero_fill) Kokkos::deep_copy(v, 0.0);
    return v;
  };

  std::vector<index_type> hoff(nn + 1, 0);
  for (index_type t = 0; t < nn; ++t) hoff[t + 1] = hoff[t] + rank_h_[t];
  hat_size_ = hoff[nn];
  hat_off_ = detail::toDevice<memory_space>(hoff, "frach2::hat_offset");
  {
    ranks_type r(Kokkos::view_alloc("frach2::rank", Kokkos::WithoutInitializing), nn);
    auto rh = Kokkos::create_mirror_view(r);
    for (index_type t = 0; t < nn; ++t) rh(t) = rank_h_[t];
    Kokkos::deep_copy(r, rh);
    rank_ = r;
  }
  node_begin_ = detail::toDevice<memory_space>(T.beginArray(), "frach2::node_begin");
  node_end_ = detail::toDevice<memory_space>(T.endArray(), "frach2::node_end");
  perm_ = detail::toDevice<memory_space>(T.perm(), "frach2::perm");

  // Leaf bases.
  const index_type lb = ClusterTree::levelBegin(L), nl = T.numLeaves();
  std::vector<index_type> boff(nl + 1, 0);
  for (index_type i = 0; i < nl; ++i) boff[i + 1] = boff[i] + T.size(lb + i) * rank_h_[lb + i];
  basis_off_ = detail::toDevice<memory_space>(boff, "frach2::basis_offset");
  basis_ = alloc("frach2::basis", boff[nl]);

  // Transfers (level 0 has none).
  transfer_.resize(num_levels_);
  transfer_off_.resize(num_levels_);
  for (int l = 1; l <= L; ++l) {
    const index_type b = ClusterTree::levelBegin(l), n = ClusterTree::levelSize(l);
    std::vector<index_type> off(n + 1, 0);
    for (index_type i = 0; i < n; ++i)
      off[i + 1] = off[i] + index_type(rank_h_[b + i]) * rank_h_[ClusterTree::parent(b + i)];
    transfer_off_[l] = detail::toDevice<memory_space>(off, "frach2::transfer_offset");
    transfer_[l] = alloc("frach2::transfer", off[n]);
  }

  // Couplings.
  coupling_.resize(num_levels_);
  cpl_off_.resize(num_levels_);
  cpl_off_h_.resize(num_levels_);
  cpl_ptr_.resize(num_levels_);
  cpl_col_.resize(num_levels_);
  cpl_wslot_.resize(num_levels_);
  cpl_wsize_.assign(num_levels_, 0);
  max_wsize_ = 0;
  top_ = -1;
  for (int l = 0; l <= L; ++l) {
    const auto& ptr = B.couplingRowPtr(l);
    const auto& col = B.couplingCol(l);
    const index_type b0 = ClusterTree::levelBegin(l);
    const std::vector<index_type> off = pairedBlockOffsets(
        ptr, col, b0, symmetric_, [&](index_type t, index_type s) { return index_type(rank_h_[t]) * rank_h_[s]; });
    if (!col.empty() && top_ < 0) top_ = l;
    cpl_off_h_[l] = off;
    cpl_off_[l] = detail::toDevice<memory_space>(off, "frach2::coupling_offset");
    cpl_ptr_[l] = detail::toDevice<memory_space>(ptr, "frach2::coupling_rowptr");
    cpl_col_[l] = detail::toDevice<memory_space>(col, "frach2::coupling_col");
    coupling_[l] = alloc("frach2::coupling", off.back());
    std::vector<index_type> slots =
        pairSlots(ptr, col, b0, symmetric_, [&](index_type c) { return index_type(rank_h_[c]); });
    cpl_wsize_[l] = slots.back();
    max_wsize_ = std::max(max_wsize_, slots.back());
    slots.pop_back();
    cpl_wslot_[l] = detail::toDevice<memory_space>(slots, "frach2::coupling_pair_slot");
  }

  // Dense near field (symmetric: each pair once).
  {
    const auto& ptr = B.denseRowPtr();
    const auto& col = B.denseCol();
    const std::vector<index_type> off = denseBlockOffsets(T, B, symmetric_);
    dense_off_h_ = off;
    dense_off_ = detail::toDevice<memory_space>(off, "frach2::dense_offset");
    dense_ptr_ = detail::toDevice<memory_space>(ptr, "frach2::dense_rowptr");
    dense_col_ = detail::toDevice<memory_space>(col, "frach2::dense_col");
    dense_ = alloc("frach2::dense", off.back());
    std::vector<index_type> slots = pairSlots(ptr, col, lb, symmetric_, [&](index_type c) { return T.size(c); });
    dense_wsize_ = slots.back();
    max_wsize_ = std::max(max_wsize_, slots.back());
    slots.pop_back();
    dense_wslot_ = detail::toDevice<memory_space>(slots, "frach2::dense_pair_slot");
  }
}

template <class Device>
void H2Matrix<Device>::ensureWorkspace(int nv) const {
  if (static_cast<int>(xhat_.extent(1)) < nv || xhat_.extent(0) != static_cast<size_t>(hat_size_)) {
    xhat_ = multivector_type(Kokkos::view_alloc("frach2::xhat", Kokkos::WithoutInitializing),
                             hat_size_, nv);
    yhat_ = multivector_type(Kokkos::view_alloc("frach2::yhat", Kokkos::WithoutInitializing),
                             hat_size_, nv);
  }
  const index_type n = numRows();
  if (static_cast<int>(xc_.extent(1)) < nv || xc_.extent(0) != static_cast<size_t>(n)) {
    xc_ = multivector_type(Kokkos::view_alloc("frach2::xc", Kokkos::WithoutInitializing), n, nv);
    z_ = multivector_type(Kokkos::view_alloc("frach2::z", Kokkos::WithoutInitializing), n, nv);
  }
  if (static_cast<int>(w_.extent(1)) < nv || w_.extent(0) != static_cast<size_t>(max_wsize_))
    w_ = multivector_type(Kokkos::view_alloc("frach2::pair_buffer", Kokkos::WithoutInitializing), max_wsize_, nv);
}

template <class Device>
void H2Matrix<Device>::checkShapes(const const_multivector_type& X,
                                   const multivector_type& Y) const {
  if (!tree_) throw std::invalid_argument("frach2::H2Matrix::apply: matrix is empty");
  const index_type n = numRows();
  if (static_cast<index_type>(X.extent(0)) != n || static_cast<index_type>(Y.extent(0)) != n ||
      X.extent(1) != Y.extent(1)) {
    std::ostringstream os;
    os << "frach2::H2Matrix::apply: X is " << X.extent(0) << " x " << X.extent(1) << ", Y is "
       << Y.extent(0) << " x " << Y.extent(1) << ", expected both " << n << " x nv";
    throw std::invalid_argument(os.str());
  }
}

template <class Device>
void H2Matrix<Device>::multiplyClusterOrder(const const_multivector_type& Xc,
                                            const multivector_type& Z) const {
  const int nv = static_cast<int>(Xc.extent(1));
  ensureWorkspace(nv);
  const ClusterTree& T = *tree_;
  const int L = T.leafLevel();
  const index_type lb = ClusterTree::levelBegin(L);
  const index_type nleaves = T.numLeaves();
  auto xhat = xhat_;
  auto yhat = yhat_;
  auto W = w_;  // pair buffer of the single-read apply of symmetric pairs
  const std::ptrdiff_t ldw = static_cast<std::ptrdiff_t>(W.stride(1));
  auto rank = rank_;
  auto hoff = hat_off_;
  auto nbeg = node_begin_;
  auto nend = node_end_;
  auto U = basis_;
  auto uoff = basis_off_;
  const int top = top_;
  // FRACH2_DEVICE_PATHS_ON_HOST (tests only): take the GPU branches on the host too, so
  // that their logic is checked against the dense product on a machine without a GPU
  // (test core_h2_apply_device_paths).
#if defined(FRACH2_DEVICE_PATHS_ON_HOST) && FRACH2_DEVICE_PATHS_ON_HOST
  constexpr bool kHost = false;
#else
  constexpr bool kHost = std::is_same<execution_space, Kokkos::DefaultHostExecutionSpace>::value;
#endif
  // Column strides of the LayoutLeft multivectors (column v of x^ starts at &xhat(0, v)).
  // (View::stride, not element addresses: this runs on the host for device Views too.)
  const std::ptrdiff_t ldh = static_cast<std::ptrdiff_t>(xhat.stride(1));
  const std::ptrdiff_t ldx = static_cast<std::ptrdiff_t>(Xc.stride(1));
  // Host multi-vector path: per-team scratch for one transposed block of x (max over ranks
  // and cluster sizes) x kVecBlock.
  const bool use_scratch = kHost && nv >= detail::kVecBlock;
  const std::size_t scratch_bytes =
      use_scratch ? sizeof(double) * detail::kVecBlock *
                        static_cast<std::size_t>(std::max<index_type>(max_rank_, max_leaf_))
                  : 0;
  auto withScratch = [&](team_policy pol, std::size_t extra = 0) {
    if (use_scratch) pol.set_scratch_size(0, Kokkos::PerTeam(scratch_bytes + extra));
    return pol;
  };
  // ... and, for a symmetric matrix, one transposed dense / coupling block.
  const bool pairs_once = symmetric_;  // (t, s), s < t: stored as the block (s, t), read transposed
  const std::size_t dense_scratch_bytes =
      use_scratch && pairs_once ? sizeof(double) * static_cast<std::size_t>(max_leaf_ * max_leaf_) : 0;
  const std::size_t coupling_scratch_bytes =
      use_scratch && pairs_once ? sizeof(double) * static_cast<std::size_t>(max_rank_ * max_rank_) : 0;

  // Host, >= kVecBlock vectors, CPU with AVX2/FMA: the basis and transfer products of the
  // sweeps as block products too (detail::addBlockProduct: kVecBlock vectors per pass over
  // each matrix, compute-bound); otherwise one vector at a time (an axpy or dot per row).
#if defined(FRACH2_HOST_AVX2_DISPATCH)
  const bool sweep_blocks = use_scratch && detail::hostHasAvx2Fma();
#else
  const bool sweep_blocks = false;
#endif

  if (top >= 0) {
    // 1. leaf upsweep: x^_t = U_t^T x_t
    Kokkos::parallel_for(
        "frach2::upsweep_leaves", withScratch(team_policy(nleaves, Kokkos::AUTO)),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type i = team.league_rank();
          const index_type t = lb + i;
          const int r = rank(t);
          const index_type o = hoff(t), b = nbeg(t);
          const int n = static_cast<int>(nend(t) - b);
          const double* Ut = U.data() + uoff(i);
          (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldx; (void)ldh; (void)nv; (void)xhat; (void)Xc;
          // (nvcc: no first capture inside if constexpr)
          if constexpr (kHost) {
            if (sweep_blocks && team.team_size() == 1) {  // U_t is n x r row-major: U_t^T is its transpose, read in place
              double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
              for (int v = 0; v < nv; ++v)
                for (int k = 0; k < r; ++k) xhat(o + k, v) = 0.0;
              detail::addBlockProduct<kHost>(team, Ut, true, r, n, &Xc(b, 0), ldx, nv, &xhat(o, 0), ldh, XT, nullptr);
              return;
            }
          }
          for (int v = 0; v < nv; ++v) {
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r),
                                 [&](const int k) { xhat(o + k, v) = 0.0; });
            for (int p = 0; p < n; ++p) {
              const double xp = Xc(b + p, v);
              const double* row = Ut + static_cast<index_type>(p) * r;
              Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r),
                                   [&](const int k) { xhat(o + k, v) += row[k] * xp; });
            }
          }
        });
    // 2. transfer upsweep: x^_t = sum_c E_c^T x^_c
    for (int l = L - 1; l >= top; --l) {
      auto E = transfer_[l + 1];
      auto eoff = transfer_off_[l + 1];
      const index_type b0 = ClusterTree::levelBegin(l), bc = ClusterTree::levelBegin(l + 1);
      Kokkos::parallel_for(
          "frach2::upsweep_transfer", withScratch(team_policy(ClusterTree::levelSize(l), Kokkos::AUTO)),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type t = b0 + team.league_rank();
            const int r = rank(t);
            const index_type o = hoff(t);
            (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldh; (void)nv; (void)xhat; (void)E;
            (void)eoff; (void)bc; (void)hoff; (void)rank;  // nvcc: no first capture inside if constexpr
            if constexpr (kHost) {
              if (sweep_blocks && team.team_size() == 1) {  // E_c is r_c x r row-major: E_c^T read in place
                double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
                for (int v = 0; v < nv; ++v)
                  for (int j = 0; j < r; ++j) xhat(o + j, v) = 0.0;
                for (int c = 0; c < 2; ++c) {
                  const index_type ch = 2 * t + 1 + c;
                  detail::addBlockProduct<kHost>(team, E.data() + eoff(ch - bc), true, r, rank(ch),
                                                 &xhat(hoff(ch), 0), ldh, nv, &xhat(o, 0), ldh, XT, nullptr);
                }
                return;
              }
            }
            for (int v = 0; v < nv; ++v) {
              Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r),
                                   [&](const int j) { xhat(o + j, v) = 0.0; });
              for (int c = 0; c < 2; ++c) {
                const index_type ch = 2 * t + 1 + c;
                const int rc = rank(ch);
                const index_type oc = hoff(ch);
                const double* Ec = E.data() + eoff(ch - bc);
                for (int kc = 0; kc < rc; ++kc) {
                  const double xk = xhat(oc + kc, v);
                  const double* row = Ec + static_cast<index_type>(kc) * r;
                  Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r),
                                       [&](const int j) { xhat(o + j, v) += row[j] * xk; });
                }
              }
            }
          });
    }
    // 3. coupling: y^_t = sum_s S_ts x^_s, one team per block row
    for (int l = top; l <= L; ++l) {
      auto S = coupling_[l];
      auto ptr = cpl_ptr_[l];
      auto col = cpl_col_[l];
      auto off = cpl_off_[l];
      auto wslot = cpl_wslot_[l];
      const index_type b0 = ClusterTree::levelBegin(l);
      Kokkos::parallel_for(
          "frach2::coupling",
          withScratch(team_policy(ClusterTree::levelSize(l), Kokkos::AUTO), coupling_scratch_bytes),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type i = team.league_rank();
            const index_type t = b0 + i;
            const int r = rank(t);
            const index_type o = hoff(t);
            const index_type bb0 = ptr(i), bb1 = ptr(i + 1);
            double* XT = nullptr;  // host multi-vector scratch (acquired once per team)
            double* ST = nullptr;  // host scratch for one transposed coupling block
            (void)kHost; (void)use_scratch; (void)scratch_bytes; (void)coupling_scratch_bytes; (void)xhat; (void)ldh;
            (void)W; (void)wslot; (void)ldw;  // nvcc: no first capture inside if constexpr
            if constexpr (kHost) {
              if (use_scratch) XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
              if (coupling_scratch_bytes > 0)
                ST = static_cast<double*>(team.team_shmem().get_shmem(coupling_scratch_bytes));
            }
            // Block-major: each block's rows are streamed in order (one sequential stream
            // per block, good for prefetching); every thread owns the same rows a in
            // every block, so the accumulation into y^_t needs no barrier.
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, r), [&](const int a) {
              for (int v = 0; v < nv; ++v)
                Kokkos::single(Kokkos::PerThread(team), [&]() { yhat(o + a, v) = 0.0; });
            });
            for (index_type bb = bb0; bb < bb1; ++bb) {
              const index_type s = col(bb);
              if (pairs_once && s < t) continue;  // the pair (s, t) was read by row s: gathered below
              const double* Sb = S.data() + off(bb);
              const int rs = rank(s);
              if constexpr (kHost) {
                if (nv < detail::kVecBlock && team.team_size() == 1) {  // few vectors: one pass per block and vector
                  const bool pair = pairs_once && s > t;
                  detail::blockProducts(Sb, r, rs, &xhat(hoff(s), 0), ldh, &yhat(o, 0), ldh, nv,
                                        pair ? &xhat(o, 0) : nullptr, pair ? &W(wslot(bb), 0) : nullptr, ldw);
                  continue;
                }
              }
              detail::addBlockProduct<kHost>(team, Sb, false, r, rs, &xhat(hoff(s), 0), ldh, nv, &yhat(o, 0), ldh,
                                             XT, ST);
              if (pairs_once && s > t)  // the same block (still in cache) for row s, into its slot
                detail::setTransposedBlockProduct<kHost>(team, Sb, rs, r, &xhat(o, 0), ldh, nv, &W(wslot(bb), 0),
                                                         ldw, XT, ST);
            }
          });
      // Gather: y^_t += the slot of every pair (s, t), s < t, written by row s above
      // (rows of y^_t: hoff(t) .. hoff(t + 1)).
      if (pairs_once && cpl_wsize_[l] > 0)
        detail::gatherPairSlots<execution_space>(
            "frach2::coupling_pairs", ClusterTree::levelSize(l), b0, ptr, col, wslot, hoff,
            Kokkos::subview(hoff, std::make_pair(index_type(1), static_cast<index_type>(hoff.extent(0)))), W, yhat,
            nv);
    }
    // 4. downsweep: y^_c += E_c y^_parent
    for (int l = top + 1; l <= L; ++l) {
      auto E = transfer_[l];
      auto eoff = transfer_off_[l];
      const index_type b0 = ClusterTree::levelBegin(l);
      Kokkos::parallel_for(
          "frach2::downsweep", withScratch(team_policy(ClusterTree::levelSize(l), Kokkos::AUTO)),
          KOKKOS_LAMBDA(const member_type& team) {
            const index_type c = b0 + team.league_rank();
            const index_type p = (c - 1) / 2;
            const int rc = rank(c), rp = rank(p);
            const index_type oc = hoff(c), op = hoff(p);
            const double* Ec = E.data() + eoff(team.league_rank());
            (void)kHost; (void)sweep_blocks; (void)scratch_bytes; (void)ldh; (void)nv; (void)yhat;
            // (nvcc: no first capture inside if constexpr)
            if constexpr (kHost) {
              if (sweep_blocks && team.team_size() == 1) {  // y^_c += E_c y^_p, E_c: r_c x r_p row-major
                double* XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
                detail::addBlockProduct<kHost>(team, Ec, false, rc, rp, &yhat(op, 0), ldh, nv, &yhat(oc, 0), ldh, XT,
                                               nullptr);
                return;
              }
            }
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rc), [&](const int k) {
              const double* row = Ec + static_cast<index_type>(k) * rp;
              for (int v = 0; v < nv; ++v) {
                const double part = detail::threadDot<kHost>(team, row, &yhat(op, v), rp);
                Kokkos::single(Kokkos::PerThread(team), [&]() { yhat(oc + k, v) += part; });
              }
            });
          });
    }
  }
  // 5. leaves: z_t = U_t y^_t + sum_s D_ts x_s
  {
    auto D = dense_;
    auto dptr = dense_ptr_;
    auto dcol = dense_col_;
    auto doff = dense_off_;
    auto dwslot = dense_wslot_;
    const bool lowrank = top >= 0;
    const std::ptrdiff_t ldz = static_cast<std::ptrdiff_t>(Z.stride(1));
    Kokkos::parallel_for(
        "frach2::leaves_dense", withScratch(team_policy(nleaves, Kokkos::AUTO), dense_scratch_bytes),
        KOKKOS_LAMBDA(const member_type& team) {
          const index_type i = team.league_rank();
          const index_type t = lb + i;
          const index_type b = nbeg(t);
          const int n = static_cast<int>(nend(t) - b);
          const int r = rank(t);
          const index_type o = hoff(t);
          const double* Ut = U.data() + uoff(i);
          const index_type bb0 = dptr(i), bb1 = dptr(i + 1);
          double* XT = nullptr;  // host multi-vector scratch (acquired once per team)
          double* DT = nullptr;  // host scratch for one transposed dense block (multi-vector)
          (void)kHost; (void)use_scratch; (void)scratch_bytes; (void)dense_scratch_bytes; (void)Xc; (void)ldx;
          (void)W; (void)dwslot; (void)ldw; (void)ldz;  // nvcc: no first capture inside if constexpr
          if constexpr (kHost) {
            if (use_scratch) XT = static_cast<double*>(team.team_shmem().get_shmem(scratch_bytes));
            if (dense_scratch_bytes > 0)
              DT = static_cast<double*>(team.team_shmem().get_shmem(dense_scratch_bytes));
          }
          (void)XT;
          (void)DT;
          (void)sweep_blocks; (void)ldh; (void)nv; (void)Z; (void)lowrank; (void)yhat;  // nvcc: as above
          bool leaf_done = false;
          if constexpr (kHost) {
            if (sweep_blocks && team.team_size() == 1) {  // z_t = U_t y^_t, U_t: n x r row-major
              for (int v = 0; v < nv; ++v)
                for (int p = 0; p < n; ++p) Z(b + p, v) = 0.0;
              if (lowrank)
                detail::addBlockProduct<kHost>(team, Ut, false, n, r, &yhat(o, 0), ldh, nv, &Z(b, 0), ldz, XT, nullptr);
              leaf_done = true;
            }
          }
          if (!leaf_done) {
            Kokkos::parallel_for(Kokkos::TeamThreadRange(team, n), [&](const int p) {
              const double* row = Ut + static_cast<index_type>(p) * r;
              for (int v = 0; v < nv; ++v) {
                const double z = lowrank ? detail::threadDot<kHost>(team, row, &yhat(o, v), r) : 0.0;
                Kokkos::single(Kokkos::PerThread(team), [&]() { Z(b + p, v) = z; });
              }
            });
          }
          // Dense blocks block-major (sequential streams), each stored block read once.
          for (index_type bb = bb0; bb < bb1; ++bb) {
            const index_type s = dcol(bb);
            if (pairs_once && s < t) continue;  // read by row s: gathered below
            const double* Db = D.data() + doff(bb);
            const int ns = static_cast<int>(nend(s) - nbeg(s));
            if constexpr (kHost) {
              if (nv < detail::kVecBlock && team.team_size() == 1) {  // few vectors: one pass per block and vector
                const bool pair = pairs_once && s > t;
                detail::blockProducts(Db, n, ns, &Xc(nbeg(s), 0), ldx, &Z(b, 0), ldz, nv, pair ? &Xc(b, 0) : nullptr,
                                      pair ? &W(dwslot(bb), 0) : nullptr, ldw);
                continue;
              }
            }
            detail::addBlockProduct<kHost>(team, Db, false, n, ns, &Xc(nbeg(s), 0), ldx, nv, &Z(b, 0), ldz, XT, DT);
            if (pairs_once && s > t)  // the same block (still in cache) for row s, into its slot
              detail::setTransposedBlockProduct<kHost>(team, Db, ns, n, &Xc(b, 0), ldx, nv, &W(dwslot(bb), 0),
                                                       ldw, XT, DT);
          }
        });
    // Gather: z_t += the slot of every pair (s, t), s < t, written by row s above.
    if (pairs_once && dense_wsize_ > 0)
      detail::gatherPairSlots<execution_space>("frach2::dense_pairs", nleaves, lb, dptr, dcol, dwslot, nbeg, nend,
                                               W, Z, nv);
  }
}

template <class Device>
void H2Matrix<Device>::combine(const multivector_type& Z, const multivector_type& Y,
                               double alpha, double beta, bool permute) const {
  const int nv = static_cast<int>(Y.extent(1));
  auto perm = perm_;
  const bool zero_beta = (beta == 0.0);
  const bool zero_alpha = (alpha == 0.0);
  Kokkos::parallel_for(
      "frach2::combine", Kokkos::RangePolicy<execution_space>(0, numRows()),
      KOKKOS_LAMBDA(const index_type c) {
        const index_type dst = permute ? perm(c) : c;
        for (int v = 0; v < nv; ++v) {
          const double az = zero_alpha ? 0.0 : alpha * Z(c, v);
          Y(dst, v) = zero_beta ? az : beta * Y(dst, v) + az;
        }
      });
}

template <class Device>
void H2Matrix<Device>::apply(const const_multivector_type& X, const multivector_type& Y,
                             double alpha, double beta) const {
  checkShapes(X, Y);
  const int nv = static_cast<int>(X.extent(1));
  if (nv == 0) return;
  ensureWorkspace(nv);
  auto xc = Kokkos::subview(xc_, Kokkos::ALL(), std::make_pair(0, nv));
  auto z = Kokkos::subview(z_, Kokkos::ALL(), std::make_pair(0, nv));
  if (alpha != 0.0) {
    auto perm = perm_;
    Kokkos::parallel_for(
        "frach2::permute_in", Kokkos::RangePolicy<execution_space>(0, numRows()),
        KOKKOS_LAMBDA(const index_type c) {
          const index_type src = perm(c);
          for (int v = 0; v < nv; ++v) xc(c, v) = X(src, v);
        });
    multiplyClusterOrder(xc, z);
  }
  combine(z, Y, alpha, beta, true);
}

template <class Device>
void H2Matrix<Device>::applyClusterOrder(const const_multivector_type& X,
                                         const multivector_type& Y, double alpha,
                                         double beta) const {
  checkShapes(X, Y);
  const int nv = static_cast<int>(X.extent(1));
  if (nv == 0) return;
  ensureWorkspace(nv);
  auto z = Kokkos::subview(z_, Kokkos::ALL(), std::make_pair(0, nv));
  if (alpha != 0.0) multiplyClusterOrder(X, z);
  combine(z, Y, alpha, beta, false);
}

template <class Device>
H2MemoryStats H2Matrix<Device>::memoryStats() const {
  H2MemoryStats m;
  if (!tree_) return m;
  m.dense_bytes = static_cast<index_type>(dense_.extent(0) * sizeof(double));
  m.basis_bytes = static_cast<index_type>(basis_.extent(0) * sizeof(double));
  for (int l = 0; l < num_levels_; ++l) {
    m.transfer_bytes += static_cast<index_type>(transfer_[l].extent(0) * sizeof(double));
    m.coupling_bytes += static_cast<index_type>(coupling_[l].extent(0) * sizeof(double));
  }
  index_type idx = rank_.extent(0) * sizeof(int) +
                   (hat_off_.extent(0) + node_begin_.extent(0) + node_end_.extent(0) +
                    perm_.extent(0) + basis_off_.extent(0) + dense_off_.extent(0) +
                    dense_ptr_.extent(0) + dense_col_.extent(0)) *
                       sizeof(index_type);
  for (int l = 0; l < num_levels_; ++l)
    idx += (transfer_off_[l].extent(0) + cpl_off_[l].extent(0) + cpl_ptr_[l].extent(0) +
            cpl_col_[l].extent(0)) *
           sizeof(index_type);
  m.index_bytes = idx;
  return m;
}

template <class Device>
H2Structure H2Matrix<Device>::structure() const {
  H2Structure s;
  if (!tree_) return s;
  const ClusterTree& T = *tree_;
  const BlockTree& B = *blocks_;
  s.dim = T.dim();
  s.num_points = T.numPoints();
  s.leaf_size = T.leafSize();
  s.num_levels = T.numLevels();
  s.num_leaves = T.numLeaves();
  s.eta = B.eta();
  s.admissibility = B.admissibility() == Admissibility::EtaTimesDistance
                        ? "eta*|c_t-c_s| > (D_t+D_s)/2"
                        : "|c_t-c_s| > eta*(D_t+D_s)/2";
  s.cheb_points = cheb_points_;
  s.symmetric = symmetric_;
  s.coupling_blocks_per_level.assign(s.num_levels, 0);
  s.dense_blocks_per_level.assign(s.num_levels, 0);
  s.max_rank_per_level.assign(s.num_levels, 0);
  s.min_rank_per_level.assign(s.num_levels, 0);
  for (int l = 0; l < s.num_levels; ++l) {
    s.coupling_blocks_per_level[l] = B.numCoupling(l);
    int mx = 0, mn = 0;
    for (index_type t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t) {
      mx = t == ClusterTree::levelBegin(l) ? rank_h_[t] : std::max(mx, rank_h_[t]);
      mn = t == ClusterTree::levelBegin(l) ? rank_h_[t] : std::min(mn, rank_h_[t]);
    }
    s.max_rank_per_level[l] = mx;
    s.min_rank_per_level[l] = mn;
  }
  s.dense_blocks_per_level[s.num_levels - 1] = B.numDense();
  s.num_coupling_blocks = B.numCouplingTotal();
  s.num_dense_blocks = B.numDense();
  s.max_coupling_per_row = B.maxCouplingPerRow();
  s.max_dense_per_row = B.maxDensePerRow();
  s.sparsity_constant = B.sparsityConstant();
  s.memory = memoryStats();
  return s;
}

}  // namespace frach2

#endif
