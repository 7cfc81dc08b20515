// FracH2_H2Matrix.hpp -- H^2 matrix storage on a Kokkos device and its apply (paper §3.1, §3.4).
//
// The matrix represented is K_ij = k(x_i, x_j) over the points of a ClusterTree, with the
// block structure of a BlockTree:
//   K = sum_dense-blocks D_ts  +  sum_levels sum_coupling-blocks U_t S_ts V_s^T.
// Row and column bases are the same (V = U, stored once): with interpolation the bases
// only depend on the cluster, whatever the kernel; a symmetric kernel additionally has
// S_st = S_ts^T and D_st = D_ts^T, and both are stored ONCE per pair: block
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
//                             denseOffset(numDense) = the stored size (denseBlockOffsets).
//                             Blocks may share storage beyond that: congruent blocks of a
//                             kernel of x - y (congruentDenseBlockOffsets); nothing writes
//                             one block's storage after the build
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
// DISTRIBUTED: an H2Matrix can hold one part of a TreePartition (share(), sliceH2Matrix in
// FracH2_H2Slice.hpp): every phase then runs over the part's rows of each level, a symmetric
// pair is stored once only if both rows are the part's (across parts each row keeps its own
// copy), and the apply takes an exchange that fills in the other parts' x^ (haloNodes())
// after the upsweep of the part's subtrees; its input must hold the haloPoints().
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
#include "FracH2_DeviceMatrix.hpp"
#include "FracH2_H2Stats.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {

namespace detail {
struct HostNearFieldPlan;  // FracH2_H2ApplyHost.hpp
}  // namespace detail
template <class Device>
class H2BatchedApply;  // FracH2_H2BatchedApply.hpp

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
/// The same, paired(t, s) saying per entry whether (t, s) and (s, t) share storage (a part of a
/// distributed matrix: only pairs of two rows it holds; sliceH2Matrix).
std::vector<std::int64_t> pairedBlockOffsets(const std::vector<std::int64_t>& ptr,
                                             const std::vector<std::int64_t>& col, std::int64_t row0,
                                             const std::function<bool(std::int64_t, std::int64_t)>& paired,
                                             const std::function<std::int64_t(std::int64_t, std::int64_t)>& size);
std::vector<std::int64_t> pairSlots(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                    std::int64_t row0, const std::function<bool(std::int64_t, std::int64_t)>& paired,
                                    const std::function<std::int64_t(std::int64_t)>& colsize);
/// Slots of the single-read apply (see H2Matrix::cpl_wslot_): for a symmetric CSR, the
/// stored entry (t, s), s > t, gets a slot of colsize(s) values, its mirror (s, t) the same
/// slot; every other entry -1.  Returns the slots and their total length (last entry).
std::vector<std::int64_t> pairSlots(const std::vector<std::int64_t>& ptr, const std::vector<std::int64_t>& col,
                                    std::int64_t row0, bool pairs_once,
                                    const std::function<std::int64_t(std::int64_t)>& colsize);
/// pairedBlockOffsets of the dense near field (|t| x |s| blocks).
std::vector<std::int64_t> denseBlockOffsets(const ClusterTree& tree, const BlockTree& blocks,
                                            bool pairs_once);
/// Dense-block offsets in which blocks congruent under a translation share storage: (t, s)
/// and (t2, s2) with |t| = |t2|, |s| = |s2| and one shift c such that x[t2_i] = x[t_i] + c and
/// x[s2_j] = x[s_j] + c for all points in cluster order (to 64 roundings of the largest
/// coordinate), found by hashing the points relative to the first of t.  For a kernel
/// k(x - y) (Kernel::is_translation_invariant) such blocks hold the same values: on a uniform
/// grid, the paper's particle sets, nearly all of the near field is a few hundred distinct
/// blocks (benchmarks/paper/README.md).  Same format as denseBlockOffsets (pairs_once
/// mirrors included); `shared_blocks` (optional) receives the number of stored blocks that
/// share another's storage.
std::vector<std::int64_t> congruentDenseBlockOffsets(const ClusterTree& tree, const BlockTree& blocks,
                                                     bool pairs_once, std::int64_t* shared_blocks = nullptr);

