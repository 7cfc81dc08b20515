// FracH2_SkeletonFactorizationStats.hpp -- what a strong skeletonization factorization
// (FracH2_SkeletonFactorization.hpp) reports: kept apart so that the Tpetra adapter's
// declarations do not need Eigen.
#ifndef FRACH2_SKELETONFACTORIZATIONSTATS_HPP
#define FRACH2_SKELETONFACTORIZATIONSTATS_HPP

#include <cstdint>
#include <vector>

namespace frach2 {

struct SkeletonFactorizationStats {
  /// Per level (0 = root ... leaf level): the largest and the mean number of active unknowns a
  /// cluster keeps after its skeletonization (its skeleton), and the seconds the level took.
  std::vector<int> max_skeleton_per_level, max_active_per_level;
  std::vector<double> mean_skeleton_per_level, seconds_per_level;
  /// Unknowns left for the dense Cholesky factor at the root.
  std::int64_t root_unknowns = 0;
  /// Blocks that held fill between clusters not near each other (summed over the levels).
  std::int64_t fill_blocks = 0;
  /// Pivot blocks that were not numerically positive definite and were made so (their
  /// eigenvalues raised to a floor): each is a place where the tolerance was too coarse.
  int repaired_pivots = 0;
  /// Bytes of the stored factors (what the apply reads).
  std::int64_t bytes = 0;
  /// Construction: weights (far-field Gram matrices), skeletonization (pivoted QR), elimination
  /// (Cholesky pivots and Schur updates), assembly (the parents' blocks); and the total.
  double seconds_weights = 0, seconds_skeletons = 0, seconds_elimination = 0, seconds_assembly = 0,
         seconds_total = 0;
};

}  // namespace frach2

#endif
