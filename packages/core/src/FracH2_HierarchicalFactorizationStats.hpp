// FracH2_HierarchicalFactorizationStats.hpp -- what a hierarchical factorization
// (FracH2_HierarchicalFactorization.hpp) reports: a plain struct, so that adapters and
// applications can print it without the engine's headers.
#ifndef FRACH2_HIERARCHICAL_FACTORIZATION_STATS_HPP
#define FRACH2_HIERARCHICAL_FACTORIZATION_STATS_HPP

#include <cstdint>
#include <vector>

namespace frach2 {

struct HierarchicalFactorizationStats {
  std::vector<int> max_rank_per_level, samples_per_level, rounds_per_level;
  std::vector<double> seconds_per_level;
  int capped_nodes = 0;        ///< nodes whose rank stopped at max_rank with larger values left
  int clamped_values = 0;      ///< scaled singular values >= MaxScaledSingularValue (capped)
  double largest_scaled_value = 0;
  std::int64_t product_columns = 0;  ///< columns applied with K (sibling blocks)
  double seconds_products = 0, seconds_solves = 0, seconds_algebra = 0, seconds_total = 0;
  std::int64_t bytes = 0;            ///< storage of the factors
};

}  // namespace frach2

#endif