/// The dense layout of part `share` of a matrix whose whole dense layout is `whole_offsets`
/// (denseBlockOffsets' format over the whole CSR): one run of storage per distinct (stored block
/// of the whole, read transposed?) pair, in the order the part's CSR meets them; a symmetric pair
/// of two of the part's rows takes its partner's run.  offsets: per entry of the part's CSR (its
/// leaves' rows) plus the stored size (the H2Matrix constructor's dense_offsets of the part);
/// runs: where each run's values come from (the whole's storage at `from`, transposed or not)
/// and its first block (row, col) in the part's orientation (to evaluate it from the kernel).
struct PartDenseLayout {
  struct Run {
    std::int64_t from = 0, at = 0;  // offset in the whole's storage, offset in the part's
    bool transposed = false;         // the whole holds (col, row)
    std::int64_t row = 0, col = 0;   // the block (t, s) the run holds, |t| x |s| row-major
  };
  std::vector<std::int64_t> offsets;
  std::vector<Run> runs;
};
PartDenseLayout partDenseLayout(const ClusterTree& tree, const BlockTree& blocks, const TreeShare& share,
                                const std::vector<std::int64_t>& whole_offsets, bool symmetric);

/// Throws std::invalid_argument naming `parameter` if the estimate exceeds the host's
/// MemAvailable (when that can be read) or, on_device, the GPU's free memory (cudaMemGetInfo),
/// before anything is allocated.
void checkH2MemoryFits(const H2MemoryEstimate& est, const std::string& parameter, bool on_device = false);

/// True for memory the host cannot read (CudaSpace): the matrix's values live on the GPU, so
/// the pre-allocation checks ask the device's free memory, not the host's.
template <class MemorySpace>
constexpr bool isDeviceOnlyMemory() {
  return !Kokkos::SpaceAccessibility<Kokkos::HostSpace, MemorySpace>::accessible;
}

template <class Device>
class H2Matrix;

