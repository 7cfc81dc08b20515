// FracH2_ClusterTree.hpp -- binary k-d cluster tree over N points in 1, 2 or 3 D.
//
// Construction (paper §3.2): the point set is split at the median along the longest
// edge of its bounding box (edges within 10 % of the longest count as equal; then axis
// l mod d), recursively, until clusters hold at most `leaf_size` points.
//
// Shape (our choice, documented): the tree is a COMPLETE binary tree.  The depth is the
// smallest L with ceil(N / 2^L) <= leaf_size, and every node above level L is split,
// even one that is already small enough, so that all leaves sit on level L.  A node of
// n points gets floor(n/2) points in its first child and n - floor(n/2) in its second,
// unless that median cuts through a group of points with equal coordinate along the split
// axis (a column of a grid): then the split goes beside the group, if both children keep
// at most leaf_size x 2^(levels below them) points (so every leaf stays <= leaf_size).
// On a uniform grid the leaves are then whole rectangles of grid points, nearly all
// translates of each other (their dense blocks are stored once: FracH2_H2Matrix.hpp,
// congruentDenseBlockOffsets); elsewhere sizes of one level stay within one of each other.
// Within a leaf the points are in lexicographic order of their coordinates.  Only for
// leaf_size == 1 can a leaf be empty (N < 2^L); empty clusters get
// their parent's box and take part in no block.
//
// Node numbering: heap order.  Level l holds nodes [2^l - 1, 2^(l+1) - 1); the children
// of node t are 2t+1 and 2t+2; the parent of t > 0 is (t-1)/2.  So every per-node array
// is also a flat per-level array (slice [levelBegin(l), levelEnd(l))), and the clusters
// of one level are contiguous, increasing ranges [begin, end) of the cluster order.
//
// Geometry: per node an axis-aligned box, its centre and its diameter (the box
// diagonal).  The box is the tight bounding box of the cluster's points, widened in
// every dimension to a half-width of at least 1e-8 x (largest root half-width) -- so
// that Chebyshev grids are never degenerate (points on a line in 2D) -- and then
// clipped to the parent's box, so that boxes are exactly nested (a child's Chebyshev
// points never lie outside the parent's box: no extrapolation in the transfers).
// The admissibility condition uses this centre and diameter (FracH2_BlockTree.hpp).
//
// All point indices and offsets are std::int64_t.
#ifndef FRACH2_CLUSTERTREE_HPP
#define FRACH2_CLUSTERTREE_HPP

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <Kokkos_Core.hpp>

namespace frach2 {

struct ClusterTreeParams {
  std::int64_t leaf_size = 64;  ///< maximum points per leaf ("Leaf size"), >= 1
};

class ClusterTree {
 public:
  using index_type = std::int64_t;

  ClusterTree() = default;

  /// Build from `n` points of dimension `dim` (1..3), point-major: coords[i*dim + k].
  /// Throws std::invalid_argument on N == 0, dim not in 1..3, leaf_size < 1,
  /// a non-finite coordinate (naming the point) or all points identical (N >= 2).
  ClusterTree(const double* coords, index_type n, int dim, const ClusterTreeParams& params = {});

  /// Build from an N x d host View (LayoutRight).
  ClusterTree(Kokkos::View<const double**, Kokkos::LayoutRight, Kokkos::HostSpace> points,
              const ClusterTreeParams& params = {});

  int dim() const { return dim_; }
  index_type numPoints() const { return n_; }
  index_type leafSize() const { return leaf_size_; }
  /// Number of levels (L+1); level 0 is the root, level L the leaves.
  int numLevels() const { return num_levels_; }
  int leafLevel() const { return num_levels_ - 1; }
  index_type numNodes() const { return (index_type(1) << num_levels_) - 1; }
  index_type numLeaves() const { return index_type(1) << leafLevel(); }

  static index_type levelBegin(int l) { return (index_type(1) << l) - 1; }
  static index_type levelEnd(int l) { return (index_type(1) << (l + 1)) - 1; }
  static index_type levelSize(int l) { return index_type(1) << l; }
  static int levelOf(index_type node);
  /// First child (second is +1), or -1 for a leaf.
  index_type child(index_type node, int c) const {
    return isLeaf(node) ? -1 : 2 * node + 1 + c;
  }
  static index_type parent(index_type node) { return node > 0 ? (node - 1) / 2 : -1; }
  bool isLeaf(index_type node) const { return node >= levelBegin(leafLevel()); }

