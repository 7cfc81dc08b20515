// FracH2_BlockTree.hpp -- the block (matrix) tree: dual traversal of a ClusterTree.
//
// Starting from (root, root), a pair (t, s) of clusters of the same level is
//   - admissible (see below)                                 -> coupling block at that level,
//   - else, if t and s are leaves                            -> dense block,
//   - else refined into the four pairs of children.
// c and D are the centre and the diagonal of the cluster's box (FracH2_ClusterTree.hpp).
//
// ADMISSIBILITY -- two forms, selected by BlockTreeParams::admissibility:
//   EtaTimesDistance (DEFAULT):  eta ||c_t - c_s|| > (D_t + D_s) / 2
//       This is what the paper's software does (H2Opus' box-centre admissibility:
//       admissible iff 0.5 (diam_u + diam_v) <= eta dist), so eta = 0.8 reproduces the
//       paper's accuracy: DD kernel alpha 1.5 on a 2D grid, m = 10 -> ~1e-8 relative error.
//       Smaller eta = stricter (fewer, farther coupling blocks).
//   DistanceGreaterEtaDiam:      ||c_t - c_s|| > eta (D_t + D_s) / 2
//       The formula as printed in the paper's §4.  With
//       eta = 0.8 it admits clusters separated only by one grid spacing (touching
//       8x8-point leaves), where a degree-9 interpolant of the DD kernel (length scale
//       s = 2h, leaf width 3.5 s) is poor (benchmarks/NOTES.md).
//       Kept for comparison; larger eta = stricter.
// Pairs involving an empty cluster (possible only for leaf size 1) are dropped.
//
// Storage: per level, CSR over the block rows (the nodes of that level): for level l,
// couplingRowPtr(l)[i] .. [i+1] index the coupling blocks of row t = levelBegin(l) + i,
// couplingCol(l)[b] is the column cluster (global node index) of block b, sorted by
// column within a row.  The dense blocks use the same layout at the leaf level.
// Together the coupling and dense blocks tile the N x N index set exactly once.
#ifndef FRACH2_BLOCKTREE_HPP
#define FRACH2_BLOCKTREE_HPP

#include <cstdint>
#include <string>
#include <vector>

#include "FracH2_ClusterTree.hpp"
#include "FracH2_Png.hpp"  // writePNG, for the includers of this header too

namespace frach2 {

enum class Admissibility {
  EtaTimesDistance,       ///< eta ||c_t - c_s|| > (D_t + D_s)/2   (H2Opus; default)
  DistanceGreaterEtaDiam  ///< ||c_t - c_s|| > eta (D_t + D_s)/2   (paper's printed formula)
};

/// Relative margin by which the admissibility inequality must hold: exact ties (common
/// on uniform grids) are inadmissible independently of rounding and FMA contraction.
inline constexpr double kAdmissibilityTieTolerance = 1e-12;

struct BlockTreeParams {
  double eta = 0.8;  ///< admissibility parameter ("Eta"), > 0
  Admissibility admissibility = Admissibility::EtaTimesDistance;
  /// Minimum distance between the bounding boxes of an admissible pair ("Minimum gap",
  /// absolute, >= 0; 0 = none).  The scale-free condition above cannot know a length
  /// scale of the kernel: the smoothed DD kernel has its core and sign change within
  /// ~1.2 smoothing lengths s, and pairs of small (half-full) leaves only a few s apart
  /// interpolate far worse than the same eta promises elsewhere; a gap of a few s restores
  /// the accuracy of full leaves at equal or lower memory (benchmarks/NOTES.md).
  double min_gap = 0.0;
};

class BlockTree {
 public:
  using index_type = std::int64_t;

  BlockTree() = default;
  /// Throws std::invalid_argument if eta is not a finite number > 0.
  BlockTree(const ClusterTree& tree, const BlockTreeParams& params = {});

  double eta() const { return eta_; }
  Admissibility admissibility() const { return form_; }
  double minGap() const { return min_gap_; }
  int numLevels() const { return num_levels_; }

  const std::vector<index_type>& couplingRowPtr(int l) const { return cpl_ptr_[l]; }
  const std::vector<index_type>& couplingCol(int l) const { return cpl_col_[l]; }
  index_type numCoupling(int l) const { return static_cast<index_type>(cpl_col_[l].size()); }
  index_type numCouplingTotal() const;

  /// Dense blocks: rows are the leaves (leaf i = node levelBegin(L) + i).
  const std::vector<index_type>& denseRowPtr() const { return dense_ptr_; }
  const std::vector<index_type>& denseCol() const { return dense_col_; }
  index_type numDense() const { return static_cast<index_type>(dense_col_.size()); }

  /// Largest number of coupling blocks in one block row (over all levels).
  index_type maxCouplingPerRow() const;
  /// Largest number of dense blocks in one leaf row.
  index_type maxDensePerRow() const;
  /// Sparsity constant: max over block rows t of (coupling + dense blocks in row t).
  index_type sparsityConstant() const;

  /// Is (t, s) admissible under the condition above?
  static bool admissible(const ClusterTree& tree, index_type t, index_type s, double eta,
                         Admissibility form = Admissibility::EtaTimesDistance, double min_gap = 0.0);
  bool admissible(const ClusterTree& tree, index_type t, index_type s) const {
    return admissible(tree, t, s, eta_, form_, min_gap_);
  }

 private:
  double eta_ = 0.8;
  Admissibility form_ = Admissibility::EtaTimesDistance;
  double min_gap_ = 0.0;
  int num_levels_ = 0;
  std::vector<std::vector<index_type>> cpl_ptr_, cpl_col_;
  std::vector<index_type> dense_ptr_, dense_col_;
};

/// Write the block structure as a PNG image (like the paper's Fig. 4): `pixels` x `pixels`
/// (default: min(N, 1024)); dense blocks red, coupling blocks shaded by level (coarse
/// dark ... fine light green-blue), a thin grey outline around each block.
/// Throws std::runtime_error if the file cannot be written.
void writeBlockStructurePNG(const ClusterTree& tree, const BlockTree& blocks,
                            const std::string& filename, int pixels = 0);

}  // namespace frach2

#endif