/// Throws std::runtime_error naming `what` (e.g. "the kernel") if any stored value of A
/// (bases, transfers, couplings, dense blocks) is NaN or infinite: a non-finite kernel
/// value would otherwise travel silently into every product (and make compression's rank
/// choice meaningless).  One pass over the stored values.
template <class Device>
void requireFiniteValues(const H2Matrix<Device>& A, const std::string& what);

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
  /// (interpolation, later compression and sampling) fill the Views.  dense_offsets: the
  /// dense layout (denseBlockOffsets' format, e.g. congruentDenseBlockOffsets: blocks may
  /// share storage); empty: denseBlockOffsets(tree, blocks, symmetric).  A matrix derived
  /// from another on the same trees (compression) passes the other's denseOffsetHost().
  /// share (sliceH2Matrix): hold only that part of a TreePartition's rows (TreeShare); empty
  /// (no levels): the whole matrix.  A part stores its block rows with pairs of two of its own
  /// rows once (symmetric) and pairs with a row of another part in full, in its row's
  /// orientation; dense_offsets is then over the part's dense CSR.
  H2Matrix(std::shared_ptr<const ClusterTree> tree, std::shared_ptr<const BlockTree> blocks,
           const std::vector<int>& rank_per_node, bool symmetric, int cheb_points = 0,
           bool zero_fill = true, std::vector<index_type> dense_offsets = {}, TreeShare share = {});

  /// The part of a distributed matrix this object holds (whole(): all of it).
  const TreeShare& share() const { return share_; }
  /// A part's halo (empty for the whole matrix): the nodes of other parts whose coefficients
  /// x^ its apply needs (coupling columns at and below the split, and every subtree root when
  /// shared levels hold coupling blocks), ascending; and the points of other parts its dense
  /// blocks read (cluster order, ascending).
  const std::vector<index_type>& haloNodes() const { return halo_nodes_; }
  const std::vector<index_type>& haloPoints() const { return halo_points_; }
  /// The exchanges of a part's apply (the distributed apply; partHatExchange in
  /// FracH2_H2Slice.hpp, the Tpetra adapter), each called once per apply, in this order, so
  /// that the messages travel while the part computes:
  ///  - halo_points() (may be empty: then Xc holds the halo points from the start): the caller
  ///    writes the x of haloPoints() into its Xc now; called just before the dense near field,
  ///    the only phase that reads them (the host apply does its own upsweep before);
  ///  - post(xhat, nv) (may be empty): after the upsweep of the part's own subtrees, the rows of
  ///    its own nodes of xhat hold their x^: send them;
  ///  - receive(xhat, nv): fill rows [hatOffset(t), hatOffset(t) + rank(t)) of xhat (hatSize() x
  ///    >= nv, LayoutLeft, only its first nv columns) for every t in haloNodes() with the
  ///    owners' values.  The host apply computes the part's dense near field between post and
  ///    receive (the GPU path: post and receive back to back).
  struct HatExchange {
    std::function<void()> halo_points;
    std::function<void(const multivector_type& xhat, int nv)> post, receive;
  };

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

  /// Device execution spaces (not the host): vector lanes per team thread in the coupling,
  /// downsweep and near-field kernels of the apply.  The lanes of a thread run over the
  /// columns of a stored row-major block row, so that a warp reads it coalesced (with 1 lane
  /// every thread walks its own row: 32 rows, 32 cache lines per load of a warp).  A power of
  /// two in [1, 32] (Kokkos::Cuda's limit); the default, kDefaultTeamVectorLength, is the
  /// best of the sweep in benchmarks/gpu/README.md.  Host execution spaces always use 1.
  void setTeamVectorLength(int lanes);
  int teamVectorLength() const { return vector_length_; }
  /// 4: the best of the lanes sweep on an H100 at a million points and more (8 about equal,
  /// 16 and 32 slower, 1 about half as fast; benchmarks/gpu/README.md).
  static constexpr int kDefaultTeamVectorLength = 4;
  /// The lanes of the leaf kernel alone (z_t = U_t y^_t + the dense near field: rows of |t| = 64
  /// columns, longer than the coupling blocks' ranks, so it may want more lanes); 0 (the default):
  /// teamVectorLength().  Same rule for the values.
  void setLeafTeamVectorLength(int lanes);
  int leafTeamVectorLength() const { return leaf_vector_length_ > 0 ? leaf_vector_length_ : vector_length_; }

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
  /// The same for a part of a distributed matrix (share()): Xc holds the part's points and
  /// its haloPoints() (the other rows are not read), Z receives the part's rows (the others
  /// are left undefined), `exchange` brings in the halo's x^ (not called for the whole matrix).
  void multiplyClusterOrder(const const_multivector_type& Xc, const multivector_type& Z,
                            const HatExchange& exchange) const;
  void combine(const multivector_type& Z, const multivector_type& Y, double alpha, double beta,
               bool permute) const;
  /// Z = K_sib(level) X in cluster order: only the blocks between the two children of each
  /// cluster of `level` (coupling and dense blocks (t, s) whose ancestors one level below
  /// `level` are the two siblings), everything else as if zero.  The off-diagonal blocks of
  /// the hierarchical factorization (FracH2_HierarchicalFactorization.hpp) are these.  The
  /// whole matrix, on the host (the AVX2/FMA host apply); elsewhere std::logic_error.
  void applySiblingBlocks(const const_multivector_type& Xc, const multivector_type& Z, int level) const;
  /// The classes (stored dense block, orientation) the one-vector host apply multiplies the dense
  /// near field by, each class's pairs as one panel product; 0 where it goes pair by pair (too few
  /// pairs share a block, a part of a distributed matrix, a device, a CPU without AVX2/FMA).
  std::int64_t hostNearFieldClasses() const;
  /// Whether the apply of nv vectors runs as batched vendor GEMMs (FracH2_H2BatchedApply.hpp):
  /// on Kokkos::Cuda, the whole matrix, nv >= kBatchedMinVectors; FRACH2_APPLY_ENGINE=kernels or
  /// =batched in the environment forces either (comparisons, tests).  False on the host.
  bool usesBatchedApply(int nv) const;
  /// The smallest vector count where the batched apply beat the Kokkos kernels at every size
  /// measured (benchmarks/gpu/README.md); one vector stays with the kernels.
  static constexpr int kBatchedMinVectors = 4;

 private:
  /// Host, many vectors: columns [v0, v1) of multiplyClusterOrder with plain loops
  /// (FracH2_H2ApplyHost.hpp), on the calling thread (one column range per host thread) or,
  /// parallel_rows, all columns with the loops over clusters on the host threads.
  /// sibling_level >= 0: only the blocks of applySiblingBlocks(level).
  void multiplyClusterOrderHost(const const_multivector_type& Xc, const multivector_type& Z, int v0, int v1,
                                bool parallel_rows, const HatExchange* exchange = nullptr,
                                int sibling_level = -1) const;
  /// pair_buffer = false: not the pair buffer w_ (the batched apply reads mirrors in place).
  void ensureWorkspace(int nv, bool pair_buffer = true) const;
  /// Host, one vector: the dense near field by classes of blocks sharing storage (congruent
  /// blocks of a grid), built on first use; null where the classes are too small to pay
  /// (FracH2_H2ApplyHost.hpp).
  const detail::HostNearFieldPlan* hostNearFieldPlan() const;
  void checkShapes(const const_multivector_type& X, const multivector_type& Y) const;

  std::shared_ptr<const ClusterTree> tree_;
  std::shared_ptr<const BlockTree> blocks_;
  TreeShare share_;
  std::vector<index_type> halo_nodes_, halo_points_;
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
  mutable std::shared_ptr<const detail::HostNearFieldPlan> near_plan_;  // hostNearFieldPlan()
  mutable std::shared_ptr<H2BatchedApply<Device>> batched_;              // usesBatchedApply(): built on first use
  int vector_length_ = kDefaultTeamVectorLength;  // setTeamVectorLength
  int leaf_vector_length_ = 0;                     // setLeafTeamVectorLength (0: vector_length_)
};

