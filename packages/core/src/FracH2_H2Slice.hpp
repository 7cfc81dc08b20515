// FracH2_H2Slice.hpp -- one part of a distributed H^2 matrix, cut from the whole one.
//
//   H2Matrix<Device> sliceH2Matrix(const H2Matrix<Device>& A, const TreePartition& partition, int part);
//
// The result holds what part `part` of the partition needs for its rows of A x (TreeShare,
// FracH2_TreePartition.hpp): the leaf bases of its leaves, the transfers of its subtrees (and
// every transfer of the shared levels at and above the split), the coupling blocks of its block
// rows at every level (the shared levels' rows in full: they are computed by every part alike),
// and the dense blocks of its leaves.  A symmetric A stores each pair once; a part does so for
// pairs of two of its own rows, and stores a pair with another part's row in its own row's
// orientation (the other part holds the transposed copy): the blocks along the parts'
// boundaries are held twice in all, everything else once.  Dense blocks that share storage
// in A (congruent translates) share it in the part.
//
// Its apply (H2Matrix::multiplyClusterOrder with an exchange) needs the x of haloPoints() and
// the x^ of haloNodes() from the other parts; FracH2's Tpetra H2Operator does that exchange
// with Tpetra Imports (packages/tpetra), the core tests by copying between parts in one process.
//
// STILL TO COME (issue 11 item 2): building and compressing each part directly, so that no
// rank ever holds the whole A; today the whole A is built first and the part cut from it.
#ifndef FRACH2_H2SLICE_HPP
#define FRACH2_H2SLICE_HPP

#include <cstdint>
#include <cstring>
#include <map>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_H2Matrix.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {

template <class Device>
H2Matrix<Device> sliceH2Matrix(const H2Matrix<Device>& A, const TreePartition& partition, int part) {
  using index_type = std::int64_t;
  if (A.numRows() == 0) throw std::invalid_argument("frach2::sliceH2Matrix: the matrix is empty");
  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  if (partition.point_begin.empty() || partition.point_begin.back() != T.numPoints())
    throw std::invalid_argument("frach2::sliceH2Matrix: the partition is not of this matrix's tree");
  const TreeShare sh = shareOf(T, partition, part);
  const int L = T.leafLevel();
  const bool sym = A.isSymmetric();
  const auto& rank = A.rankHost();

  // Dense layout of the part: one run per distinct (stored block of A, transposed?) pair;
  // pairs of two of the part's rows take their partner's run.
  const index_type lvL = ClusterTree::levelBegin(L);
  struct Source {
    index_type from;  // offset in A's storage
    bool transposed;  // A holds (s, t): copy its transpose
    index_type rows, cols;
  };
  std::vector<index_type> doff;
  std::vector<Source> dsrc;  // per run of the part's storage
  {
    std::map<std::pair<index_type, bool>, index_type> run;
    index_type next = 0;
    const auto& aoff = A.denseOffsetHost();
    for (index_type t = sh.row_begin[L]; t < sh.row_end[L]; ++t)
      for (index_type g = B.denseRowPtr()[t - lvL]; g < B.denseRowPtr()[t - lvL + 1]; ++g) {
        const index_type s = B.denseCol()[g];
        const bool paired = sym && sh.ownsRow(L, s);
        const bool transposed = sym && s < t && !paired;
        const auto key = std::make_pair(aoff[g], transposed);
        auto it = run.find(key);
        if (it == run.end()) {
          if (paired && s < t)
            throw std::logic_error("frach2::sliceH2Matrix: the partner of a paired dense block is missing");
          it = run.emplace(key, next).first;
          dsrc.push_back({aoff[g], transposed, T.size(t), T.size(s)});
          next += T.size(t) * T.size(s);
        }
        doff.push_back(it->second);
      }
    doff.push_back(next);
  }

  H2Matrix<Device> P(A.clusterTreePtr(), A.blockTreePtr(), rank, sym, A.chebPoints(), false, doff, sh);

  // Host copies of A's storage, the part's storage filled on the host, then copied over.
  auto copyBlock = [](const double* src, bool transposed, index_type rows, index_type cols, double* dst) {
    if (!transposed) {
      std::memcpy(dst, src, sizeof(double) * rows * cols);
      return;
    }
    for (index_type a = 0; a < rows; ++a)  // src is cols x rows row-major
      for (index_type b = 0; b < cols; ++b) dst[a * cols + b] = src[b * rows + a];
  };
  {  // dense
    auto a = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.dense());
    auto p = Kokkos::create_mirror_view(P.dense());
    index_type at = 0;
    for (const Source& src : dsrc) {
      copyBlock(a.data() + src.from, src.transposed, src.rows, src.cols, p.data() + at);
      at += src.rows * src.cols;
    }
    Kokkos::deep_copy(P.dense(), p);
  }
  {  // leaf bases of the part's leaves: one contiguous run of A's
    auto a = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basis());
    auto aoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basisOffset());
    auto p = Kokkos::create_mirror_view(P.basis());
    const index_type i0 = sh.row_begin[L] - lvL;
    if (p.extent(0) > 0) std::memcpy(p.data(), a.data() + aoff(i0), sizeof(double) * p.extent(0));
    Kokkos::deep_copy(P.basis(), p);
  }
  for (int l = 1; l <= L; ++l) {  // transfers: one contiguous run per level
    auto a = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transfer(l));
    auto aoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transferOffset(l));
    auto p = Kokkos::create_mirror_view(P.transfer(l));
    const index_type i0 = sh.transfer_begin[l] - ClusterTree::levelBegin(l);
    if (p.extent(0) > 0) std::memcpy(p.data(), a.data() + aoff(i0), sizeof(double) * p.extent(0));
    Kokkos::deep_copy(P.transfer(l), p);
  }
  for (int l = 0; l <= L; ++l) {  // couplings: every entry with storage of its own in the part
    const auto& ptr = B.couplingRowPtr(l);
    const auto& col = B.couplingCol(l);
    if (col.empty()) continue;
    const index_type lv = ClusterTree::levelBegin(l);
    auto a = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.coupling(l));
    auto p = Kokkos::create_mirror_view(P.coupling(l));
    const auto& aoff = A.couplingOffsetHost(l);
    const auto& poff = P.couplingOffsetHost(l);
    const index_type gfirst = ptr[sh.row_begin[l] - lv];
    for (index_type t = sh.row_begin[l]; t < sh.row_end[l]; ++t)
      for (index_type g = ptr[t - lv]; g < ptr[t - lv + 1]; ++g) {
        const index_type s = col[g];
        const bool paired = sym && sh.ownsRow(l, s);
        if (paired && s < t) continue;  // the partner's storage
        copyBlock(a.data() + aoff[g], sym && s < t, rank[t], rank[s], p.data() + poff[g - gfirst]);
      }
    Kokkos::deep_copy(P.coupling(l), p);
  }
  return P;
}

}  // namespace frach2

#endif
