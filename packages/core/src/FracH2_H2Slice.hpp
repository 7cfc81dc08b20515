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
// Building and compressing each part directly, so that no rank ever holds the whole matrix:
// buildCompressedH2MatrixPart (FracH2_BuildCompressedH2.hpp); this slice is its reference in tests.
#ifndef FRACH2_H2SLICE_HPP
#define FRACH2_H2SLICE_HPP

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include <Kokkos_Core.hpp>

#include "FracH2_H2Matrix_def.hpp"
#include "FracH2_PartExchange.hpp"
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

  const index_type lvL = ClusterTree::levelBegin(L);
  const PartDenseLayout layout = partDenseLayout(T, B, sh, A.denseOffsetHost(), sym);
  const std::vector<index_type>& doff = layout.offsets;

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
    for (const PartDenseLayout::Run& r : layout.runs)
      copyBlock(a.data() + r.from, r.transposed, T.size(r.row), T.size(r.col), p.data() + r.at);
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

/// The x^ exchange of a part's apply (H2Matrix::HatExchange::receive) over a PartExchange, for parts built
/// or sliced on `partition` (collective: every part creates its own, and every apply calls it on
/// every part alike).  Created once: each part tells the owners which of their x^ it needs (its
/// haloNodes()); per apply each owner sends those rows of x^, one message per part.  Host
/// copies of x^ on the way (for tests and checks; the Tpetra operator uses its Imports).
template <class Device>
typename H2Matrix<Device>::HatExchange partHatExchange(const H2Matrix<Device>& A, const TreePartition& partition,
                                                       PartExchange& ex) {
  using index_type = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  const int P = ex.parts(), me = ex.part();
  using Exchange = typename H2Matrix<Device>::HatExchange;
  if (A.share().whole() && P == 1) {  // the whole matrix: nothing to bring in
    Exchange none;
    none.receive = [](const MV&, int) {};
    return none;
  }
  if (P != partition.parts || A.share().part != me || A.share().parts != P)
    throw std::invalid_argument("frach2::partHatExchange: the matrix is not this exchange's part of the partition");
  struct State {
    std::vector<std::vector<index_type>> wanted;  // per part p: the nodes p wants from this part
    std::vector<std::vector<index_type>> mine;    // per part p: my halo nodes p owns
    std::vector<index_type> hoff;
    std::vector<int> rank;
  };
  auto st = std::make_shared<State>();
  st->mine.assign(P, {});
  for (index_type t : A.haloNodes()) st->mine.at(partition.ownerOf(t)).push_back(t);
  std::vector<std::vector<double>> req(P);
  for (int p = 0; p < P; ++p)
    for (index_type t : st->mine[p]) req[p].push_back(static_cast<double>(t));
  const auto got = ex.allToAll(req);
  st->wanted.assign(P, {});
  for (int p = 0; p < P; ++p)
    for (double v : got[p]) st->wanted[p].push_back(static_cast<index_type>(v));
  {
    auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.hatOffset());
    st->hoff.assign(h.data(), h.data() + h.extent(0));
  }
  st->rank = A.rankHost();
  PartExchange* exp = &ex;
  Exchange exchange;  // (one blocking allToAll in receive: no post, Xc holds the halo points)
  exchange.receive = [st, exp, P, me](const MV& xhat, int nv) {
    auto xh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), xhat);
    std::vector<std::vector<double>> send(P);
    for (int p = 0; p < P; ++p) {
      if (p == me) continue;
      for (index_type t : st->wanted[p])
        for (int v = 0; v < nv; ++v)
          for (int a = 0; a < st->rank[t]; ++a) send[p].push_back(xh(st->hoff[t] + a, v));
    }
    const auto recv = exp->allToAll(send);
    for (int p = 0; p < P; ++p) {
      std::size_t at = 0;
      for (index_type t : st->mine[p])
        for (int v = 0; v < nv; ++v)
          for (int a = 0; a < st->rank[t]; ++a) xh(st->hoff[t] + a, v) = recv[p].at(at++);
    }
    Kokkos::deep_copy(xhat, xh);
  };
  return exchange;
}

/// The owner of point `c` (cluster order) in `partition`.
inline int pointOwner(const TreePartition& partition, std::int64_t c) {
  const auto it = std::upper_bound(partition.point_begin.begin(), partition.point_begin.end(), c);
  return static_cast<int>(it - partition.point_begin.begin()) - 1;
}

