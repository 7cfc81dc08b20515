#include "FracH2_TreePartition.hpp"

#include "FracH2_BlockTree.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace frach2 {

namespace {

// The best contiguous split of the nodes of `level` into `parts` runs: boundary r at the node
// whose cumulative point count is nearest r N / P, at least one node per run.  Returns the
// node offsets (relative to the level's first node).
std::vector<ClusterTree::index_type> splitLevel(const ClusterTree& tree, int level, int parts) {
  using index_type = ClusterTree::index_type;
  const index_type first = ClusterTree::levelBegin(level), count = ClusterTree::levelSize(level);
  std::vector<index_type> cum(count + 1, 0);
  for (index_type j = 0; j < count; ++j) cum[j + 1] = cum[j] + tree.size(first + j);
  const double n = static_cast<double>(cum[count]);
  std::vector<index_type> cut(parts + 1, 0);
  cut[parts] = count;
  for (int r = 1; r < parts; ++r) {
    const double target = n * r / parts;
    // the first boundary j with cum[j] >= target, or the one before if nearer
    index_type j = std::lower_bound(cum.begin(), cum.end(), static_cast<index_type>(std::ceil(target))) - cum.begin();
    if (j > 0 && std::abs(cum[j - 1] - target) <= std::abs(cum[std::min(j, count)] - target)) --j;
    // at least one node in each run before and after
    j = std::max<index_type>(j, cut[r - 1] + 1);
    j = std::min<index_type>(j, count - (parts - r));
    cut[r] = j;
  }
  return cut;
}

}  // namespace

namespace {
// The split of `level` into `parts` runs as a TreePartition.
TreePartition splitAt(const ClusterTree& tree, int level, int parts) {
  using index_type = ClusterTree::index_type;
  const auto cut = splitLevel(tree, level, parts);
  TreePartition tp;
  tp.parts = parts;
  tp.level = level;
  const index_type first = ClusterTree::levelBegin(level);
  for (int r = 0; r <= parts; ++r) {
    tp.node_begin.push_back(first + cut[r]);
    tp.point_begin.push_back(r < parts ? tree.begin(first + cut[r]) : tree.numPoints());
  }
  return tp;
}

void requireNoEmptyPart(const TreePartition& tp, const ClusterTree& tree) {
  for (int r = 0; r < tp.parts; ++r)
    if (tp.numPoints(r) == 0)
      throw std::invalid_argument("partitionTree: part " + std::to_string(r) + " of " + std::to_string(tp.parts) +
                                  " would own no points (N = " + std::to_string(tree.numPoints()) +
                                  "): use fewer ranks");
}
}  // namespace

TreePartition partitionTreeAtOrAbove(const ClusterTree& tree, int parts, int max_level) {
  if (parts < 1) throw std::invalid_argument("partitionTree: parts = " + std::to_string(parts) + " must be >= 1");
  const int top = std::min(max_level, tree.leafLevel());
  TreePartition best;
  for (int level = 0; level <= top; ++level) {
    if (ClusterTree::levelSize(level) < parts) continue;
    TreePartition tp = splitAt(tree, level, parts);
    if (best.parts == 0 || tp.imbalance() < best.imbalance()) best = std::move(tp);
  }
  if (best.parts == 0)
    throw std::invalid_argument("partitionTree: " + std::to_string(parts) + " parts need a level with at least " +
                                std::to_string(parts) + " nodes at or above level " + std::to_string(max_level) +
                                ", which has " + std::to_string(top >= 0 ? ClusterTree::levelSize(top) : 0) +
                                ": use fewer ranks");
  requireNoEmptyPart(best, tree);
  return best;
}

int topCouplingLevel(const BlockTree& blocks) {
  for (int l = 0; l < blocks.numLevels(); ++l)
    if (blocks.numCoupling(l) > 0) return l;
  return -1;
}

