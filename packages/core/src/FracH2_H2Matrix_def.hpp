// FracH2_H2Matrix_def.hpp -- the definitions of H2Matrix's members (the constructor, memory and
// structure statistics, the finite-value check) and, in FracH2_H2Apply.hpp, its apply.  Not
// installed: the host's instantiation is compiled into libfrach2_core (FracH2_H2MatrixHost.cpp);
// the engine's builders and the device libraries include this file.
#ifndef FRACH2_H2MATRIX_DEF_HPP
#define FRACH2_H2MATRIX_DEF_HPP

#include "FracH2_H2Matrix.hpp"
#include "FracH2_H2BlockKernels.hpp"

namespace frach2 {

namespace detail {
/// The team vector lengths H2Matrix accepts: a power of two in [1, 32] (Kokkos::Cuda's limit).
inline void checkTeamVectorLength(int lanes, const char* who, const char* alternative = "") {
  if (lanes < 1 || lanes > 32 || (lanes & (lanes - 1)) != 0)
    throw std::invalid_argument(std::string("frach2::H2Matrix::") + who + ": lanes = " + std::to_string(lanes) +
                                ", expected " + alternative + "a power of two in [1, 32]");
}
}  // namespace detail

template <class Device>
void H2Matrix<Device>::setTeamVectorLength(int lanes) {
  detail::checkTeamVectorLength(lanes, "setTeamVectorLength");
  vector_length_ = lanes;
}

template <class Device>
void H2Matrix<Device>::setLeafTeamVectorLength(int lanes) {
  if (lanes != 0) detail::checkTeamVectorLength(lanes, "setLeafTeamVectorLength", "0 (the team vector length) or ");
  leaf_vector_length_ = lanes;
}


template <class Device>
H2Matrix<Device>::H2Matrix(std::shared_ptr<const ClusterTree> tree,
                           std::shared_ptr<const BlockTree> blocks,
                           const std::vector<int>& rank_per_node, bool symmetric,
                           int cheb_points, bool zero_fill, std::vector<index_type> dense_offsets,
                           TreeShare share)
    : tree_(std::move(tree)), blocks_(std::move(blocks)), share_(std::move(share)), symmetric_(symmetric),
      cheb_points_(cheb_points) {
  if (!tree_ || !blocks_) throw std::invalid_argument("frach2::H2Matrix: null tree");
  const ClusterTree& T = *tree_;
  const BlockTree& B = *blocks_;
  const index_type nn = T.numNodes();
  if (static_cast<index_type>(rank_per_node.size()) != nn)
    throw std::invalid_argument("frach2::H2Matrix: rank_per_node must have one entry per node");
  num_levels_ = T.numLevels();
  const int L = T.leafLevel();
  if (share_.row_begin.empty()) share_ = wholeTreeShare(T);
  if (static_cast<int>(share_.row_begin.size()) != num_levels_)
    throw std::invalid_argument("frach2::H2Matrix: the TreeShare is not of this tree");
  const TreeShare& sh = share_;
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

  // Leaf bases (of the leaves whose rows this part holds).
  const index_type lb = sh.row_begin[L], nl = sh.numRows(L);
  std::vector<index_type> boff(nl + 1, 0);
  for (index_type i = 0; i < nl; ++i) boff[i + 1] = boff[i] + T.size(lb + i) * rank_h_[lb + i];
  basis_off_ = detail::toDevice<memory_space>(boff, "frach2::basis_offset");
  basis_ = alloc("frach2::basis", boff[nl]);

  // Transfers (level 0 has none).
  transfer_.resize(num_levels_);
  transfer_off_.resize(num_levels_);
  for (int l = 1; l <= L; ++l) {
    const index_type b = sh.transfer_begin[l], n = sh.transfer_end[l] - b;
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
  // The rows [row_begin, row_end) of a block-row CSR over the nodes of a level from node
  // `first`: its row pointers rebased to 0 and its columns.
  auto rowSlice = [](const std::vector<index_type>& ptr, const std::vector<index_type>& col, index_type first,
                     index_type rb, index_type re, std::vector<index_type>& p, std::vector<index_type>& c) {
    const index_type i0 = rb - first, i1 = re - first;
    p.assign(ptr.begin() + i0, ptr.begin() + i1 + 1);
    for (auto& v : p) v -= ptr[i0];
    c.assign(col.begin() + ptr[i0], col.begin() + ptr[i1]);
  };
  for (int l = 0; l <= L; ++l) {
    std::vector<index_type> ptr, col;
    rowSlice(B.couplingRowPtr(l), B.couplingCol(l), ClusterTree::levelBegin(l), sh.row_begin[l], sh.row_end[l], ptr,
             col);
    const index_type b0 = sh.row_begin[l];
    // pairs stored once: both rows held here (the whole matrix: every pair of a symmetric one)
    auto paired = [&, l](index_type, index_type c) { return symmetric_ && sh.ownsRow(l, c); };
    const std::vector<index_type> off = pairedBlockOffsets(
        ptr, col, b0, paired, [&](index_type t, index_type c) { return index_type(rank_h_[t]) * rank_h_[c]; });
    if (!B.couplingCol(l).empty() && top_ < 0) top_ = l;
    cpl_off_h_[l] = off;
    cpl_off_[l] = detail::toDevice<memory_space>(off, "frach2::coupling_offset");
    cpl_ptr_[l] = detail::toDevice<memory_space>(ptr, "frach2::coupling_rowptr");
    cpl_col_[l] = detail::toDevice<memory_space>(col, "frach2::coupling_col");
    coupling_[l] = alloc("frach2::coupling", off.back());
    std::vector<index_type> slots = pairSlots(ptr, col, b0, paired, [&](index_type c) { return index_type(rank_h_[c]); });
    cpl_wsize_[l] = slots.back();
    max_wsize_ = std::max(max_wsize_, slots.back());
    slots.pop_back();
    cpl_wslot_[l] = detail::toDevice<memory_space>(slots, "frach2::coupling_pair_slot");
  }

  // Dense near field (symmetric: each pair once).
  {
    std::vector<index_type> ptr, col;
    rowSlice(B.denseRowPtr(), B.denseCol(), ClusterTree::levelBegin(L), sh.row_begin[L], sh.row_end[L], ptr, col);
    auto paired = [&](index_type, index_type c) { return symmetric_ && sh.ownsRow(L, c); };
    if (dense_offsets.empty()) {
      if (!sh.whole())
        throw std::invalid_argument("frach2::H2Matrix: a part of a distributed matrix needs its dense_offsets");
      dense_offsets = denseBlockOffsets(T, B, symmetric_);
    }
    if (static_cast<index_type>(dense_offsets.size()) != static_cast<index_type>(col.size()) + 1)
      throw std::invalid_argument("frach2::H2Matrix: dense_offsets must have one entry per dense block plus the size");
    const std::vector<index_type>& off = dense_offsets;
    dense_off_h_ = off;
    dense_off_ = detail::toDevice<memory_space>(off, "frach2::dense_offset");
    dense_ptr_ = detail::toDevice<memory_space>(ptr, "frach2::dense_rowptr");
    dense_col_ = detail::toDevice<memory_space>(col, "frach2::dense_col");
    dense_ = alloc("frach2::dense", off.back());
    std::vector<index_type> slots = pairSlots(ptr, col, lb, paired, [&](index_type c) { return T.size(c); });
    dense_wsize_ = slots.back();
    max_wsize_ = std::max(max_wsize_, slots.back());
    slots.pop_back();
    dense_wslot_ = detail::toDevice<memory_space>(slots, "frach2::dense_pair_slot");
    // The halo: the other parts' leaves this part's dense blocks read, as points.
    if (!sh.whole()) {
      std::vector<index_type> leaves;
      for (index_type c : col)
        if (!sh.ownsRow(L, c)) leaves.push_back(c);
      std::sort(leaves.begin(), leaves.end());
      leaves.erase(std::unique(leaves.begin(), leaves.end()), leaves.end());
      for (index_type c : leaves)
        for (index_type q = T.begin(c); q < T.end(c); ++q) halo_points_.push_back(q);
    }
  }
  // The halo of x^: coupling columns of other parts (at and below the split), and every
  // subtree root if the shared levels above the split hold coupling blocks (their upsweep).
  if (!sh.whole()) {
    std::vector<index_type> nodes;
    for (int l = std::max(sh.split, 0); l <= L; ++l) {
      std::vector<index_type> ptr, col;
      rowSlice(B.couplingRowPtr(l), B.couplingCol(l), ClusterTree::levelBegin(l), sh.row_begin[l], sh.row_end[l], ptr,
               col);
      for (index_type c : col)
        if (!sh.ownsRow(l, c)) nodes.push_back(c);
    }
    if (top_ >= 0 && top_ < sh.split)
      for (index_type t = ClusterTree::levelBegin(sh.split); t < ClusterTree::levelEnd(sh.split); ++t)
        if (!sh.ownsRow(sh.split, t)) nodes.push_back(t);
    std::sort(nodes.begin(), nodes.end());
    nodes.erase(std::unique(nodes.begin(), nodes.end()), nodes.end());
    halo_nodes_ = std::move(nodes);
  }
}

template <class Device>
void H2Matrix<Device>::ensureWorkspace(int nv, bool pair_buffer) const {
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
  if (pair_buffer && (static_cast<int>(w_.extent(1)) < nv || w_.extent(0) != static_cast<size_t>(max_wsize_)))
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
  {  // blocks with storage of their own (pairs_once mirrors and congruent blocks share)
    std::vector<index_type> o(dense_off_h_.begin(), dense_off_h_.end() - (dense_off_h_.empty() ? 0 : 1));
    std::sort(o.begin(), o.end());
    s.num_dense_stored_blocks = std::unique(o.begin(), o.end()) - o.begin();
  }
  s.max_coupling_per_row = B.maxCouplingPerRow();
  s.max_dense_per_row = B.maxDensePerRow();
  s.sparsity_constant = B.sparsityConstant();
  s.memory = memoryStats();
  return s;
}

template <class Device>
void requireFiniteValues(const H2Matrix<Device>& A, const std::string& what) {
  using exec = typename Device::execution_space;
  auto count = [](const typename H2Matrix<Device>::values_type& v) {
    std::int64_t bad = 0;
    Kokkos::parallel_reduce(
        "frach2::requireFinite", Kokkos::RangePolicy<exec>(0, static_cast<std::int64_t>(v.extent(0))),
        KOKKOS_LAMBDA(const std::int64_t i, std::int64_t& b) { b += Kokkos::Experimental::isfinite(v(i)) ? 0 : 1; },
        bad);
    return bad;
  };
  std::int64_t bad = count(A.dense()) + count(A.basis());
  const std::string part = bad ? "dense near field or leaf bases" : "";
  for (int l = 0; l < A.clusterTree().numLevels(); ++l) bad += count(A.coupling(l)) + count(A.transfer(l));
  if (bad > 0) {
    std::ostringstream os;
    os << "frach2: " << what << " produced " << bad << " non-finite (NaN or infinite) values in the H2 matrix"
       << (part.empty() ? " (couplings or transfers)" : " (" + part + ")")
       << "; expected finite kernel values at every pair of points";
    throw std::runtime_error(os.str());
  }
}

}  // namespace frach2

// The apply phases (kept in their own file: one concept per file).
#include "FracH2_H2Apply.hpp"

#endif