/// Z = A X for a part A of a distributed matrix over a PartExchange, both exchanges included:
/// the x of the part's haloPoints() (from their owners) and its halo x^ (partHatExchange).  For
/// the engine's own distributed algorithms (the distributed approximate inverse, its sampling);
/// the Tpetra adapter applies with Tpetra Imports instead.  Construction and every apply are
/// collective (every part alike).  X and Z are full-length (N rows, cluster order): apply reads
/// the part's rows of X only and writes the part's rows of Z, setting the others to 0.  The
/// whole matrix (one part): A's own apply.  Host-accessible memory only.
template <class Device>
class PartApply {
 public:
  using index_type = std::int64_t;
  using MV = typename H2Matrix<Device>::multivector_type;
  using CMV = typename H2Matrix<Device>::const_multivector_type;

  PartApply(const H2Matrix<Device>& A, const TreePartition* partition, PartExchange* ex) : A_(&A) {
    if (A.share().whole()) return;
    if (!partition || !ex) throw std::invalid_argument("frach2::PartApply: a part needs its partition and exchange");
    if constexpr (!kHost)  // (the same on every part: thrown by all alike)
      throw std::invalid_argument("frach2::PartApply: a part of a distributed matrix applies in host memory only");
    ex_ = ex;
    P_ = ex->parts();
    me_ = ex->part();
    pb_ = A.share().point_begin;
    pe_ = A.share().point_end;
    hat_ = partHatExchange(A, *partition, *ex);
    mine_.assign(P_, {});
    for (index_type c : A.haloPoints()) mine_.at(pointOwner(*partition, c)).push_back(c);
    std::vector<std::vector<double>> req(P_);
    for (int p = 0; p < P_; ++p)
      for (index_type c : mine_[p]) req[p].push_back(static_cast<double>(c));
    const auto got = ex->allToAll(req);
    wanted_.assign(P_, {});
    for (int p = 0; p < P_; ++p)
      for (double v : got[p]) wanted_[p].push_back(static_cast<index_type>(v));
  }

  bool whole() const { return ex_ == nullptr; }
  index_type rowBegin() const { return whole() ? 0 : pb_; }
  index_type rowEnd() const { return whole() ? A_->numRows() : pe_; }

  void apply(const CMV& X, const MV& Z) const {
    if (whole()) {
      A_->applyClusterOrder(X, Z);
      return;
    }
    if constexpr (kHost) applyPart(X, Z);
  }

 private:
  static constexpr bool kHost =
      Kokkos::SpaceAccessibility<Kokkos::HostSpace, typename Device::memory_space>::accessible;
  void applyPart(const CMV& X, const MV& Z) const {
    const index_type n = A_->numRows();
    const int nv = static_cast<int>(X.extent(1));
    if (static_cast<int>(work_.extent(1)) < nv || static_cast<index_type>(work_.extent(0)) != n)
      work_ = MV("frach2::part_apply::x", n, nv);
    auto w = Kokkos::subview(work_, Kokkos::ALL(), std::make_pair(0, nv));
    for (int v = 0; v < nv; ++v)
      for (index_type i = pb_; i < pe_; ++i) w(i, v) = X(i, v);
    std::vector<std::vector<double>> send(P_);
    for (int p = 0; p < P_; ++p)
      for (index_type c : wanted_[p])
        for (int v = 0; v < nv; ++v) send[p].push_back(X(c, v));
    const auto recv = ex_->allToAll(send);
    for (int p = 0; p < P_; ++p) {
      if (recv[p].size() != mine_[p].size() * static_cast<std::size_t>(nv))
        throw std::logic_error("frach2::PartApply: a part sent another number of halo values than asked for");
      std::size_t at = 0;
      for (index_type c : mine_[p])
        for (int v = 0; v < nv; ++v) w(c, v) = recv[p][at++];
    }
    A_->multiplyClusterOrder(CMV(w), Z, hat_);
    for (int v = 0; v < nv; ++v) {
      for (index_type i = 0; i < pb_; ++i) Z(i, v) = 0.0;
      for (index_type i = pe_; i < n; ++i) Z(i, v) = 0.0;
    }
  }
  const H2Matrix<Device>* A_ = nullptr;
  PartExchange* ex_ = nullptr;
  int P_ = 1, me_ = 0;
  index_type pb_ = 0, pe_ = 0;
  typename H2Matrix<Device>::HatExchange hat_;
  std::vector<std::vector<index_type>> mine_, wanted_;  // halo points per owner; points each part wants from me
  mutable MV work_;
};

}  // namespace frach2

#endif
