// FracH2_TreePartition.hpp -- the cluster tree split into P parts of whole subtrees, the
// distribution of a distributed-memory H^2 operator (issue: each rank owns whole subtrees).
//
//   TreePartition partitionTree(const ClusterTree& tree, int parts, double max_imbalance = 0.05);
//   TreePartition partitionTree(const ClusterTree& tree, const BlockTree& blocks, int parts, PartitionRule rule);
//
// Part r owns the subtrees of nodes [node_begin[r], node_begin[r+1]) of level `level`: a
// contiguous run of nodes in cluster order, hence the contiguous point range
// [point_begin[r], point_begin[r+1]) of the cluster order (points near each other in space,
// the k-d tree's order).  Why contiguous runs: the apply's upsweep, downsweep and near field of a
// part then touch only its own subtrees, and the levels above `level` (at most log2 of the
// subtree count) are the only shared ones.  The level is the shallowest with at least P nodes
// whose best split leaves no part above (1 + max_imbalance) N / P points; if none does, the leaf
// level's best split.  Errors (std::invalid_argument, naming both numbers): parts < 1, more parts
// than leaves, or a split that would leave a part without points.
#ifndef FRACH2_TREE_PARTITION_HPP
#define FRACH2_TREE_PARTITION_HPP

#include <cstdint>
#include <vector>

#include "FracH2_ClusterTree.hpp"

namespace frach2 {

class BlockTree;

struct TreePartition {
  using index_type = ClusterTree::index_type;
  int parts = 0;
  int level = 0;                        ///< the split level
  std::vector<index_type> node_begin;   ///< P + 1 node ids of `level` (node_begin[0] = levelBegin)
  std::vector<index_type> point_begin;  ///< P + 1 offsets in cluster order (0 ... N)

  index_type numPoints(int part) const { return point_begin[part + 1] - point_begin[part]; }
  /// The part owning `node` if the node lies at or below the split level, else -1 (shared).
  int ownerOf(index_type node) const;
  /// max part / (N / P): 1 is perfect balance.
  double imbalance() const;
};

TreePartition partitionTree(const ClusterTree& tree, int parts, double max_imbalance = 0.05);

/// The best-balanced split into P parts among the levels <= max_level with at least P nodes (the
/// shallowest of equal balance).  std::invalid_argument (naming P, max_level and the nodes there)
/// if no such level has P nodes.
TreePartition partitionTreeAtOrAbove(const ClusterTree& tree, int parts, int max_level);

/// The first level of the block tree with coupling (admissible) blocks, or -1 if it has none.
int topCouplingLevel(const BlockTree& blocks);

/// Which split a distributed build uses.  Balanced: partitionTree's (the operator's).
/// AtOrAboveTopCoupling: partitionTree's where its level lies at or above the block tree's top
/// coupling level, else partitionTreeAtOrAbove that level.  Why: a distributed approximate
/// inverse samples each iterate per part (sampleH2 on a TreePartition), which needs the shared
/// levels above the split to hold no coupling (their bases would be distributed); on 2^k ranks
/// the balanced split already lies there, on 3 it lies deeper (levels of 4 or 8 nodes do not
/// split in thirds), so the inverse takes a coarser, less balanced split (3 ranks on frach2's
/// grids, top coupling level 3: 3 / 3 / 2 of the 8 clusters) instead of every rank building the
/// whole inverse.
enum class PartitionRule { Balanced, AtOrAboveTopCoupling };
TreePartition partitionTree(const ClusterTree& tree, const BlockTree& blocks, int parts, PartitionRule rule);

/// Whether rule AtOrAboveTopCoupling can split this tree into P parts (the top coupling level,
/// or the leaf level if none, has at least P nodes).
bool splitsAtOrAboveTopCoupling(const ClusterTree& tree, const BlockTree& blocks, int parts);

/// What one part of a TreePartition holds of an H^2 matrix on the tree (sliceH2Matrix,
/// FracH2_H2Slice.hpp), per level l:
///   rows [row_begin[l], row_end[l]):          the nodes whose block rows it stores and computes:
///                                             the whole level above the split (the shared top
///                                             levels, replicated: fewer than 2P nodes in all), its
///                                             subtrees' nodes at and below it;
///   transfers [transfer_begin[l], transfer_end[l]): the nodes whose transfer E_t it stores: the whole
///                                             level at and above the split (the shared upsweep
///                                             needs every subtree root's), its rows below.
/// A row range is contiguous at every level (descendants of a contiguous run of nodes).
/// The whole tree (one part, or no partition): every range the whole level, split = 0.
struct TreeShare {
  using index_type = ClusterTree::index_type;
  int part = 0, parts = 1;
  int split = 0;  ///< the partition's level (0: nothing shared, one part)
  std::vector<index_type> row_begin, row_end, transfer_begin, transfer_end;
  index_type point_begin = 0, point_end = 0;  ///< the part's points, cluster order

  bool whole() const { return parts == 1; }
  bool ownsRow(int level, index_type node) const { return node >= row_begin[level] && node < row_end[level]; }
  index_type numRows(int level) const { return row_end[level] - row_begin[level]; }
};

TreeShare wholeTreeShare(const ClusterTree& tree);
/// Part `part` of `partition` (std::invalid_argument if part is not in [0, parts)).
TreeShare shareOf(const ClusterTree& tree, const TreePartition& partition, int part);

}  // namespace frach2

#endif
