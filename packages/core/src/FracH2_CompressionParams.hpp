// FracH2_CompressionParams.hpp -- what the algebraic compression is asked (CompressionParams,
// the names of the XML parameter lists) and what it reports (CompressionStats: ranks, memory,
// the error bound, the stage times), with the checks every compression entry point applies to
// its parameters before any work.
//
// Apart from the compression's templates: a caller that only sets parameters or reads a
// summary needs nothing else.
#ifndef FRACH2_COMPRESSION_PARAMS_HPP
#define FRACH2_COMPRESSION_PARAMS_HPP

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "FracH2_H2Stats.hpp"

namespace frach2 {
/// Parameters of the algebraic compression (names as in the XML parameter lists).
struct CompressionParams {
  double eps = 1e-5;                ///< "Compression tolerance", 0 < eps < 1 (relative, Frobenius)
  double chunk_bytes = 256e6;       ///< working buffer for (re)generated coupling blocks
  std::int64_t check_rows = 64;     ///< buildCompressedH2Matrix: rows sampled for the measured error (0: none)
  bool print_warning = true;        ///< print the warning (tolerance not reached) to stderr
  double kappa = 8.0;               ///< threshold constant of the rank criterion (> 0; FracH2_CompressTruncation.hpp)
  /// Recompression passes at the same threshold until no rank changes (>= 0): each pass
  /// sees the already truncated bases and drops a little more (memory), at ~1/4 of the
  /// first pass's time each (benchmarks/compression.md measures the trade).
  int max_refinement_passes = 1;
  /// buildCompressedH2Matrix: orthogonalise the interpolation bases of congruent subtrees once
  /// (congruentNodes; the same result to rounding, less memory on grids).  false: per node.
  bool share_congruent_bases = true;
  /// "Compression weights": how the block-row weights are held (the rank criterion is the same).
  ///  Qr: Z_t from the Householder QR of the stacked blocks (FracH2_CompressWeights.hpp), accurate to rounding.
  ///  Gram: the r1_t x r1_t Gram matrix G_t = W_t W_t^T, sums of per-class products S~ S~^T (one
  ///    per class of congruent blocks, GEMMs only) and E'_t G_parent E'_t^T; the truncation takes
  ///    the eigenvalues of Ehat G Ehat^T.  Faster (benchmarks/compression.md).  Squaring
  ///    resolves singular values down to ~1e-8 of a node's ||Z_t|| only: measured on the 2D
  ///    grids of bench_compress, the same ranks, bound and error as Qr at 1e-5 ... 1e-8, the
  ///    bound 16 % larger at 1e-10, and at 1e-12 the error 3x Qr's and the bound near eps; Auto
  ///    stops at 1e-8 (about the square root of the unit roundoff: below it each dropped eigenvalue's
  ///    rounding, ~1e-16 lambda_max, is no longer small next to the budget eps^2 ||A||^2).
  ///  Auto (default): Gram for eps >= gram_min_eps, else Qr.
  enum class Weights { Auto, Qr, Gram };
  Weights weights = Weights::Auto;
  double gram_min_eps = 1e-8;  ///< Auto: the smallest eps that takes Gram (~sqrt of the unit roundoff)
  bool gramWeights() const {
    return weights == Weights::Gram || (weights == Weights::Auto && eps >= gram_min_eps);
  }
  /// Where buildCompressedH2Matrix runs its two largest batches of small products, the Gram
  /// weights' G_t = E'_t G_parent E'_t^T + class products (one per node) and the projection
  /// S' = H_t S H_s^T (one per coupling block): FracH2_CompressDevice.hpp.
  ///  Auto (default): in Device's execution space when Device's memory is not the host's (a GPU),
  ///    else on the host threads (Eigen).
  ///  Host: on the host threads.
  ///  Device: in Device's execution space, also on a host build (how the tests compare the two).
  /// The QR weights, the orthogonalisation, the truncation's eigenproblems, the refinement passes,
  /// compress(A) and a part of a distributed matrix stay on the host threads.
  enum class LinearAlgebra { Auto, Host, Device };
  LinearAlgebra linear_algebra = LinearAlgebra::Auto;
  /// linear_algebra on Device: the device work arrays per launch (the parent's G and G E'^T per
  /// row; H_s^T and S H_s^T per block where they do not fit in team scratch); larger batches are
  /// launched in parts.
  double device_work_bytes = 256e6;
  /// The XML name ("Compression weights": "Auto", "QR", "Gram"); anything else throws, naming it.
  static Weights weightsFromName(const std::string& name) {
    if (name == "Auto") return Weights::Auto;
    if (name == "QR") return Weights::Qr;
    if (name == "Gram") return Weights::Gram;
    throw std::invalid_argument("frach2: \"Compression weights\" = \"" + name +
                                "\", expected \"Auto\", \"QR\" or \"Gram\"");
  }
};

/// What compression did: ranks per level, memory before/after per part, error bound, times.
struct CompressionStats {
  double eps = 0;
  double norm_fro = 0;        ///< ||A||_F of the input H^2 matrix (dense + far field)
  double norm_fro_dense = 0;  ///< ||dense part||_F
  double threshold = 0;       ///< tau (absolute), see the rank criterion
  double dropped = 0;         ///< D = sum of dropped sigma^2
  double error_bound = 0;     ///< sqrt(c D) / ||A||_F  (<= eps)
  int threshold_tries = 0;
  int refinement_passes = 0;        ///< passes at the same tau until no rank changes
  double dropped_refinement = 0;    ///< sigma^2 dropped by those passes
  bool refinement_stopped_by_bound = false;  ///< a further pass would have exceeded eps
  int top_level = -1;         ///< coarsest level with coupling blocks
  std::vector<int> rank_min, rank_max;  ///< per level, compressed (nodes of levels < top: 0)
  std::vector<double> rank_mean;
  std::vector<int> input_rank_max, ortho_rank_max;  ///< per level: input and orthonormal ranks
  H2MemoryStats before, after;
  bool before_estimated = false;  ///< lean build: "before" is the (never allocated) estimate
  std::int64_t peak_rss_bytes = 0;
  /// lean build: nodes whose orthogonalised basis (Q, R, E') is a congruent node's (congruentNodes)
  std::int64_t congruent_nodes_shared = 0;
  /// lean build: coupling blocks the weights and the projection asked for, and those evaluated
  /// (one per class of congruent blocks, CongruentBlocks in the weights' and projection's chunks)
  std::int64_t coupling_blocks_requested = 0, coupling_blocks_evaluated = 0;
  bool gram_weights = false;  ///< the weights were Gram matrices (CompressionParams::Weights)
  bool device_linear_algebra = false;  ///< CompressionParams::linear_algebra took Device's execution space
  // seconds (fenced)
  double t_tree = 0, t_bases = 0, t_dense = 0;        // (lean build) interpolation parts
  double t_ortho = 0;                                 // orthogonalisation
  double t_weights_kernel = 0, t_weights_la = 0;      // downsweep: block generation / linear algebra
  double t_truncate = 0;                              // truncation upsweep(s)
  double t_project_kernel = 0, t_project_la = 0;      // projection: block generation / linear algebra
  double t_check = 0;                                 // measured error
  double measured_error = -1;  ///< vs direct kernel sums on sampled rows (-1: not measured)
  std::int64_t measured_rows = 0;
  bool tolerance_reached = true;
  std::string warning;
  /// Interpolation time of the lean build: tree + grids/bases/transfers + dense + first
  /// generation of the coupling blocks (what the interpolatory construction would cost).
  double interpolationSeconds() const { return t_tree + t_bases + t_dense + t_weights_kernel; }
  /// The rest: the algebraic compression proper (incl. the regeneration for the projection).
  double compressionSeconds() const {
    return t_ortho + t_weights_la + t_truncate + t_project_kernel + t_project_la;
  }
  std::string summary() const {
    std::ostringstream os;
    os << "compression: eps " << eps << ", ||A||_F " << norm_fro << " (dense " << norm_fro_dense
       << "), tau " << threshold << " (" << threshold_tries << " tr" << (threshold_tries == 1 ? "y" : "ies")
       << ", " << refinement_passes << " refinement pass" << (refinement_passes == 1 ? "" : "es")
       << "), error bound " << error_bound << ", weights " << (gram_weights ? "Gram" : "QR")
       << (device_linear_algebra ? ", products on the device" : "") << "\n";
    if (congruent_nodes_shared > 0)
      os << "  orthogonalised bases of " << congruent_nodes_shared
         << " nodes shared with congruent nodes (translates)\n";
    if (coupling_blocks_evaluated < coupling_blocks_requested)
      os << "  coupling blocks evaluated " << coupling_blocks_evaluated << " of " << coupling_blocks_requested
         << " (congruent blocks once per chunk)\n";
    if (measured_error >= 0)
      os << "  measured relative error " << measured_error << " on " << measured_rows
         << " rows vs direct kernel sums" << (tolerance_reached ? "" : "  ** TOLERANCE NOT REACHED **")
         << "\n";
    os << "  level  in.max  orth.max  min  max  mean\n";
    for (std::size_t l = 0; l < rank_max.size(); ++l) {
      char buf[128];
      std::snprintf(buf, sizeof buf, "  %5zu  %6d  %8d  %3d  %3d  %6.1f\n", l,
                    l < input_rank_max.size() ? input_rank_max[l] : 0,
                    l < ortho_rank_max.size() ? ortho_rank_max[l] : 0, rank_min[l], rank_max[l],
                    rank_mean[l]);
      os << buf;
    }
    auto mb = [](std::int64_t b) { return double(b) / 1e6; };
    char buf[512];
    std::snprintf(buf, sizeof buf,
                  "  memory MB %-10s dense %.1f, bases %.1f, transfers %.1f, couplings %.1f, low rank %.1f, total %.1f\n",
                  before_estimated ? "before(est)" : "before", mb(before.dense_bytes), mb(before.basis_bytes),
                  mb(before.transfer_bytes), mb(before.coupling_bytes), mb(before.lowRankBytes()),
                  mb(before.totalBytes()));
    os << buf;
    std::snprintf(buf, sizeof buf,
                  "  memory MB %-10s dense %.1f, bases %.1f, transfers %.1f, couplings %.1f, low rank %.1f, total %.1f\n",
                  "after", mb(after.dense_bytes), mb(after.basis_bytes), mb(after.transfer_bytes),
                  mb(after.coupling_bytes), mb(after.lowRankBytes()), mb(after.totalBytes()));
    os << buf;
    std::snprintf(buf, sizeof buf,
                  "  seconds: tree %.2f bases %.2f dense %.2f ortho %.2f weights(kernel %.2f, la %.2f) truncate %.2f "
                  "project(kernel %.2f, la %.2f) check %.2f\n",
                  t_tree, t_bases, t_dense, t_ortho, t_weights_kernel, t_weights_la, t_truncate,
                  t_project_kernel, t_project_la, t_check);
    os << buf;
    if (!warning.empty()) os << "  WARNING: " << warning << "\n";
    return os.str();
  }
};

namespace detail {
inline void checkKappa(double kappa) {
  if (!(kappa > 0.0) || !std::isfinite(kappa)) {
    std::ostringstream os;
    os << "frach2::compress: CompressionParams::kappa = " << kappa << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
}

inline void checkRefinementPasses(int passes) {
  if (passes < 0) {
    std::ostringstream os;
    os << "frach2::compress: CompressionParams::max_refinement_passes = " << passes << ", expected an integer >= 0";
    throw std::invalid_argument(os.str());
  }
}

inline void checkCompressionTolerance(double eps) {
  if (!(eps > 0.0) || !(eps < 1.0) || !std::isfinite(eps)) {
    std::ostringstream os;
    os << "frach2::compress: \"Compression tolerance\" eps = " << eps
       << ", expected a number with 0 < eps < 1";
    throw std::invalid_argument(os.str());
  }
}
}  // namespace detail

}  // namespace frach2

#endif
