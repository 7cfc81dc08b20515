/// \file
/// FracH2_TreeMap.hpp -- the Tpetra Map that gives each rank whole subtrees of the cluster tree
/// (partitionTree, FracH2_TreePartition.hpp): the distribution a distributed H^2 operator wants.
///
///   auto map = frach2::makeTreeMap<LO, GO, NO>(K->clusterTree(), comm);
///   auto A   = Teuchos::rcp(new frach2::H2Operator<SC, LO, GO, NO>(map, K, volumes));
///
/// Rank r owns the input indices (global ids 0 .. N-1) of the points in its cluster-order range,
/// in cluster order, so its rows are points near each other in space.  The operator accepts any
/// Map with global ids 0 .. N-1; an application's own Map works through one Tpetra Import into
/// this one.  Errors (the same on every rank, no hang): more ranks than leaves of the tree.
#pragma once

#include "FracH2_ClusterTree.hpp"
#include "FracH2_TreePartition.hpp"

#include <Teuchos_ArrayView.hpp>
#include <Teuchos_Comm.hpp>
#include <Teuchos_RCP.hpp>
#include <Tpetra_Map.hpp>

#include <vector>

namespace frach2 {

template <class LO, class GO, class NO>
Teuchos::RCP<const Tpetra::Map<LO, GO, NO>> makeTreeMap(const ClusterTree& tree,
                                                         const Teuchos::RCP<const Teuchos::Comm<int>>& comm,
                                                         TreePartition* partition = nullptr) {
  const TreePartition part = partitionTree(tree, comm->getSize());
  const int r = comm->getRank();
  std::vector<GO> gids;
  gids.reserve(static_cast<std::size_t>(part.numPoints(r)));
  for (auto c = part.point_begin[r]; c < part.point_begin[r + 1]; ++c) gids.push_back(static_cast<GO>(tree.perm()[c]));
  if (partition) *partition = part;
  return Teuchos::rcp(new Tpetra::Map<LO, GO, NO>(static_cast<Tpetra::global_size_t>(tree.numPoints()),
                                                   Teuchos::ArrayView<const GO>(gids.data(), gids.size()), 0, comm));
}

/// The same for the part `share` of any TreePartition (shareOf): this rank owns the points of the
/// share's cluster-order range, in cluster order.  Collective (the Map's constructor).
template <class LO, class GO, class NO>
Teuchos::RCP<const Tpetra::Map<LO, GO, NO>> makeTreeMap(const ClusterTree& tree, const TreeShare& share,
                                                         const Teuchos::RCP<const Teuchos::Comm<int>>& comm) {
  std::vector<GO> gids;
  gids.reserve(static_cast<std::size_t>(share.point_end - share.point_begin));
  for (auto c = share.point_begin; c < share.point_end; ++c) gids.push_back(static_cast<GO>(tree.perm()[c]));
  return Teuchos::rcp(new Tpetra::Map<LO, GO, NO>(static_cast<Tpetra::global_size_t>(tree.numPoints()),
                                                   Teuchos::ArrayView<const GO>(gids.data(), gids.size()), 0, comm));
}

}  // namespace frach2
