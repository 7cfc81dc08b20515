// FracH2_CompressCore.hpp -- CompressCore, the working state of one compression of an H^2
// matrix's low-rank part: the factors of the four stages per node, their offsets, the ranks,
// and (for a part of a distributed matrix) the partition it runs on.  Both builders drive it
// alike: compress(A) over a stored matrix (FracH2_CompressRefinement.hpp) and the lean build
// over blocks regenerated from the kernel (FracH2_BuildCompressedH2.hpp); they differ only in
// where the raw blocks come from (the fetch functions the stages take).
//
// ALGORITHM (notation: r0_t input rank, r1_t orthonormal rank, k_t compressed rank)
// The struct is declared here with its small members; each stage is defined, and its step
// described, in its own header:
//   1 orthogonalise (upsweep)     FracH2_CompressOrthogonalize.hpp
//   2 block-row weights           FracH2_CompressWeights.hpp     (QR or Gram, downsweep)
//   3 truncation (upsweep)        FracH2_CompressTruncation.hpp  (and the rank criterion)
//   4 projection, the output      FracH2_CompressProjection.hpp
//   on one part of a partition    FracH2_CompressDistributed.hpp
//
// EXECUTION: kernel evaluations (grids, bases, transfers, coupling blocks, dense blocks)
// run as Kokkos kernels in Device's execution space.  The small dense QR/SVD per node
// run on the HOST through Eigen in this first version, batched per level (or per chunk of
// a level) as hostParallelFor over all host cores (std::thread: Debian's Kokkos has only the
// Serial backend); their data live in host Views (Device data are mirrored).  A GPU version
// would call the vendor's batched QR/SVD instead (cuSOLVER / cuBLAS batched, on the Views' memory).
// The two largest batches of products, the Gram weights' rows and the projection of the coupling
// blocks, run as Kokkos team kernels in Device's execution space where
// CompressionParams::linear_algebra says so (by default on a GPU; FracH2_CompressDevice.hpp):
// then only the class products and the projectors go up to the device and the Gram pool comes
// back once for the truncation.
#ifndef FRACH2_COMPRESS_CORE_HPP
#define FRACH2_COMPRESS_CORE_HPP

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_CompressionParams.hpp"
#include "FracH2_CompressWorkspace.hpp"
#include "FracH2_H2Build.hpp"  // PrimaryBlocks
#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {
namespace detail {
/// Working state of one compression (host).
struct CompressCore {
  const ClusterTree* T = nullptr;
  const BlockTree* B = nullptr;
  bool symmetric = true;
  int L = 0, top = -1;
  i64 nn = 0;
  std::vector<int> r0, r1, w, k;
  std::vector<i64> q_off, R_off, E1_off;  // per node (size nn+1)
  /// Truncation factors per node (row-major): G_t (k_t x r1_t: new basis in the orthonormal
  /// one) and P_t ((k_c1 + k_c2) x k_t: the new transfers of t's children, stacked).
  std::vector<std::vector<double>> Gn, Pn;
  /// Block-row weights Z_t (r1_t x w_t, row-major) per node, from the downsweep (QR weights).
  std::vector<std::vector<double>> Zn;
  bool gram = false;  ///< CompressionParams::gramWeights() (configure)
  /// The Gram rows and the projection in Device's execution space (FracH2_CompressDevice.hpp;
  /// buildCompressedH2Matrix sets it from CompressionParams::linear_algebra).
  bool device_la = false;
  double device_work_bytes = 256e6;  ///< CompressionParams::device_work_bytes
  /// Optional (compressPass: the input's stored blocks, host-readable): block rq of level l where it
  /// is stored, and whether it is stored as its transpose (r0_col x r0_row).  The projection then
  /// reads the blocks in place instead of copying each chunk into `raw` (the refinement pass, where
  /// every block is its own class: the copy and its fresh pages were most of its projection).
  std::function<const double*(int, const BlockReq&, bool&)> stored_block;
  /// gram: the G_t of this part's rows (levels top..L) in one huge-page pool (per-node vectors
  /// made every first touch a 4 KB page fault: benchmarks/compression.md), each its
  /// lower triangle by rows, r1_t (r1_t + 1) / 2 values (half the memory; unpacked into thread
  /// scratch where used, O(r^2) next to the O(r^3) products).
  HostVals Zg;
  std::vector<i64> zg_off;
  /// G_t (r1_t x r1_t, row-major, symmetric) into `full`.
  void unpackGram(i64 t, double* full) const {
    const int n = r1[t];
    const double* g = Zg.data() + zg_off[t];
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) full[i64(i) * n + j] = full[i64(j) * n + i] = g[i64(i) * (i + 1) / 2 + j];
  }
  void packGram(i64 t, const double* full) {
    const int n = r1[t];
    double* g = Zg.data() + zg_off[t];
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) g[i64(i) * (i + 1) / 2 + j] = full[i64(i) * n + j];
  }
  /// The weights (Z_t or G_t), once the truncation has used them.
  void releaseWeights() {
    std::vector<std::vector<double>>().swap(Zn);
    Zg = HostVals();
  }
  /// The settings a compression takes from its parameters.
  void configure(const CompressionParams& p, CompressionStats& st) {
    chunk_bytes = p.chunk_bytes;
    kappa = p.kappa;
    gram = p.gramWeights();
    device_work_bytes = p.device_work_bytes;
    st.gram_weights = gram;
  }
  /// > 0: each Z_t is cut to the columns of a pivoted QR whose remainder has Frobenius norm
  /// <= z_drop (memory: Z is the largest workspace).  The singular values the truncation
  /// compares with tau then move by <= z_drop^2 / (2 tau) and D by <= r1_t z_drop^2 per node;
  /// buildCompressedH2Matrix sets z_drop = 1e-3 x a lower bound of every tau it may try.
  double z_drop = 0;
  i64 shared_nodes = 0;  // nodes whose Q/R live in a congruent node's storage (orthogonalize)
  HostVals Q, R, E1;
  HostVals raw, til, gprod;
  double norm2_far = 0, norm2_dense = 0;
  double chunk_bytes = 256e6;
  /// Non-null (buildCompressedH2Matrix(Part), a translation-invariant kernel): the node classes
  /// of orthogonalize's sharing (a part: blockCongruence); congruent coupling blocks are then
  /// evaluated and transformed once per chunk (CongruentBlocks).  The counts: blocks the four stages asked
  /// for, blocks evaluated.
  const std::vector<i64>* block_congruence = nullptr;
  i64 blocks_requested = 0, blocks_evaluated = 0;

  // ---- distributed: one part of a TreePartition (setPartition; absent: the whole matrix).
  // Every stage runs over the part's rows of each level (TreeShare: its subtrees, and the shared
  // levels above the split on every part alike); the factors of other parts' clusters that it
  // needs (need[part]: the split level's nodes for the shared upsweeps, the coupling columns of
  // its rows for S~ and the projection) come through `exchange`.  Sums over nodes (norms, the
  // dropped energy) add the shared levels on part 0 only.
  const TreePartition* partition = nullptr;
  PartExchange* exchange = nullptr;
  std::vector<TreeShare> shares;          // of every part
  std::vector<std::vector<i64>> need;     // per part q: the other parts' nodes whose factors q needs
  std::vector<char> present;              // this part stores factors of node t (its row or needed)
  int me = 0;

  bool distributed() const { return partition != nullptr && partition->parts > 1; }
  i64 rowBegin(int l) const { return distributed() ? shares[me].row_begin[l] : ClusterTree::levelBegin(l); }
  i64 rowEnd(int l) const { return distributed() ? shares[me].row_end[l] : ClusterTree::levelEnd(l); }
  bool isRow(i64 t) const {
    const int l = ClusterTree::levelOf(t);
    return t >= rowBegin(l) && t < rowEnd(l);
  }
  /// Whether this part adds level l's contributions to sums over all parts.
  bool countsLevel(int l) const { return !distributed() || l >= partition->level || me == 0; }
  int splitLevel() const { return distributed() ? partition->level : 0; }
  /// Index of level-l CSR entry g among this part's entries (its H2Matrix's numbering).
  i64 localEntry(int l, i64 g) const {
    return g - B->couplingRowPtr(l)[rowBegin(l) - ClusterTree::levelBegin(l)];
  }

  /// The level-l blocks with storage of their own among this part's rows (its H2Matrix's rule:
  /// a symmetric pair once when both rows are its own, a pair across parts in its row's
  /// orientation), as primaryBlocks.
  PrimaryBlocks primaryBlocksOf(int l) const {
    const auto& ptr = B->couplingRowPtr(l);
    const auto& col = B->couplingCol(l);
    const i64 lv = ClusterTree::levelBegin(l);
    PrimaryBlocks P;
    for (i64 t = rowBegin(l); t < rowEnd(l); ++t)
      for (i64 g = ptr[t - lv]; g < ptr[t - lv + 1]; ++g) {
        if (symmetric && col[g] < t && isRow(col[g])) continue;  // shares the storage of (s, t)
        P.block.push_back(g);
        P.row.push_back(t);
      }
    return P;
  }
  /// Whether this part stores level-l block (t, s) of its row t as the transpose of (s, t).
  bool readsTransposed(i64 t, i64 s) const { return symmetric && s < t && isRow(s); }

  // ---------------------------------------------------------------- distributed
  // (FracH2_CompressDistributed.hpp)
  /// Call after init(): this core computes part `part` of P (every part calls it alike).
  void setPartition(const TreePartition& P, int part, PartExchange* ex);
  /// The congruence classes a part may use: a node shares the factors of the first of ITS rows
  /// in the same class whose children share storage with its own children (a shared node's
  /// R and E' are only those of another if the children's R are the same numbers: the QR of a
  /// rank-deficient leaf basis is not unique, so the factors of congruent nodes computed apart,
  /// on two parts, differ); needed nodes of other parts keep their own.  The whole matrix:
  /// `congruent` itself (there every class is closed under children).
  std::vector<i64> localCongruence(const std::vector<i64>& congruent) const;
  /// The classes congruent coupling blocks are formed with on a part (block_congruence): every
  /// node at and below the split by its OWNER's localCongruence (a needed node's factors come from
  /// its owner, the same numbers within the owner's classes), every node of the shared levels its
  /// own class (those are computed by every part alike and must not take one part's rounding of
  /// a translate).  `congruent`: the input of localCongruence.  The whole matrix: `congruent`.
  std::vector<i64> blockCongruence(const std::vector<i64>& congruent) const;
  /// Sends, for every part q, the factor (size(t) values at src(t)) of each of this part's nodes
  /// in need[q]; receives those of need[me] into dst(t).  keep(t): only nodes it accepts (both
  /// sides apply it alike).  Collective; nothing for the whole matrix.
  template <class SizeFn, class SrcFn, class DstFn, class KeepFn>
  void exchangeNeeded(SizeFn&& size, SrcFn&& src, DstFn&& dst, KeepFn&& keep);
  /// v[t] of every node at or below the split from its owner (v of this part's rows given).
  void gatherOwned(std::vector<int>& v);

  void init(const ClusterTree& tree, const BlockTree& blocks, bool sym, const std::vector<int>& in_rank) {
    T = &tree;
    B = &blocks;
    symmetric = sym;
    L = tree.leafLevel();
    nn = tree.numNodes();
    top = -1;
    for (int l = 0; l <= L; ++l)
      if (blocks.numCoupling(l) > 0) { top = l; break; }
    r0 = in_rank;
    present.assign(nn, 1);
    r1.assign(nn, 0);
    w.assign(nn, 0);
    k.assign(nn, 0);
    if (top < 0) return;
    for (int l = L; l >= top; --l)
      for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t)
        r1[t] = l == L ? static_cast<int>(std::min<i64>(tree.size(t), r0[t]))
                       : std::min(r1[2 * t + 1] + r1[2 * t + 2], r0[t]);
  }
  bool active(i64 t) const { return top >= 0 && ClusterTree::levelOf(t) >= top; }
  /// Frees the factors and buffers of the four stages (the ranks stay, for rankStats).
  void releaseWorkspace() {
    Q = R = E1 = H = raw = til = gprod = HostVals();
    releaseWeights();
    std::vector<std::vector<double>>().swap(Gn);
    std::vector<std::vector<double>>().swap(Pn);
    releaseFreedHeap();
  }
  i64 leafBegin() const { return ClusterTree::levelBegin(L); }

  // ---------------------------------------------------------------- 1 orthogonalise
  // (FracH2_CompressOrthogonalize.hpp)
  /// leafBasis(t): const double* to U_t (|t| x r0_t); transfers(l) prepares level l and
  /// transfer(c): const double* to E_c (r0_c x r0_parent) of node c at level l.
  /// congruent (optional, congruentNodes): nodes whose input bases and transfers are equal
  /// because their subtrees are translates (interpolation bases); Q_t, R_t and the new
  /// transfers E'_c of t's children are then computed and stored once per class: the offsets
  /// of a node point to its representative's storage.  Only valid where the input bases
  /// depend on geometry alone (buildCompressedH2Matrix), not for compress(A).
  template <class LeafFn, class PrepFn, class TransferFn>
  void orthogonalize(LeafFn&& leafBasis, PrepFn&& prepareTransfers, TransferFn&& transfer,
                     const std::vector<i64>* congruent = nullptr);

  // ---------------------------------------------------------------- 2 weights (downsweep)
  // (FracH2_CompressWeights.hpp)
  /// fetch(l, reqs, out): writes the raw blocks (r0_row x r0_col) at out + req.off.
  template <class Device, class FetchFn>
  void weights(FetchFn&& fetch, double& t_kernel, double& t_la);

  // ---------------------------------------------------------------- 3 truncation (upsweep)
  // (FracH2_CompressTruncation.hpp)
  /// One upsweep at threshold tau; returns D (dropped sigma^2).  Fills k, G, P.
  double truncate(double tau);
  /// Threshold search (see the rank criterion in FracH2_CompressTruncation.hpp).
  double kappa = 8.0;
  void chooseRanks(double eps, CompressionStats& st, double tau_fixed = -1.0, double norm2_fixed = -1.0);

  // ---------------------------------------------------------------- 4 output
  // (FracH2_CompressProjection.hpp)
  /// H_t = G_t R_t (k_t x r0_t): maps a raw block's row space to the new basis.
  std::vector<i64> H_off;
  HostVals H;
  void makeProjectors();
  /// Fill the low-rank part of `out` (ranks k): leaf bases Q_t G_t^T, transfers from P,
  /// couplings S' = H_t S H_s^T from fetch(); dense is the caller's.
  /// device_fetch (optional; with device_la): (l, reqs) -> a Device View holding the raw blocks
  /// at their .off; the projection then runs in Device's execution space and writes `out` there.
  template <class Device, class FetchFn, class DeviceFetchFn = std::nullptr_t>
  void fillOutput(H2Matrix<Device>& out, FetchFn&& fetch, double& t_kernel, double& t_la,
                  DeviceFetchFn&& device_fetch = nullptr);

  std::vector<int> outputRanks() const {
    std::vector<int> r(nn, 0);
    for (i64 t = 0; t < nn; ++t) r[t] = active(t) ? k[t] : 0;
    return r;
  }

  void rankStats(CompressionStats& st) const {
    st.top_level = top;
    st.rank_min.assign(L + 1, 0);
    st.rank_max.assign(L + 1, 0);
    st.rank_mean.assign(L + 1, 0.0);
    st.input_rank_max.assign(L + 1, 0);
    st.ortho_rank_max.assign(L + 1, 0);
    for (int l = 0; l <= L; ++l) {
      int mn = std::numeric_limits<int>::max(), mx = 0;
      double sum = 0;
      for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t) {
        const int kt = active(t) ? k[t] : 0;
        mn = std::min(mn, kt);
        mx = std::max(mx, kt);
        sum += kt;
        st.input_rank_max[l] = std::max(st.input_rank_max[l], r0[t]);
        st.ortho_rank_max[l] = std::max(st.ortho_rank_max[l], r1[t]);
      }
      st.rank_min[l] = mn;
      st.rank_max[l] = mx;
      st.rank_mean[l] = sum / double(ClusterTree::levelSize(l));
    }
  }
};

}  // namespace detail
}  // namespace frach2

#endif
