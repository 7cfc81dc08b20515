#pragma once

#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_ReplicatedApply_def.hpp"  // requireApplyArguments, updateApplyResult
#include "FracH2_TreeMap.hpp"
#include "FracH2_Timers.hpp"

#include "FracH2_H2Matrix.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_HostParallel.hpp"

#include <Tpetra_Export.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <algorithm>
#include <Tpetra_Distributor.hpp>
#include <sstream>
#include <stdexcept>

namespace frach2 {

namespace detail {
/// Ranks an Import receives from (other than this one).
template <class LO, class GO, class NO>
int importNeighbours(const Tpetra::Import<LO, GO, NO>& imp) {
  const auto from = imp.getDistributor().getProcsFrom();
  const int me = imp.getSourceMap()->getComm()->getRank();
  return static_cast<int>(std::count_if(from.begin(), from.end(), [me](int p) { return p != me; }));
}
}  // namespace detail

template <class SC, class LO, class GO, class NO>
DistributedH2Operator<SC, LO, GO, NO>::DistributedH2Operator(const Teuchos::RCP<const map_type>& rowMap,
                                                             const matrix_type& K, const std::vector<double>& volumes)
    : rowMap_(rowMap) {
  checkRowMap(K.numRows(), volumes.size());
  const auto comm = rowMap_->getComm();
  const int me = comm->getRank();
  const ClusterTree& T = K.clusterTree();
  TreePartition partition;
  treeMap_ = makeTreeMap<LO, GO, NO>(T, comm, &partition);  // (more ranks than leaves: its error, on every rank)
  part_ = std::make_shared<const matrix_type>(sliceH2Matrix(K, partition, me));
  setUp(volumes);
}

template <class SC, class LO, class GO, class NO>
DistributedH2Operator<SC, LO, GO, NO>::DistributedH2Operator(const Teuchos::RCP<const map_type>& rowMap,
                                                             std::shared_ptr<const matrix_type> part,
                                                             const std::vector<double>& volumes)
    : rowMap_(rowMap), part_(std::move(part)) {
  const std::string who = "Distributed H2 operator";
  if (!part_) throw std::invalid_argument(who + ": the part of the H2 matrix is null");
  checkRowMap(part_->numRows(), volumes.size());
  const auto comm = rowMap_->getComm();
  const TreeShare& sh = part_->share();
  // (the same on every rank: the part counts come from the same build)
  if (sh.parts != comm->getSize() || sh.part != comm->getRank())
    throw std::invalid_argument(who + ": the H2 matrix is part " + std::to_string(sh.part) + " of " +
                                std::to_string(sh.parts) + ", expected part " + std::to_string(comm->getRank()) +
                                " of " + std::to_string(comm->getSize()) + " (one per rank of the row map)");
  // (the part's own points: partitionTree's split for the operator, another for a distributed
  // approximate inverse, PartitionRule)
  treeMap_ = makeTreeMap<LO, GO, NO>(part_->clusterTree(), sh, comm);
  setUp(volumes);
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::checkRowMap(std::int64_t matrix_rows, std::size_t num_volumes) {
  const std::string who = "Distributed H2 operator";
  if (rowMap_.is_null()) throw std::invalid_argument(who + ": the row map is null");
  n_ = static_cast<std::int64_t>(rowMap_->getGlobalNumElements());
  if (n_ <= 0) throw std::invalid_argument(who + ": the row map is empty (no points)");
  if (rowMap_->getMinAllGlobalIndex() != 0 || rowMap_->getMaxAllGlobalIndex() != n_ - 1)
    throw std::invalid_argument(who + ": the row map's global indices must be the point indices 0 .. N-1 (N = " +
                                std::to_string(n_) + ")");
  if (matrix_rows != n_ || static_cast<std::int64_t>(num_volumes) != n_)
    throw std::invalid_argument(who + ": the H2 matrix has " + std::to_string(matrix_rows) + " rows and " +
                                std::to_string(num_volumes) + " volumes, expected the row map's " +
                                std::to_string(n_));
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::setUp(const std::vector<double>& volumes) {
  const auto comm = rowMap_->getComm();
  const ClusterTree& T = part_->clusterTree();
  const matrix_type& P = *part_;
  const TreeShare& sh = P.share();
  pointBegin_ = sh.point_begin;
  const auto& perm = T.perm();

  // The point halo: this rank's points, then the other ranks' its dense blocks read.
  {
    std::vector<GO> gids;
    for (std::int64_t c = sh.point_begin; c < sh.point_end; ++c) colPointCluster_.push_back(c);
    for (std::int64_t c : P.haloPoints()) colPointCluster_.push_back(c);
    for (std::int64_t c : colPointCluster_) {
      gids.push_back(static_cast<GO>(perm[c]));
      colVolume_.push_back(volumes[perm[c]]);
    }
    pointColMap_ = Teuchos::rcp(new map_type(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                             Teuchos::ArrayView<const GO>(gids.data(), gids.size()), 0, comm));
    pointHalo_ = Teuchos::rcp(new Tpetra::Import<LO, GO, NO>(treeMap_, pointColMap_));
  }
  // The x^ halo over the coefficient index space (global rows of x^, the same on every rank):
  // this rank owns the coefficients of its subtrees' nodes (the shared levels above the split
  // are computed by every rank and owned by none).
  {
    const auto hoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), P.hatOffset());
    const auto& rank = P.rankHost();
    const int L = T.leafLevel();
    for (int l = sh.whole() ? 0 : sh.split; l <= L; ++l)
      for (std::int64_t t = sh.row_begin[l]; t < sh.row_end[l]; ++t)
        for (std::int64_t a = hoff(t); a < hoff(t) + rank[t]; ++a) hatOwned_.push_back(a);
    for (std::int64_t t : P.haloNodes())
      for (std::int64_t a = hoff(t); a < hoff(t) + rank[t]; ++a) hatHaloRows_.push_back(a);
    std::vector<GO> own(hatOwned_.begin(), hatOwned_.end()), col = own;
    col.insert(col.end(), hatHaloRows_.begin(), hatHaloRows_.end());
    hatMap_ = Teuchos::rcp(new map_type(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                        Teuchos::ArrayView<const GO>(own.data(), own.size()), 0, comm));
    hatColMap_ = Teuchos::rcp(new map_type(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                           Teuchos::ArrayView<const GO>(col.data(), col.size()), 0, comm));
    hatHalo_ = Teuchos::rcp(new Tpetra::Import<LO, GO, NO>(hatMap_, hatColMap_));
  }
  // One rank with the whole matrix and the points 0 .. N-1 in order as its row map (frach2's):
  // apply gathers x into cluster order and scatters A x back itself (directApply).
  direct_ = sh.whole() && comm->getSize() == 1 && rowMap_->isContiguous() && rowMap_->getMinGlobalIndex() == 0 &&
            static_cast<std::int64_t>(rowMap_->getNodeNumElements()) == n_;
  // A row map other than the tree map: X in, A X out, inside apply.
  if (!rowMap_->isSameAs(*treeMap_)) {
    toTree_ = Teuchos::rcp(new Tpetra::Import<LO, GO, NO>(rowMap_, treeMap_));
    fromTree_ = Teuchos::rcp(new Tpetra::Export<LO, GO, NO>(treeMap_, rowMap_));
  }
  stats_.halo_points = static_cast<std::int64_t>(P.haloPoints().size());
  stats_.halo_coefficients = static_cast<std::int64_t>(hatHaloRows_.size());
  stats_.point_neighbours = detail::importNeighbours(*pointHalo_);
  stats_.coefficient_neighbours = detail::importNeighbours(*hatHalo_);
  const auto m = P.memoryStats();
  stats_.stored_bytes = m.totalBytes();
}

template <class SC, class LO, class GO, class NO>
DistributedH2Operator<SC, LO, GO, NO>::~DistributedH2Operator() {
  if (device_) device_->releaseHostBuffers();  // (before xc_, z_ are freed)
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::setExecutionSpace(const std::string& space, const std::string& library) {
  const std::string what = "Operator/H2/Execution space = \"" + space + "\"";
  if (space == "Host") {
    if (device_) device_->releaseHostBuffers();
    device_.reset();
    return;
  }
  if (space != "Cuda") throw std::invalid_argument(what + ": expected \"Host\" or \"Cuda\"");
  if (!part_->share().whole())
    throw std::invalid_argument(what + " runs the whole H2 matrix on one GPU, i.e. frach2 on one MPI rank; this run has " +
                                std::to_string(part_->share().parts) + " (use Execution space = \"Host\" with MPI)");
  const H2MatrixArrays arrays = h2MatrixArrays(*part_);
  if (device_) device_->releaseHostBuffers();
  device_.reset();  // (its card memory first: the new copy is checked against what is free)
  device_ = loadDeviceMatrix(arrays, space, library, what);
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::ensureClusterBuffers(int nv) const {
  if (static_cast<int>(xc_.extent(1)) == nv && xc_.extent(0) == static_cast<std::size_t>(n_)) return;
  if (device_) device_->releaseHostBuffers();  // (it page-locked the old ones)
  using mv = typename matrix_type::multivector_type;
  xc_ = mv(Kokkos::view_alloc("frach2::DistributedH2Operator::xc", Kokkos::WithoutInitializing), n_, nv);
  z_ = mv(Kokkos::view_alloc("frach2::DistributedH2Operator::z", Kokkos::WithoutInitializing), n_, nv);
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::directApply(const mv_type& X, mv_type& Y, SC alpha, SC beta) const {
  // Without the Import to the tree map, the Export back and the temporary multivectors of the
  // general path: on a GPU they were most of an apply (benchmarks/gpu/README.md).
  const int nv = static_cast<int>(X.getNumVectors());
  using mv = typename matrix_type::multivector_type;
  ensureClusterBuffers(nv);
  if (ax_.is_null() || static_cast<int>(ax_->getNumVectors()) != nv) ax_ = Teuchos::rcp(new mv_type(rowMap_, nv, false));
  const mv xc = xc_, z = z_;
  const auto& perm = part_->clusterTree().perm();  // cluster position c holds input point perm[c]
  const std::int64_t chunk = 16384, chunks = (n_ + chunk - 1) / chunk;
  {
    auto xv = X.getLocalViewHost(Tpetra::Access::ReadOnly);
    detail::hostParallelFor(0, chunks, [&](std::int64_t q) {
      const std::int64_t c1 = std::min(n_, (q + 1) * chunk);
      for (int v = 0; v < nv; ++v)
        for (std::int64_t c = q * chunk; c < c1; ++c) xc(c, v) = colVolume_[c] * xv(perm[c], v);
    });
  }
  if (device_)
    device_->multiplyClusterOrder(xc.data(), z.data(), n_, nv);
  else
    part_->multiplyClusterOrder(xc, z);
  {
    auto a = ax_->getLocalViewHost(Tpetra::Access::OverwriteAll);
    detail::hostParallelFor(0, chunks, [&](std::int64_t q) {
      const std::int64_t c1 = std::min(n_, (q + 1) * chunk);
      for (int v = 0; v < nv; ++v)
        for (std::int64_t c = q * chunk; c < c1; ++c) a(perm[c], v) = z(c, v);
    });
  }
  updateApplyResult(Y, alpha, *ax_, beta);
}

template <class SC, class LO, class GO, class NO>
std::string DistributedH2Operator<SC, LO, GO, NO>::description() const {
  const auto st = part_->structure();
  std::ostringstream os;
  os << "frach2::DistributedH2Operator: N = " << rowMap_->getGlobalNumElements() << " on "
     << rowMap_->getComm()->getSize() << " rank(s); this rank's part " << st.memory.totalBytes() / 1e6 << " MB ("
     << st.num_levels << " levels, " << st.num_leaves << " leaves, Chebyshev m = " << st.cheb_points
     << ", max rank "
     << (st.max_rank_per_level.empty() ? 0 : *std::max_element(st.max_rank_per_level.begin(), st.max_rank_per_level.end()))
     << ", " << st.num_coupling_blocks << " coupling and " << st.num_dense_blocks
     << " dense blocks); applies on " << (device_ ? device_->description() : std::string("the host"));
  return os.str();
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::describe(Teuchos::FancyOStream& out,
                                                     const Teuchos::EVerbosityLevel verbLevel) const {
  if (verbLevel == Teuchos::VERB_NONE) return;
  const int rank = rowMap_->getComm()->getRank();
  if (rank == 0 || verbLevel >= Teuchos::VERB_MEDIUM) out << (rank == 0 ? "" : "rank " + std::to_string(rank) + ": ") << description() << "\n";
  if (verbLevel >= Teuchos::VERB_MEDIUM)
    out << "  rank " << rank << ": " << rowMap_->getNodeNumElements() << " rows, halo " << stats_.halo_points
        << " points from " << stats_.point_neighbours << " rank(s) and " << stats_.halo_coefficients
        << " coefficients from " << stats_.coefficient_neighbours << " rank(s) per vector, " << stats_.stored_bytes
        << " bytes stored\n";
}

template <class SC, class LO, class GO, class NO>
void DistributedH2Operator<SC, LO, GO, NO>::apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode, SC alpha,
                                                  SC beta) const {
  requireApplyArguments(*rowMap_, X, Y, mode, "Distributed H2 operator::apply");
  static const Teuchos::RCP<Teuchos::Time> timer = frach2Timer("H2 apply");
  Teuchos::TimeMonitor monitor(*timer);
  const int nv = static_cast<int>(X.getNumVectors());
  if (direct_) {
    directApply(X, Y, alpha, beta);
    return;
  }
  // X on the tree map, then with the halo points.
  Teuchos::RCP<const mv_type> Xt = Teuchos::rcpFromRef(X);
  if (!toTree_.is_null()) {
    auto t = Teuchos::rcp(new mv_type(treeMap_, nv, false));
    t->doImport(X, *toTree_, Tpetra::INSERT);
    Xt = t;
  }
  using mv = typename matrix_type::multivector_type;
  // (kept between applies: CG applies the operator hundreds of times)
  ensureClusterBuffers(nv);
  const mv xc = xc_, z = z_;
  // The two exchanges are posted before the work that does not need them and completed where
  // it does (H2Matrix::HatExchange): the halo points during the upsweep of this rank's subtrees,
  // its x^ during its dense near field.  (One rank: the whole matrix, no halo, no hooks called.)
  const bool whole = part_->share().whole();
  mv_type Xcol(pointColMap_, nv, false);
  const bool overlap = overlap_ && !whole;
  if (overlap)
    Xcol.beginImport(*Xt, *pointHalo_, Tpetra::INSERT);
  else if (!whole)
    Xcol.doImport(*Xt, *pointHalo_, Tpetra::INSERT);
  const std::size_t nLocal = treeMap_->getNodeNumElements();
  {
    auto xv = Xt->getLocalViewHost(Tpetra::Access::ReadOnly);  // (its rows: this rank's points, in order)
    for (int v = 0; v < nv; ++v)
      for (std::size_t j = 0; j < nLocal; ++j) xc(colPointCluster_[j], v) = colVolume_[j] * xv(j, v);
  }
  const std::size_t nOwn = hatOwned_.size();
  mv_type H(hatMap_, nv, false), Hc(hatColMap_, nv, false);
  typename matrix_type::HatExchange exchange;
  auto haloPoints = [&]() {
    if (overlap) Xcol.endImport(*Xt, *pointHalo_, Tpetra::INSERT);
    auto xv = Xcol.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (int v = 0; v < nv; ++v)
      for (std::size_t j = nLocal; j < colPointCluster_.size(); ++j)
        xc(colPointCluster_[j], v) = colVolume_[j] * xv(j, v);
  };
  auto post = [&](const mv& xhat, int k) {
    {
      auto h = H.getLocalViewHost(Tpetra::Access::OverwriteAll);
      for (int v = 0; v < k; ++v)
        for (std::size_t i = 0; i < nOwn; ++i) h(i, v) = xhat(hatOwned_[i], v);
    }
    if (overlap) Hc.beginImport(H, *hatHalo_, Tpetra::INSERT);
  };
  exchange.receive = [&](const mv& xhat, int k) {
    if (!overlap) post(xhat, k);
    if (overlap)
      Hc.endImport(H, *hatHalo_, Tpetra::INSERT);
    else
      Hc.doImport(H, *hatHalo_, Tpetra::INSERT);
    auto hc = Hc.getLocalViewHost(Tpetra::Access::ReadOnly);
    for (int v = 0; v < k; ++v)
      for (std::size_t j = 0; j < hatHaloRows_.size(); ++j) xhat(hatHaloRows_[j], v) = hc(nOwn + j, v);
  };
  if (overlap) {
    exchange.halo_points = haloPoints;
    exchange.post = post;
  } else if (!whole) {
    haloPoints();  // (all of x in place before the apply; x^ exchanged in receive alone)
  }
  if (device_) {  // (the whole matrix: no exchanges; xc, z are n x nv, LayoutLeft, contiguous)
    device_->multiplyClusterOrder(xc.data(), z.data(), n_, nv);
  } else {
    part_->multiplyClusterOrder(xc, z, exchange);
  }
  mv_type AX(treeMap_, nv, false);
  {
    auto a = AX.getLocalViewHost(Tpetra::Access::OverwriteAll);
    for (int v = 0; v < nv; ++v)
      for (std::size_t i = 0; i < nLocal; ++i) a(i, v) = z(pointBegin_ + static_cast<std::int64_t>(i), v);
  }
  const mv_type* ax = &AX;
  mv_type AXr(rowMap_, nv, false);
  if (!fromTree_.is_null()) {
    AXr.doExport(AX, *fromTree_, Tpetra::INSERT);
    ax = &AXr;
  }
  updateApplyResult(Y, alpha, *ax, beta);
}

}  // namespace frach2