/// The inputs and stored values of the whole matrix A (host memory) for a device library
/// (FracH2_DeviceMatrix.hpp: loadDeviceMatrix).  The pointers are A's: keep A alive while the
/// library copies them (it does so inside its create function).
template <class Device>
H2MatrixArrays h2MatrixArrays(const H2Matrix<Device>& A) {
  static_assert(Kokkos::SpaceAccessibility<Kokkos::HostSpace, typename Device::memory_space>::accessible,
                "h2MatrixArrays: the matrix must be in host-accessible memory");
  if (!A.share().whole())
    throw std::invalid_argument("frach2::h2MatrixArrays: a part of a distributed matrix (a device holds whole matrices)");
  H2MatrixArrays a;
  a.tree = A.clusterTreePtr();
  a.blocks = A.blockTreePtr();
  a.ranks = A.rankHost();
  a.symmetric = A.isSymmetric();
  a.cheb_points = A.chebPoints();
  a.dense_offsets = A.denseOffsetHost();
  a.basis = A.basis().data();
  a.basis_size = static_cast<std::int64_t>(A.basis().extent(0));
  const int levels = A.clusterTree().numLevels();
  for (int l = 0; l < levels; ++l) {
    a.coupling_offsets.push_back(A.couplingOffsetHost(l));
    a.transfer.push_back(A.transfer(l).data());
    a.transfer_size.push_back(static_cast<std::int64_t>(A.transfer(l).extent(0)));
    a.coupling.push_back(A.coupling(l).data());
    a.coupling_size.push_back(static_cast<std::int64_t>(A.coupling(l).extent(0)));
  }
  a.dense = A.dense().data();
  a.dense_size = static_cast<std::int64_t>(A.dense().extent(0));
  return a;
}

/// The host's H2 matrix is compiled into libfrach2_core (FracH2_H2MatrixHost.cpp); the member
/// definitions (FracH2_H2Matrix_def.hpp: the constructor, the apply and its kernels) are the
/// engine's, included by its builders and by the device libraries that instantiate other devices.
/// (FRACH2_DEVICE_PATHS_ON_HOST: a test that compiles the apply's GPU branches for the host.)
#if !(defined(FRACH2_DEVICE_PATHS_ON_HOST) && FRACH2_DEVICE_PATHS_ON_HOST)
extern template class H2Matrix<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>;
extern template void requireFiniteValues(
    const H2Matrix<Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>>& A, const std::string& what);
#endif

}  // namespace frach2

#endif