bool splitsAtOrAboveTopCoupling(const ClusterTree& tree, const BlockTree& blocks, int parts) {
  const int top = topCouplingLevel(blocks);
  return ClusterTree::levelSize(top < 0 ? tree.leafLevel() : std::min(top, tree.leafLevel())) >= parts &&
         parts <= tree.numLeaves();
}

TreePartition partitionTree(const ClusterTree& tree, const BlockTree& blocks, int parts, PartitionRule rule) {
  TreePartition tp = partitionTree(tree, parts);
  if (rule == PartitionRule::Balanced) return tp;
  const int top = topCouplingLevel(blocks);
  if (top < 0 || tp.level <= top) return tp;
  return partitionTreeAtOrAbove(tree, parts, top);
}

TreePartition partitionTree(const ClusterTree& tree, int parts, double max_imbalance) {
  using index_type = ClusterTree::index_type;
  if (parts < 1) throw std::invalid_argument("partitionTree: parts = " + std::to_string(parts) + " must be >= 1");
  if (parts > tree.numLeaves())
    throw std::invalid_argument("partitionTree: " + std::to_string(parts) + " parts (ranks) but the cluster tree has only " +
                                std::to_string(tree.numLeaves()) + " leaves (" + std::to_string(tree.numPoints()) +
                                " points): use fewer ranks or a smaller leaf size");
  TreePartition best;
  for (int level = 0; level <= tree.leafLevel(); ++level) {
    if (ClusterTree::levelSize(level) < parts) continue;
    const TreePartition tp = splitAt(tree, level, parts);
    best = tp;
    if (tp.imbalance() <= 1 + max_imbalance) break;
  }
  requireNoEmptyPart(best, tree);
  return best;
}

int TreePartition::ownerOf(index_type node) const {
  int l = ClusterTree::levelOf(node);
  if (l < level) return -1;
  index_type a = node;
  for (; l > level; --l) a = ClusterTree::parent(a);
  const auto it = std::upper_bound(node_begin.begin(), node_begin.end(), a);
  return static_cast<int>(it - node_begin.begin()) - 1;
}

double TreePartition::imbalance() const {
  const double n = static_cast<double>(point_begin.back());
  index_type mx = 0;
  for (int r = 0; r < parts; ++r) mx = std::max(mx, numPoints(r));
  return n > 0 ? mx / (n / parts) : 1.0;
}

TreeShare wholeTreeShare(const ClusterTree& tree) {
  TreeShare s;
  const int nl = tree.numLevels();
  for (int l = 0; l < nl; ++l) {
    s.row_begin.push_back(ClusterTree::levelBegin(l));
    s.row_end.push_back(ClusterTree::levelEnd(l));
  }
  s.transfer_begin = s.row_begin;
  s.transfer_end = s.row_end;
  s.point_end = tree.numPoints();
  return s;
}

TreeShare shareOf(const ClusterTree& tree, const TreePartition& partition, int part) {
  if (part < 0 || part >= partition.parts)
    throw std::invalid_argument("frach2::shareOf: part " + std::to_string(part) + " is not in [0, " +
                                std::to_string(partition.parts) + ")");
  TreeShare s = wholeTreeShare(tree);
  if (partition.parts == 1) return s;
  s.part = part;
  s.parts = partition.parts;
  s.split = partition.level;
  const auto nb = partition.node_begin[part], ne = partition.node_begin[part + 1];
  for (int l = partition.level; l < tree.numLevels(); ++l) {
    // descendants of the nodes [nb, ne) at depth d: [(nb + 1) 2^d - 1, (ne + 1) 2^d - 1)
    const ClusterTree::index_type f = ClusterTree::index_type(1) << (l - partition.level);
    s.row_begin[l] = (nb + 1) * f - 1;
    s.row_end[l] = (ne + 1) * f - 1;
    if (l > partition.level) {
      s.transfer_begin[l] = s.row_begin[l];
      s.transfer_end[l] = s.row_end[l];
    }
  }
  s.point_begin = partition.point_begin[part];
  s.point_end = partition.point_begin[part + 1];
  return s;
}

}  // namespace frach2
