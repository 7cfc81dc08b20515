// FracH2_HyperpowerStats.hpp -- parameters and statistics of the hyperpower approximate
// inverse (FracH2_Hyperpower.hpp), in a light header for code that only reports them
// (the Tpetra preconditioner's users).
#ifndef FRACH2_HYPERPOWER_STATS_HPP
#define FRACH2_HYPERPOWER_STATS_HPP

#include <cstdint>
#include <functional>
#include <ostream>
#include <vector>

#include "FracH2_H2Stats.hpp"

namespace frach2 {
struct TreePartition;
class PartExchange;

/// The polynomial of each iteration, X_{p+1} = X_p q(At X_p) (FracH2_Hyperpower.hpp).
enum class InversePolynomial {
  Hyperpower,  ///< "Hyperpower" (default): q = 1 + R + ... + R^{v-1}, residual (1 - mu)^v (the paper's)
  Chebyshev    ///< "Chebyshev": the residual polynomial 1 - mu q(mu) of degree v smallest on the
               ///< interval known to hold the spectrum of At X_p (same cost; far smaller residuals
               ///< for well-conditioned At, but its iterates oscillate and are not compressible
               ///< when At is ill-conditioned: FracH2_Hyperpower.hpp)
};

/// The first iterate X_0 (FracH2_Hyperpower.hpp, START).
enum class InverseStart {
  ScaledIdentity,  ///< "Scaled identity": X_0 = I / lambda_max(At) (the paper's, with its bound of lambda_max)
  BlockJacobi      ///< "Block Jacobi": X_0 = D^{-1} / lambda_max(D^{-1} At), D the leaf diagonal blocks of At
};

/// Parameters of hyperpowerInverse; names as in the XML sublist "Approximate inverse".
struct HyperpowerParams {
  InversePolynomial polynomial = InversePolynomial::Hyperpower;  ///< "Polynomial"
  int order = 4;                 ///< "Order" v >= 2 (2: Newton-Schulz; the paper uses 8 and 16;
                                 ///< two iterations of 4 = one of 16 at 7 / 31 of the products)
  InverseStart start = InverseStart::BlockJacobi;  ///< "Start": the first iterate (FracH2_Hyperpower.hpp, START)
  int first_order = 0;           ///< "First order": v of the first iteration (0: Order); it
                                 ///< applies only At (X_0 is a multiple of I), so it is cheap
  double sigma = 1e-4;           ///< "Regularization" sigma >= 0: At = scale K + sigma I
  int max_iterations = 10;       ///< "Iterations": at most this many (>= 1)
  double tolerance = 0.7;        ///< "Residual tolerance": stop when ||At X - I||_2 < it; 0 = never early, else in (0, 1)
  double iterate_eps = 1e-5;     ///< "Iterate tolerance" in (0, 1): compression of each iterate
                                 ///< (the tightest; early iterates get the graded one below)
  double loosest_iterate_eps = 1e-3;  ///< "Loosest iterate tolerance" in (0, 1): iterate p is built to
                                      ///< min(this, max(iterate_eps, 0.1 / kappa_p)), kappa_p =
                                      ///< min(v_1 ... v_p, lambda / sigma) bounds lambda ||X_p||
                                      ///< (FracH2_Hyperpower.hpp, GRADED TOLERANCES); <= iterate_eps: fixed
  double final_eps = 1e-5;       ///< "Final tolerance" in (0, 1): compression of the last iterate
  int block_size = 64;           ///< "Sample block size" >= 1: columns per product
  unsigned seed = 1;             ///< "Random seed": power-iteration start vectors, probes
  int power_iterations = 20;     ///< "Power iterations" >= 2: for lambda_max and the residual estimate
  bool error_on_divergence = false;  ///< "On divergence" = "Error"; default "Best iterate": return the
                                     ///< iterate with the smallest residual estimate if it is < 1
                                     ///< (a warning), an error only if none is
  int solves = 0;                ///< "Time-to-solution solves": 0 = off; n >= 1: also stop when the
                                 ///< next iteration is predicted to cost more than the CG time it
                                 ///< saves over n solves (FracH2_Hyperpower.hpp, TIME TO SOLUTION)
  double cg_tolerance = 1e-10;   ///< "CG tolerance": the solves' relative residual (that prediction)
  double cg_iteration_seconds = 0;  ///< "CG iteration seconds": one CG iteration with the inverse;
                                    ///< 0 = 2 x one apply of the iterate (the operator and the
                                    ///< inverse are of about one size)
  /// TIME TO SOLUTION on several processes running the same iterations (ApproximateInverse on
  /// MPI ranks): agrees a measured time over them (the largest), so that all stop at the same
  /// iterate; called the same number of times on each.  Null: the value itself.
  std::function<double(double)> agree;
  std::ostream* log = nullptr;   ///< per-iteration progress lines (null: silent)
  /// DISTRIBUTED (FracH2_Hyperpower.hpp): K is one part of `partition`, and every part runs the
  /// iterations alike, exchanging through `exchange`; null for the whole matrix.
  const TreePartition* partition = nullptr;
  PartExchange* exchange = nullptr;
};

struct HyperpowerIterationInfo {
  int iteration = 0;           ///< p + 1
  int order = 0;               ///< v of this iteration
  double residual = 0;         ///< estimate of ||At X_{p+1} - I||_2
  double interval_low = 0;     ///< Chebyshev: the interval [low, high] assumed to hold the
  double interval_high = 0;    ///<   spectrum of At X_p (0, 0 for Hyperpower)
  double predicted = 0;        ///< the residual exact products would give (max |1 - mu q(mu)| there)
  double seconds = 0;          ///< whole iteration
  double sampling_seconds = 0; ///< of which products with the polynomial
  double compress_seconds = 0;
  double sampling_error = 0;   ///< a-posteriori estimate of the sampled iterate (probes)
  double eps = 0;              ///< the tolerance this iterate was sampled and compressed to
  std::int64_t product_columns = 0;
  std::int64_t bytes = 0;      ///< memory of the compressed iterate
  double cg_iterations = 0;    ///< TIME TO SOLUTION: the CG bound's iterations with this iterate
                               ///< (0 when the rule is off)
  std::vector<int> max_rank_per_level;
};

struct HyperpowerStats {
  double lambda_max = 0;       ///< power-iteration estimate of lambda_max(At)
  double lambda_min_bound = 0; ///< Rayleigh-quotient estimate of lambda_min(At) (indefiniteness check)
  double x0_scale = 0;         ///< X_0 = x0_scale * I (Block Jacobi: X'_0 = x0_scale * I, X_0 = x0_scale * D^{-1})
  double total_seconds = 0;
  bool converged = false;      ///< tolerance > 0 and reached
  bool stalled = false;        ///< stopped at the accuracy floor (see FracH2_Hyperpower.hpp)
  bool stopped_for_time = false;  ///< TIME TO SOLUTION: the next iteration would have cost more
                                  ///< than it saves over HyperpowerParams::solves solves
  bool diverged = false;       ///< the iteration diverged; the best earlier iterate was returned
  int returned_iteration = 0;  ///< which iterate is returned (1-based)
  bool final_tolerance_rejected = false;  ///< the recompression to final_eps pushed the residual
                                          ///< past 1: the iterate at iterate_eps was kept
  double final_residual = 0;   ///< estimate of ||At X - I||_2 for the returned X (after its last compression)
  std::vector<HyperpowerIterationInfo> iterations;
  H2MemoryStats memory;        ///< of the returned inverse
};

}  // namespace frach2

#endif
