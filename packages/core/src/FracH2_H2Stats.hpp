// FracH2_H2Stats.hpp -- memory accounting and structure report of an H2Matrix.
#ifndef FRACH2_H2STATS_HPP
#define FRACH2_H2STATS_HPP

#include <cstdint>
#include <string>
#include <vector>

namespace frach2 {

/// Bytes of the representation (values only; index arrays are reported separately).
struct H2MemoryStats {
  std::int64_t dense_bytes = 0;     ///< near-field blocks k(x_i, x_j)
  std::int64_t basis_bytes = 0;     ///< leaf bases U_t (V = U for symmetric kernels)
  std::int64_t transfer_bytes = 0;  ///< transfer matrices E_t
  std::int64_t coupling_bytes = 0;  ///< coupling blocks S_ts
  std::int64_t index_bytes = 0;     ///< offsets / block lists / permutation (device)

  std::int64_t lowRankBytes() const { return basis_bytes + transfer_bytes + coupling_bytes; }
  /// dense + low rank (the bytes one apply has to stream at least once).
  std::int64_t totalBytes() const { return dense_bytes + lowRankBytes(); }
  std::string summary() const;  ///< human-readable, multi-line
  std::string json() const;     ///< one JSON object
};

/// Structure of an H2Matrix: tree, blocks per level, ranks, memory.
struct H2Structure {
  int dim = 0;
  std::int64_t num_points = 0;
  std::int64_t leaf_size = 0;
  int num_levels = 0;               ///< levels of the cluster tree (root = 0, leaves = L)
  std::int64_t num_leaves = 0;
  double eta = 0.0;
  std::string admissibility;        ///< the admissibility form, as a formula
  int cheb_points = 0;              ///< m (Chebyshev points per dimension), 0 if not interpolated
  bool symmetric = false;
  std::vector<std::int64_t> coupling_blocks_per_level;  ///< size num_levels
  std::vector<std::int64_t> dense_blocks_per_level;     ///< size num_levels (only leaf level != 0)
  std::vector<int> max_rank_per_level;                  ///< size num_levels
  std::vector<int> min_rank_per_level;                  ///< size num_levels
  std::int64_t num_coupling_blocks = 0;
  std::int64_t num_dense_blocks = 0;
  std::int64_t num_dense_stored_blocks = 0;  ///< distinct storage (symmetric mirrors and congruent blocks share)
  std::int64_t max_coupling_per_row = 0;
  std::int64_t max_dense_per_row = 0;
  std::int64_t sparsity_constant = 0;  ///< max over block rows of coupling + dense blocks
  H2MemoryStats memory;
  std::string summary() const;  ///< human-readable table
  std::string json() const;     ///< one JSON object
};

}  // namespace frach2

#endif