  /// Point range [begin, end) of a node in cluster order.
  index_type begin(index_type node) const { return begin_[node]; }
  index_type end(index_type node) const { return end_[node]; }
  index_type size(index_type node) const { return end_[node] - begin_[node]; }

  /// perm()[c] = input index of the point at cluster position c.
  const std::vector<index_type>& perm() const { return perm_; }
  /// iperm()[i] = cluster position of input point i.
  const std::vector<index_type>& iperm() const { return iperm_; }

  /// Coordinates in cluster order, point-major (c*dim + k).
  const std::vector<double>& clusterCoords() const { return coords_; }

  /// Box of a node: lo[k], hi[k] for k < dim.
  const double* boxLo(index_type node) const { return &lo_[node * 3]; }
  const double* boxHi(index_type node) const { return &hi_[node * 3]; }
  const double* center(index_type node) const { return &center_[node * 3]; }
  double diameter(index_type node) const { return diam_[node]; }

  /// Flat arrays (node-major, 3 entries per node for boxes and centres).
  const std::vector<index_type>& beginArray() const { return begin_; }
  const std::vector<index_type>& endArray() const { return end_; }
  const std::vector<double>& boxLoArray() const { return lo_; }
  const std::vector<double>& boxHiArray() const { return hi_; }

  /// Permute a vector of N values (nv columns, column-major with leading dim N):
  /// input order -> cluster order and back.
  void toClusterOrder(const double* in, double* out, int nv = 1) const;
  void toInputOrder(const double* in, double* out, int nv = 1) const;

 private:
  void build(const double* coords, index_type n, int dim, const ClusterTreeParams& params);

  int dim_ = 0;
  index_type n_ = 0;
  index_type leaf_size_ = 0;
  int num_levels_ = 0;
  std::vector<index_type> perm_, iperm_;
  std::vector<double> coords_;
  std::vector<index_type> begin_, end_;
  std::vector<double> lo_, hi_, center_, diam_;
};

/// Scales for deciding that point sets are translates of each other (congruentNodes,
/// congruentDenseBlockOffsets): coordinates that differ by <= tol (64 roundings of the largest
/// coordinate: a shifted grid point x0 + i h computed twice) are equal; hash buckets are
/// `quantum` wide, 1e6 times coarser and an irrational fraction of the extent (so that grid
/// points, rational fractions of it, never sit on bucket boundaries), so that such a pair never
/// straddles a bucket boundary in practice (a straddle only loses a share; an exact comparison
/// to tol decides).
struct CongruenceScale {
  double tol = 0, quantum = 0;
  explicit CongruenceScale(const ClusterTree& tree);
  /// One step of the hash of a sequence of quantised numbers.
  static std::uint64_t mix(std::uint64_t h, std::uint64_t v) {
    v *= 0x9E3779B97F4A7C15ULL;
    v ^= v >> 29;
    return (h ^ v) * 0xBF58476D1CE4E5B9ULL + 0x94D049BB133111EBULL;
  }
  std::uint64_t mix(std::uint64_t h, double x) const {
    return mix(h, static_cast<std::uint64_t>(std::llround(x / quantum)));
  }
};

/// Congruent subtrees: rep[t] is the first node (in heap order, so rep[t] <= t) whose subtree
/// is a translate of t's -- the same number of points, each point and every box of the subtree
/// shifted by one vector (to 64 roundings of the largest coordinate), children in the same
/// order.  Everything an interpolation basis depends on (the points relative to their box, the
/// child boxes relative to the parent's) is then the same, whatever the kernel: compression
/// orthogonalises such bases once per class (FracH2_CompressOrthogonalize.hpp).  On a uniform grid nearly
/// all nodes of a level are congruent; for scattered points rep[t] == t.  Empty nodes
/// (leaf_size 1) are their own class.
std::vector<ClusterTree::index_type> congruentNodes(const ClusterTree& tree);

}  // namespace frach2

#endif
