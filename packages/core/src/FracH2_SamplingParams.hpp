// FracH2_SamplingParams.hpp -- what an H^2 matrix built from products is asked (SamplingParams)
// and what it reports (SamplingStats: product columns and calls, colours, ranks, the estimated
// error, times), for both samplers (FracH2_H2Sampling.hpp lists them), and the check of the
// parameters they share.
#ifndef FRACH2_SAMPLING_PARAMS_HPP
#define FRACH2_SAMPLING_PARAMS_HPP

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {
struct TreePartition;
class PartExchange;

struct SamplingParams {
  int block_size = 64;      ///< "Sample block size": most columns per product call (>= 1)
  bool symmetric = true;    ///< M is symmetric: store pairs once, averaged
  int check_vectors = 8;    ///< random probes for SamplingStats::estimated_error (0: none)
  unsigned seed = 2718;     ///< seed of the probes and of the random samples
  // sampleH2 (adaptive bases) only:
  double eps = 1e-6;         ///< relative (Frobenius) tolerance of the bases, in (0, 1)
  int samples_per_batch = 16;  ///< Gaussian columns per column cluster and batch (>= 1)
  int max_batches = 8;       ///< at most this many batches per level (>= 1)
  int oversampling = 6;      ///< a block's sketch must have numerical rank <= samples - oversampling (>= 1)
  double kappa = 8.0;        ///< threshold constant, as CompressionParams::kappa
  // sampleH2, distributed: the sampled matrix is one part of `partition` (the part
  // exchange->part()); every part calls sampleH2 alike, M multiplies the part's rows (X and Y
  // full-length, cluster order: M reads X's rows of the part, writes Y's rows of the part).
  // Null: the whole matrix.
  const TreePartition* partition = nullptr;
  PartExchange* exchange = nullptr;
};

struct SamplingStats {
  std::int64_t product_columns = 0;  ///< columns multiplied by M (probes included)
  std::int64_t product_calls = 0;
  std::vector<int> colors_per_level;   ///< colours of the coupling pass per level (0: none)
  std::vector<int> columns_per_level;  ///< product columns per level
  std::vector<int> batches_per_level;  ///< sampleH2: Gaussian batches per level
  std::vector<int> max_rank_per_level; ///< sampleH2: ranks found
  std::vector<int> capped_levels;      ///< sampleH2: levels that hit max_batches with some block's
                                       ///< sketch still of full rank (bases there may miss eps)
  double norm_estimate = 0;            ///< sampleH2: ||M||_F estimate behind the threshold
  int dense_colors = 0;
  std::int64_t dense_columns = 0;
  double estimated_error = -1;  ///< ||M W - X W||_F / ||M W||_F, W random (check_vectors columns)
  double t_products = 0;        ///< seconds in M (fenced)
  double t_other = 0;           ///< seconds outside M (projections, X_l applies, colouring)
};

namespace detail {
inline void checkSamplingParams(const SamplingParams& p) {
  if (p.block_size < 1)
    throw std::invalid_argument("Sample block size = " + std::to_string(p.block_size) +
                                " must be >= 1 (columns per product with the sampled operator)");
  if (p.check_vectors < 0)
    throw std::invalid_argument("sampling check vectors = " + std::to_string(p.check_vectors) + " must be >= 0");
}

}  // namespace detail

}  // namespace frach2

#endif
