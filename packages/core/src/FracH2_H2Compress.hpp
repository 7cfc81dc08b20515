// FracH2_H2Compress.hpp -- algebraic compression of an H^2 matrix to a tolerance (paper §3.3).
//
//   H2Matrix<Device> compress(const H2Matrix<Device>& A, double eps, CompressionStats* = nullptr);
//   H2Matrix<Device> buildCompressedH2Matrix<Device>(coords, n, dim, kernel, H2Params,
//                                                    CompressionParams, CompressionStats* = nullptr);
//
// The second one never holds the uncompressed couplings: it generates the Chebyshev
// grids, leaf bases and transfers, and regenerates the coupling blocks S_ts from the
// kernel (a working buffer of CompressionParams::chunk_bytes at a time) twice: once for
// the block-row weights, once for the projection onto the truncated bases.  Both
// functions produce a new H2Matrix on the same ClusterTree/BlockTree with per-node ranks
// (V = U kept; ranks 0 above the coarsest level holding a coupling block).  For a kernel of
// x - y on congruent subtrees (a grid) it evaluates, and in the weights transforms, one
// coupling block per class of translates (CongruentBlocks): on a uniform grid a level's
// thousands of blocks are a few hundred classes.
//
// ALGORITHM (notation: r0_t input rank, r1_t orthonormal rank, k_t compressed rank)
//  1 Orthogonalise (upsweep).  Leaf: U_t = Q_t R_t (Householder QR, r1_t = min(|t|, r0_t)).
//    Parent p of c1, c2: [R_c1 E_c1; R_c2 E_c2] = Qhat R_p, r1_p = min(r1_c1 + r1_c2, r0_p);
//    the new transfers E'_c are the row blocks of Qhat, so U_p = Q_p R_p with Q_p
//    orthonormal and nested.  Couplings in these bases: S~_ts = R_t S_ts R_s^T.
//  2 Block-row weights (downsweep, levels top..L).  For node t, the far field of its rows
//    (own coupling blocks and those of all ancestors, restricted to t) is Q_t W_t with
//    W_t = [S~_ts1 ... S~_tsk, E'_t W_parent]; we keep a triangular Z_t with
//    Z_t Z_t^T = W_t W_t^T: Z_t^T = R of the QR of the stacked matrix
//    [ (E'_t Z_parent)^T ; S~_ts1^T ; ... ]  (r1_t columns).  For a non-symmetric kernel
//    the column blocks S~_st are stacked as well (the one basis must serve rows and columns).
//    Gram weights (CompressionParams::Weights, the default for eps >= 1e-8): G_t = W_t W_t^T
//    itself, G_t = E'_t G_parent E'_t^T + sum S~_ts S~_ts^T (+ S~_st^T S~_st), the products
//    formed once per class of congruent blocks: GEMMs only, no stack.  Step 3 then takes the
//    eigenpairs of Ehat G_t Ehat^T (the left singular vectors and sigma^2 of Ehat Z_t).
//  3 Truncation (upsweep).  Leaf: SVD Z_t = P S W^T; the new basis is Q_t P(:,1:k).
//    Parent: Ehat_p = [G_c1 E'_c1; G_c2 E'_c2] (G_c = new child basis^T x old child basis),
//    SVD of Ehat_p Z_p = P S W^T; the new transfers are the row blocks of P(:,1:k) and
//    G_p = P(:,1:k)^T Ehat_p.  Every new basis is orthonormal and nested.
//  4 Projection.  S'_ts = H_t S_ts H_s^T with H_t = G_t R_t (k_t x r0_t), from the stored
//    (compress) or regenerated (buildCompressedH2Matrix) S_ts.  Dense blocks are unchanged.
//
// RANK CRITERION (exact, documented; CompressionStats reports every number):
//   Keep the singular values sigma > tau at every node (a global absolute threshold), with
//       tau^2 = budget / (kappa * N_b),   budget = eps^2 ||A||_F^2 / c,
//   c = 2 for symmetric matrices (the row and the column projection both err), c = 1 for
//   non-symmetric ones (the weights hold rows and columns), N_b = number of nodes carrying a
//   basis (levels top..L), kappa = CompressionParams::kappa (8), ||A||_F the Frobenius norm of the input H^2 matrix
//   (dense part exact, far field exact from the S~_ts in orthonormal bases).
//   With orthonormal nested bases (Börm, "Efficient numerical methods for non-local
//   operators", ch. 6) the truncation error is bounded by the dropped singular values:
//       ||A - A_c||_F^2 <= c * D,   D = sum over nodes of the dropped sigma^2.
//   After the upsweep D is known exactly; if c D > eps^2 ||A||_F^2 tau is lowered
//   (tau <- 0.9 tau sqrt(budget / D), at most 8 times, then the strict tau^2 = budget / sum_t r1_t
//   which guarantees it) and the upsweep (cheap: small SVDs) is repeated.  Hence always
//       ||A - A_c||_F <= eps ||A||_F            (CompressionStats::error_bound = sqrt(cD)/||A||_F).
//   A relative apply error measured with a random vector estimates ||E||_F/||A||_F, so the
//   measured error of the compressed operator against the exact kernel is at most
//   eps + (interpolation error), i.e. <= 2 eps whenever the interpolation (m) reaches eps.
//   buildCompressedH2Matrix measures it on CompressionParams::check_rows sampled rows against
//   direct kernel sums and, if it exceeds 2 eps, sets tolerance_reached = false, fills
//   `warning` (with the measured error; usually m is too small for eps) and prints it.
//   Refinement: the first pass's row weights still hold the parts that the column
//   projection removes, so a second pass at the same tau can drop a few more sigma.  Passes
//   at the same tau are repeated on the (cheap, low-rank) result until no rank changes (at
//   most 4; their dropped energy is added to error_bound by the triangle inequality, and a
//   pass that would take it above eps is not taken).  With a threshold rule (not "use up
//   the budget") the result is a fixed point: compressing A_c again at the same eps drops
//   nothing and changes the product by ~1e-17 (tested).
//
// DISTRIBUTED (buildCompressedH2MatrixPart, issue 11): each part of a TreePartition runs the four
// stages on its rows only (CompressCore::setPartition): leaf QRs and the upsweep of its subtrees;
// then one exchange of the R factors of the clusters it needs from the others (the split level's
// nodes, for the shared levels above the split, which every part computes alike, and the
// coupling columns of its rows, for S~ = R_t S R_s^T); the weights of its rows (norms summed
// over the parts); per threshold try of the truncation one gather of the ranks and of the split
// level's G; the projectors H of its coupling columns; its blocks.  Messages are per cluster
// (PartExchange::allToAll, a few dozen calls), never a block.  The result equals the slice of the
// whole build (same ranks, same bound, products to rounding; tested on 1-4 MPI ranks).
// Congruent bases are shared only within a part and only along whole subtrees: the QR of a
// rank-deficient leaf basis is not unique, so congruent nodes orthogonalised on two parts hold
// different (equally valid) factors, and a parent may reuse another's R and E' only if their
// children's factors are the same numbers (CompressCore::localCongruence).
//
// EXECUTION: kernel evaluations (grids, bases, transfers, coupling blocks, dense blocks)
// run as Kokkos kernels in Device's execution space.  The small dense QR/SVD per node
// run on the HOST through Eigen in this first version, batched per level (or per chunk of
// a level) as hostParallelFor over all host cores (std::thread: Debian's Kokkos has only the
// Serial backend); their data live in host Views (Device data are mirrored).  A GPU version
// would call batched QR/SVD instead: the QR exists as one Kokkos kernel over a level's matrices
// (FracH2_BatchedQR.hpp, tested against Eigen; not called here yet), the SVD does not.
// The two largest batches of products, the Gram weights' rows and the projection of the coupling
// blocks, run as Kokkos team kernels in Device's execution space where
// CompressionParams::linear_algebra says so (by default on a GPU; FracH2_CompressDevice.hpp):
// then only the class products and the projectors go up to the device and the Gram pool comes
// back once for the truncation.
#ifndef FRACH2_H2COMPRESS_HPP
#define FRACH2_H2COMPRESS_HPP

#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <unordered_map>
#include <thread>
#include <mutex>
#include <exception>
#include <functional>
#include <cstdlib>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Kokkos_Core.hpp>

#include "FracH2_BlockTree.hpp"
#include "FracH2_Chebyshev.hpp"
#include "FracH2_ClusterTree.hpp"
#include "FracH2_CompressDevice.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Matrix.hpp"
#include "FracH2_HostParallel.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_H2Slice.hpp"
#include "FracH2_PartExchange.hpp"
#include "FracH2_TreePartition.hpp"

namespace frach2 {

/// Parameters of the algebraic compression (names as in the XML parameter lists).
struct CompressionParams {
  double eps = 1e-5;                ///< "Compression tolerance", 0 < eps < 1 (relative, Frobenius)
  double chunk_bytes = 256e6;       ///< working buffer for (re)generated coupling blocks
  std::int64_t check_rows = 64;     ///< buildCompressedH2Matrix: rows sampled for the measured error (0: none)
  bool print_warning = true;        ///< print the warning (tolerance not reached) to stderr
  double kappa = 8.0;               ///< threshold constant of the rank criterion (> 0; see the top)
  /// Recompression passes at the same threshold until no rank changes (>= 0): each pass
  /// sees the already truncated bases and drops a little more (memory), at ~1/4 of the
  /// first pass's time each (benchmarks/compression.md measures the trade).
  int max_refinement_passes = 1;
  /// buildCompressedH2Matrix: orthogonalise the interpolation bases of congruent subtrees once
  /// (congruentNodes; the same result to rounding, less memory on grids).  false: per node.
  bool share_congruent_bases = true;
  /// "Compression weights": how the block-row weights are held (the rank criterion is the same).
  ///  Qr: Z_t from the Householder QR of the stacked blocks (below), accurate to rounding.
  ///  Gram: the r1_t x r1_t Gram matrix G_t = W_t W_t^T, sums of per-class products S~ S~^T (one
  ///    per class of congruent blocks, GEMMs only) and E'_t G_parent E'_t^T; the truncation takes
  ///    the eigenvalues of Ehat G Ehat^T.  2-3.5x faster (benchmarks/compression.md).  Squaring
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

using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MapM = Eigen::Map<RowMat>;
using CMapM = Eigen::Map<const RowMat>;
using HostVals = Kokkos::View<double*, Kokkos::HostSpace>;
using i64 = std::int64_t;

/// FRACH2_TRACE_MEMORY=1: the resident and peak memory after each phase of a compression
/// (stderr), to see which workspace sets the peak (benchmarks/paper/README.md), and the time
/// since the first trace (which phases the stage times leave out).
inline void traceMemory(const char* phase) {
  static const bool on = [] {
    const char* v = std::getenv("FRACH2_TRACE_MEMORY");
    return v != nullptr && v[0] == '1';
  }();
  static const auto t0 = std::chrono::steady_clock::now();
  if (on)
    std::fprintf(stderr, "frach2 memory: %-28s resident %8.1f MB, peak %8.1f MB, at %.3f s\n", phase,
                 currentResidentBytes() / 1e6, peakResidentBytes() / 1e6,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

inline double compressClock() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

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

inline HostVals hostAlloc(const char* label, i64 n) {
  HostVals v(Kokkos::view_alloc(std::string(label), Kokkos::WithoutInitializing),
             static_cast<std::size_t>(std::max<i64>(n, 0)));
  adviseHugePages(v.data(), v.extent(0) * sizeof(double));
  return v;
}
using ColMat = Eigen::MatrixXd;
using MapCol = Eigen::Map<ColMat>;

/// Grow a host buffer (huge-page advised, not initialised) to at least n entries.
inline void growHost(HostVals& v, i64 n, const char* label) {
  if (static_cast<i64>(v.extent(0)) >= n) return;
  const i64 cap = std::max<i64>(n, static_cast<i64>(1.25 * double(v.extent(0))));
  v = HostVals();
  v = hostAlloc(label, cap);
}

/// Per-thread scratch for the per-node stacks (up to a few MB each): allocating them per
/// node made glibc map/unmap fresh pages every time (page faults were ~30 % of the run).
inline double* scratch(int slot, std::size_t n) {
  thread_local std::vector<double> buf[3];
  if (buf[slot].size() < n) buf[slot].resize(std::max(n, buf[slot].size() * 3 / 2));
  return buf[slot].data();
}

/// Tensor Lagrange basis at reference point xi: out[q] = prod_k L_{q_k}(xi_k), q < m^d,
/// from the d x m one-dimensional values (m <= 64; larger m falls back to the product form).
KOKKOS_INLINE_FUNCTION void tensorLagrangeAll(const double* xi, int d, int m, const double* nodes,
                                              const double* weights, double* out) {
  const int r = d == 1 ? m : (d == 2 ? m * m : m * m * m);
  if (m > 64) {
    for (int q = 0; q < r; ++q) out[q] = cheb::tensorLagrange(q, xi, d, m, nodes, weights);
    return;
  }
  double Lv[3][64];
  for (int k = 0; k < d; ++k)
    for (int j = 0; j < m; ++j) Lv[k][j] = cheb::lagrange(j, xi[k], m, nodes, weights);
  if (d == 1) {
    for (int q = 0; q < m; ++q) out[q] = Lv[0][q];
  } else if (d == 2) {
    for (int j1 = 0; j1 < m; ++j1)
      for (int j0 = 0; j0 < m; ++j0) out[j0 + m * j1] = Lv[0][j0] * Lv[1][j1];
  } else {
    for (int j2 = 0; j2 < m; ++j2)
      for (int j1 = 0; j1 < m; ++j1)
        for (int j0 = 0; j0 < m; ++j0) out[j0 + m * (j1 + m * j2)] = Lv[0][j0] * Lv[1][j1] * Lv[2][j2];
  }
}

/// Index of block (row, col) in the level-l CSR of B (columns sorted), -1 if absent.
inline i64 findCouplingBlock(const BlockTree& B, int l, i64 row, i64 col) {
  const auto& ptr = B.couplingRowPtr(l);
  const auto& cl = B.couplingCol(l);
  const i64 i = row - ClusterTree::levelBegin(l);
  auto b = std::lower_bound(cl.begin() + ptr[i], cl.begin() + ptr[i + 1], col);
  if (b == cl.begin() + ptr[i + 1] || *b != col) return -1;
  return static_cast<i64>(b - cl.begin());
}

/// One block to fetch: (row, col) of level l, its index in the level CSR, and its offset in
/// the caller's buffer (raw block r0_row x r0_col, row-major).
struct BlockReq {
  i64 row, col, bidx, off;
};

/// Classes of congruent coupling blocks (CompressCore::block_congruence).  For a kernel of
/// x - y (Kernel::is_translation_invariant) and congruent subtrees (congruentNodes: the grids of
/// t and rep(t) are translates), the raw blocks S_ts and S_t's' are the same matrix when
/// rep(t) = rep(t'), rep(s) = rep(s') and the box offsets lo_s - lo_t and lo_s' - lo_t' agree
/// (to CongruenceScale::tol, the tolerance the node classes were formed with): then
/// S_ts = k(g_rep(t) + a_t, g_rep(s) + a_s) depends on a_s - a_t alone.  A chunk of blocks
/// evaluates (and, in the weights, transforms R S R^T) one block per class.  On a uniform grid
/// a level's thousands of coupling blocks fall into a few hundred classes.
class CongruentBlocks {
 public:
  /// rep: congruentNodes(T) (or null: every block is its own class).
  CongruentBlocks(const ClusterTree& T, const std::vector<i64>* rep) : T_(T), rep_(rep), scale_(T) {}
  bool enabled() const { return rep_ != nullptr; }
  /// The class of block (r, s) among those added since clear(), or -1.
  i64 find(i64 r, i64 s) const {
    if (!enabled()) return -1;
    const Key q = key(r, s);
    const auto it = map_.find(hash(q));
    if (it == map_.end()) return -1;
    for (const i64 c : it->second)
      if (same(keys_[c], q)) return c;
    return -1;
  }
  /// Adds (r, s) as a new class (after find gave -1); returns its index.
  i64 add(i64 r, i64 s) {
    if (!enabled()) return classes_++;  // (no keys: nothing is ever looked up)
    keys_.push_back(key(r, s));
    map_[hash(keys_.back())].push_back(classes_);
    return classes_++;
  }
  void clear() {
    map_.clear();
    keys_.clear();
    classes_ = 0;
  }

 private:
  struct Key {
    i64 rep_r = 0, rep_s = 0;
    double delta[3] = {0, 0, 0};
  };
  Key key(i64 r, i64 s) const {
    Key q;
    q.rep_r = rep_ ? (*rep_)[r] : r;
    q.rep_s = rep_ ? (*rep_)[s] : s;
    for (int k = 0; k < T_.dim(); ++k) q.delta[k] = T_.boxLo(s)[k] - T_.boxLo(r)[k];
    return q;
  }
  std::uint64_t hash(const Key& q) const {
    std::uint64_t h = CongruenceScale::mix(CongruenceScale::mix(0, static_cast<std::uint64_t>(q.rep_r)),
                                           static_cast<std::uint64_t>(q.rep_s));
    for (int k = 0; k < T_.dim(); ++k) h = scale_.mix(h, q.delta[k]);
    return h;
  }
  bool same(const Key& a, const Key& b) const {
    if (a.rep_r != b.rep_r || a.rep_s != b.rep_s) return false;
    for (int k = 0; k < T_.dim(); ++k)
      if (!(std::fabs(a.delta[k] - b.delta[k]) <= scale_.tol)) return false;
    return true;
  }
  const ClusterTree& T_;
  const std::vector<i64>* rep_;
  CongruenceScale scale_;
  std::unordered_map<std::uint64_t, std::vector<i64>> map_;
  std::vector<Key> keys_;
  i64 classes_ = 0;
};

/// Working state of one compression (host).
struct CompressCore {
  const ClusterTree* T = nullptr;
  const BlockTree* B = nullptr;
  bool symmetric = true;
  int L = 0, top = -1;
  i64 nn = 0;
  std::vector<int> r0, r1, w, k;
  std::vector<i64> q_off, R_off, E1_off;  // per node (size nn+1)
  /// Truncation factors per node (row-major): G_t (k_t x r1_t: new basis in the orthonormal
  /// one) and P_t ((k_c1 + k_c2) x k_t: the new transfers of t's children, stacked).
  std::vector<std::vector<double>> Gn, Pn;
  /// Block-row weights Z_t (r1_t x w_t, row-major) per node, from the downsweep (QR weights).
  std::vector<std::vector<double>> Zn;
  bool gram = false;  ///< CompressionParams::gramWeights() (configure)
  /// The Gram rows and the projection in Device's execution space (FracH2_CompressDevice.hpp;
  /// buildCompressedH2Matrix sets it from CompressionParams::linear_algebra).
  bool device_la = false;
  double device_work_bytes = 256e6;  ///< CompressionParams::device_work_bytes
  /// Optional (compressPass: the input's stored blocks, host-readable): block rq of level l where it
  /// is stored, and whether it is stored as its transpose (r0_col x r0_row).  The projection then
  /// reads the blocks in place instead of copying each chunk into `raw` (the refinement pass, where
  /// every block is its own class: the copy and its fresh pages were most of its projection).
  std::function<const double*(int, const BlockReq&, bool&)> stored_block;
  /// gram: the G_t of this part's rows (levels top..L) in one huge-page pool (per-node vectors
  /// made every first touch a 4 KB page fault: a third of the weights' time on the VM), each its
  /// lower triangle by rows, r1_t (r1_t + 1) / 2 values (half the memory; unpacked into thread
  /// scratch where used, O(r^2) next to the O(r^3) products).
  HostVals Zg;
  std::vector<i64> zg_off;
  /// G_t (r1_t x r1_t, row-major, symmetric) into `full`.
  void unpackGram(i64 t, double* full) const {
    const int n = r1[t];
    const double* g = Zg.data() + zg_off[t];
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) full[i64(i) * n + j] = full[i64(j) * n + i] = g[i64(i) * (i + 1) / 2 + j];
  }
  void packGram(i64 t, const double* full) {
    const int n = r1[t];
    double* g = Zg.data() + zg_off[t];
    for (int i = 0; i < n; ++i)
      for (int j = 0; j <= i; ++j) g[i64(i) * (i + 1) / 2 + j] = full[i64(i) * n + j];
  }
  /// The weights (Z_t or G_t), once the truncation has used them.
  void releaseWeights() {
    std::vector<std::vector<double>>().swap(Zn);
    Zg = HostVals();
  }
  /// The settings a compression takes from its parameters.
  void configure(const CompressionParams& p, CompressionStats& st) {
    chunk_bytes = p.chunk_bytes;
    kappa = p.kappa;
    gram = p.gramWeights();
    device_work_bytes = p.device_work_bytes;
    st.gram_weights = gram;
  }
  /// > 0: each Z_t is cut to the columns of a pivoted QR whose remainder has Frobenius norm
  /// <= z_drop (memory: Z is the largest workspace).  The singular values the truncation
  /// compares with tau then move by <= z_drop^2 / (2 tau) and D by <= r1_t z_drop^2 per node;
  /// buildCompressedH2Matrix sets z_drop = 1e-3 x a lower bound of every tau it may try.
  double z_drop = 0;
  i64 shared_nodes = 0;  // nodes whose Q/R live in a congruent node's storage (orthogonalize)
  HostVals Q, R, E1;
  HostVals raw, til, gprod;
  double norm2_far = 0, norm2_dense = 0;
  double chunk_bytes = 256e6;
  /// Non-null (buildCompressedH2Matrix, a translation-invariant kernel, the whole matrix): the
  /// node classes of orthogonalize's sharing; congruent coupling blocks are then evaluated and
  /// transformed once per chunk (CongruentBlocks).  The counts: blocks the four stages asked
  /// for, blocks evaluated.
  const std::vector<i64>* block_congruence = nullptr;
  i64 blocks_requested = 0, blocks_evaluated = 0;

  // ---- distributed: one part of a TreePartition (setPartition; absent: the whole matrix).
  // Every stage runs over the part's rows of each level (TreeShare: its subtrees, and the shared
  // levels above the split on every part alike); the factors of other parts' clusters that it
  // needs (need[part]: the split level's nodes for the shared upsweeps, the coupling columns of
  // its rows for S~ and the projection) come through `exchange`.  Sums over nodes (norms, the
  // dropped energy) add the shared levels on part 0 only.
  const TreePartition* partition = nullptr;
  PartExchange* exchange = nullptr;
  std::vector<TreeShare> shares;          // of every part
  std::vector<std::vector<i64>> need;     // per part q: the other parts' nodes whose factors q needs
  std::vector<char> present;              // this part stores factors of node t (its row or needed)
  int me = 0;

  bool distributed() const { return partition != nullptr && partition->parts > 1; }
  i64 rowBegin(int l) const { return distributed() ? shares[me].row_begin[l] : ClusterTree::levelBegin(l); }
  i64 rowEnd(int l) const { return distributed() ? shares[me].row_end[l] : ClusterTree::levelEnd(l); }
  bool isRow(i64 t) const {
    const int l = ClusterTree::levelOf(t);
    return t >= rowBegin(l) && t < rowEnd(l);
  }
  /// Whether this part adds level l's contributions to sums over all parts.
  bool countsLevel(int l) const { return !distributed() || l >= partition->level || me == 0; }
  int splitLevel() const { return distributed() ? partition->level : 0; }
  /// Index of level-l CSR entry g among this part's entries (its H2Matrix's numbering).
  i64 localEntry(int l, i64 g) const {
    return g - B->couplingRowPtr(l)[rowBegin(l) - ClusterTree::levelBegin(l)];
  }

  /// The level-l blocks with storage of their own among this part's rows (its H2Matrix's rule:
  /// a symmetric pair once when both rows are its own, a pair across parts in its row's
  /// orientation), as primaryBlocks.
  PrimaryBlocks primaryBlocksOf(int l) const {
    const auto& ptr = B->couplingRowPtr(l);
    const auto& col = B->couplingCol(l);
    const i64 lv = ClusterTree::levelBegin(l);
    PrimaryBlocks P;
    for (i64 t = rowBegin(l); t < rowEnd(l); ++t)
      for (i64 g = ptr[t - lv]; g < ptr[t - lv + 1]; ++g) {
        if (symmetric && col[g] < t && isRow(col[g])) continue;  // shares the storage of (s, t)
        P.block.push_back(g);
        P.row.push_back(t);
      }
    return P;
  }
  /// Whether this part stores level-l block (t, s) of its row t as the transpose of (s, t).
  bool readsTransposed(i64 t, i64 s) const { return symmetric && s < t && isRow(s); }

  /// Call after init(): this core computes part `part` of P (every part calls it alike).
  void setPartition(const TreePartition& P, int part, PartExchange* ex) {
    partition = &P;
    exchange = ex;
    me = part;
    present.assign(nn, 1);
    if (!distributed()) return;
    if (!ex || ex->parts() != P.parts || ex->part() != part)
      throw std::invalid_argument("frach2::compress: the PartExchange is not of this partition's part");
    shares.clear();
    for (int q = 0; q < P.parts; ++q) shares.push_back(shareOf(*T, P, q));
    need.assign(P.parts, {});
    for (int q = 0; q < P.parts; ++q) {
      std::vector<i64>& nq = need[q];
      const TreeShare& sq = shares[q];
      if (top >= 0) {
        for (int l = std::max(top, P.level); l <= L; ++l) {
          const auto& ptr = B->couplingRowPtr(l);
          const auto& col = B->couplingCol(l);
          const i64 lv = ClusterTree::levelBegin(l);
          for (i64 g = ptr[sq.row_begin[l] - lv]; g < ptr[sq.row_end[l] - lv]; ++g)
            if (!sq.ownsRow(l, col[g])) nq.push_back(col[g]);
        }
        if (top < P.level)
          for (i64 t = ClusterTree::levelBegin(P.level); t < ClusterTree::levelEnd(P.level); ++t)
            if (!sq.ownsRow(P.level, t)) nq.push_back(t);
      }
      std::sort(nq.begin(), nq.end());
      nq.erase(std::unique(nq.begin(), nq.end()), nq.end());
    }
    for (i64 t = 0; t < nn; ++t) present[t] = isRow(t);
    for (i64 t : need[me]) present[t] = 1;
  }

  /// The congruence classes a part may use: a node shares the factors of the first of ITS rows
  /// in the same class whose children share storage with its own children (a shared node's
  /// R and E' are only those of another if the children's R are the same numbers: the QR of a
  /// rank-deficient leaf basis is not unique, so the factors of congruent nodes computed apart,
  /// on two parts, differ); needed nodes of other parts keep their own.  The whole matrix:
  /// `congruent` itself (there every class is closed under children).
  std::vector<i64> localCongruence(const std::vector<i64>& congruent) const {
    if (!distributed()) return congruent;
    std::vector<i64> rep(nn);
    for (i64 t = 0; t < nn; ++t) rep[t] = t;
    for (int l = L; l >= 0; --l) {
      std::map<std::array<i64, 3>, i64> first;  // (class, children's reps) -> first row of this part
      for (i64 t = rowBegin(l); t < rowEnd(l); ++t) {
        const std::array<i64, 3> key = {congruent[t], l < L ? rep[2 * t + 1] : -1, l < L ? rep[2 * t + 2] : -1};
        rep[t] = first.emplace(key, t).first->second;
      }
    }
    return rep;
  }

  /// Sends, for every part q, the factor (size(t) values at src(t)) of each of this part's nodes
  /// in need[q]; receives those of need[me] into dst(t).  keep(t): only nodes it accepts (both
  /// sides apply it alike).  Collective; nothing for the whole matrix.
  template <class SizeFn, class SrcFn, class DstFn, class KeepFn>
  void exchangeNeeded(SizeFn&& size, SrcFn&& src, DstFn&& dst, KeepFn&& keep) {
    if (!distributed()) return;
    const int P = partition->parts;
    std::vector<std::vector<double>> send(P);
    for (int q = 0; q < P; ++q) {
      if (q == me) continue;
      for (i64 t : need[q]) {
        if (!keep(t) || partition->ownerOf(t) != me) continue;
        const double* v = src(t);
        send[q].insert(send[q].end(), v, v + size(t));
      }
    }
    const auto recv = exchange->allToAll(send);
    std::vector<std::size_t> at(P, 0);
    for (i64 t : need[me]) {
      if (!keep(t)) continue;
      const int p = partition->ownerOf(t);
      const std::size_t n = static_cast<std::size_t>(size(t));
      if (at[p] + n > recv[p].size()) throw std::logic_error("frach2::compress: a part sent fewer factors than expected");
      std::copy(recv[p].begin() + at[p], recv[p].begin() + at[p] + n, dst(t));
      at[p] += n;
    }
  }
  /// v[t] of every node at or below the split from its owner (v of this part's rows given).
  void gatherOwned(std::vector<int>& v) {
    if (!distributed()) return;
    const int P = partition->parts;
    std::vector<double> mine;
    for (int l = partition->level; l <= L; ++l)
      for (i64 t = rowBegin(l); t < rowEnd(l); ++t) mine.push_back(v[t]);
    const auto recv = exchange->allToAll(std::vector<std::vector<double>>(P, mine));
    for (int p = 0; p < P; ++p) {
      if (p == me) continue;
      std::size_t at = 0;
      for (int l = partition->level; l <= L; ++l)
        for (i64 t = shares[p].row_begin[l]; t < shares[p].row_end[l]; ++t) v[t] = static_cast<int>(recv[p].at(at++));
    }
  }

  void init(const ClusterTree& tree, const BlockTree& blocks, bool sym, const std::vector<int>& in_rank) {
    T = &tree;
    B = &blocks;
    symmetric = sym;
    L = tree.leafLevel();
    nn = tree.numNodes();
    top = -1;
    for (int l = 0; l <= L; ++l)
      if (blocks.numCoupling(l) > 0) { top = l; break; }
    r0 = in_rank;
    present.assign(nn, 1);
    r1.assign(nn, 0);
    w.assign(nn, 0);
    k.assign(nn, 0);
    if (top < 0) return;
    for (int l = L; l >= top; --l)
      for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t)
        r1[t] = l == L ? static_cast<int>(std::min<i64>(tree.size(t), r0[t]))
                       : std::min(r1[2 * t + 1] + r1[2 * t + 2], r0[t]);
  }
  bool active(i64 t) const { return top >= 0 && ClusterTree::levelOf(t) >= top; }
  /// Frees the factors and buffers of the four stages (the ranks stay, for rankStats).
  void releaseWorkspace() {
    Q = R = E1 = H = raw = til = gprod = HostVals();
    releaseWeights();
    std::vector<std::vector<double>>().swap(Gn);
    std::vector<std::vector<double>>().swap(Pn);
    releaseFreedHeap();
  }
  i64 leafBegin() const { return ClusterTree::levelBegin(L); }

  // ---------------------------------------------------------------- 1 orthogonalise
  /// leafBasis(t): const double* to U_t (|t| x r0_t); transfers(l) prepares level l and
  /// transfer(c): const double* to E_c (r0_c x r0_parent) of node c at level l.
  /// congruent (optional, congruentNodes): nodes whose input bases and transfers are equal
  /// because their subtrees are translates (interpolation bases); Q_t, R_t and the new
  /// transfers E'_c of t's children are then computed and stored once per class: the offsets
  /// of a node point to its representative's storage.  Only valid where the input bases
  /// depend on geometry alone (buildCompressedH2Matrix), not for compress(A).
  template <class LeafFn, class PrepFn, class TransferFn>
  void orthogonalize(LeafFn&& leafBasis, PrepFn&& prepareTransfers, TransferFn&& transfer,
                     const std::vector<i64>* congruent = nullptr) {
    if (top < 0) return;
    const bool share = congruent != nullptr && static_cast<i64>(congruent->size()) == nn;
    auto owner = [&](i64 t) { return share ? (*congruent)[t] : t; };
    // E'_c is a row block of its parent's QR: shared when the parent is.
    auto e1Owner = [&](i64 c) {
      if (!share || c == 0) return c;
      const i64 p = ClusterTree::parent(c), rp = (*congruent)[p];
      return rp == p ? c : c - (2 * p + 1) + (2 * rp + 1);
    };
    q_off.assign(nn + 1, 0);
    R_off.assign(nn + 1, 0);
    E1_off.assign(nn + 1, 0);
    i64 nq = 0, nr = 0, ne = 0;
    shared_nodes = 0;
    for (i64 t = 0; t < nn; ++t) {
      const bool leaf = T->isLeaf(t);
      if (owner(t) == t) {
        q_off[t] = nq;
        R_off[t] = nr;
        // (a part: Q of its own leaves, R of its rows and of the needed nodes, E' below its rows)
        nq += leaf && active(t) && isRow(t) ? T->size(t) * r1[t] : 0;
        nr += active(t) && present[t] ? i64(r1[t]) * r0[t] : 0;
      } else {
        q_off[t] = q_off[owner(t)];
        R_off[t] = R_off[owner(t)];
        shared_nodes += active(t) ? 1 : 0;
      }
      if (e1Owner(t) == t) {
        E1_off[t] = ne;
        ne += t > 0 && ClusterTree::levelOf(t) > top && isRow(ClusterTree::parent(t))
                  ? i64(r1[t]) * r1[ClusterTree::parent(t)]
                  : 0;
      } else {
        E1_off[t] = E1_off[e1Owner(t)];
      }
    }
    q_off[nn] = nq;
    R_off[nn] = nr;
    E1_off[nn] = ne;
    Q = hostAlloc("frach2::compress::Q", q_off[nn]);
    R = hostAlloc("frach2::compress::R", R_off[nn]);
    E1 = hostAlloc("frach2::compress::E1", E1_off[nn]);
    // Leaves.
    hostParallelFor(rowBegin(L), rowEnd(L),
        [&](const i64 t) {
          const int n = static_cast<int>(T->size(t)), a = r0[t], b = r1[t];
          if (b == 0 || owner(t) != t) return;
          ColMat U = CMapM(leafBasis(t), n, a);
          Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(U);
          MapM Qt(Q.data() + q_off[t], n, b);
          Qt = qr.householderQ() * ColMat::Identity(n, b);
          MapM Rt(R.data() + R_off[t], b, a);
          Rt = qr.matrixQR().topRows(b).template triangularView<Eigen::Upper>();
        });
    // Upsweep.  A part: its subtrees up to the split, then the R of the nodes it needs from the
    // others (the split level's for the shared levels, the coupling columns' for the weights).
    bool exchanged = false;
    auto exchangeR = [&] {
      exchanged = true;
      exchangeNeeded([&](i64 t) { return i64(r1[t]) * r0[t]; }, [&](i64 t) { return R.data() + R_off[t]; },
                     [&](i64 t) { return R.data() + R_off[t]; }, [](i64) { return true; });
    };
    for (int l = L - 1; l >= top; --l) {
      if (l + 1 == splitLevel() && distributed()) exchangeR();
      prepareTransfers(l + 1);
      hostParallelFor(rowBegin(l), rowEnd(l),
          [&](const i64 p) {
            const i64 c1 = 2 * p + 1, c2 = 2 * p + 2;
            const int m1 = r1[c1], m2 = r1[c2], a = r0[p], b = r1[p];
            if (b == 0 || owner(p) != p) return;
            MapCol M(scratch(0, std::size_t(m1 + m2) * a), m1 + m2, a);
            M.topRows(m1).noalias() = CMapM(R.data() + R_off[c1], m1, r0[c1]) * CMapM(transfer(c1), r0[c1], a);
            M.bottomRows(m2).noalias() = CMapM(R.data() + R_off[c2], m2, r0[c2]) * CMapM(transfer(c2), r0[c2], a);
            Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(M);
            MapCol Qh(scratch(1, std::size_t(m1 + m2) * b), m1 + m2, b);
            Qh.setIdentity();
            Qh.applyOnTheLeft(qr.householderQ());
            MapM(E1.data() + E1_off[c1], m1, b) = Qh.topRows(m1);
            MapM(E1.data() + E1_off[c2], m2, b) = Qh.bottomRows(m2);
            MapM(R.data() + R_off[p], b, a) =
                qr.matrixQR().topRows(b).template triangularView<Eigen::Upper>();
          });
    }
    if (distributed() && !exchanged) exchangeR();
  }

  // ---------------------------------------------------------------- 2 weights (downsweep)
  /// fetch(l, reqs, out): writes the raw blocks (r0_row x r0_col) at out + req.off.
  template <class Device, class FetchFn>
  void weights(FetchFn&& fetch, double& t_kernel, double& t_la) {
    if (top < 0) return;
    using dmem = typename Device::memory_space;
    using DevVals = Kokkos::View<double*, dmem>;
    const bool on_device = gram && device_la;
    DevVals Zg_d, E1_d, prod_d, work_d;  // on_device: the pool, E', the chunk's class products, work
    // Stack heights -> widths w_t.
    for (int l = top; l <= L; ++l) {
      const auto& ptr = B->couplingRowPtr(l);
      const auto& col = B->couplingCol(l);
      const i64 b0 = ClusterTree::levelBegin(l);
      for (i64 i = 0; i < ClusterTree::levelSize(l); ++i) {
        const i64 t = b0 + i;
        i64 m = l > top ? w[ClusterTree::parent(t)] : 0;
        for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) m += (symmetric ? 1 : 2) * i64(r1[col[b]]);
        w[t] = static_cast<int>(std::min<i64>(m, r1[t]));
      }
    }
    if (!gram) Zn.assign(nn, std::vector<double>());
    if (gram) {
      zg_off.assign(nn + 1, 0);
      for (i64 t = 0; t < nn; ++t) {
        const int l = ClusterTree::levelOf(t);
        const bool row = l >= top && t >= rowBegin(l) && t < rowEnd(l);
        zg_off[t + 1] = zg_off[t] + (row ? i64(r1[t]) * (r1[t] + 1) / 2 : 0);
      }
      Zg = hostAlloc("frach2::compress::gram", zg_off[nn]);
      if (on_device) {
        Zg_d = DevVals(Kokkos::view_alloc("frach2::compress::gram_device", Kokkos::WithoutInitializing), zg_off[nn]);
        E1_d = DevVals(Kokkos::view_alloc("frach2::compress::E1_device", Kokkos::WithoutInitializing), E1.extent(0));
        Kokkos::deep_copy(E1_d, E1);
      }
    }

    for (int l = top; l <= L; ++l) {
      const auto& ptr = B->couplingRowPtr(l);
      const auto& col = B->couplingCol(l);
      const i64 b0 = ClusterTree::levelBegin(l), nrow = rowEnd(l) - b0;
      const double count = countsLevel(l) ? 1.0 : 0.0;
      CongruentBlocks classes(*T, distributed() ? nullptr : block_congruence);
      i64 a = rowBegin(l) - b0;
      while (a < nrow) {
        // Chunk of rows [a, e): bounded bytes of the raw blocks evaluated (one per class).
        i64 e = a;
        double bytes = 0;
        classes.clear();
        // (block (t, s) of row e, and for a non-symmetric kernel its mirror (s, t) too)
        auto forRowBlocks = [&](i64 row, auto&& f) {
          for (i64 b = ptr[row]; b < ptr[row + 1]; ++b) {
            f(b0 + row, col[b]);
            if (!symmetric) f(col[b], b0 + row);
          }
        };
        while (e < nrow) {
          double rb = 0;  // the row's blocks in no class of the chunk yet
          // (gram: and its class's two products S~ S~^T, S~^T S~, in the same budget)
          forRowBlocks(e, [&](i64 r, i64 c) {
            if (classes.find(r, c) < 0)
              rb += 8.0 * (double(r0[r]) * r0[c] + (gram ? double(r1[r]) * r1[r] + double(r1[c]) * r1[c] : 0.0));
          });
          if (e > a && bytes + rb > chunk_bytes) break;
          bytes += rb;
          forRowBlocks(e, [&](i64 r, i64 c) {
            if (classes.find(r, c) < 0) classes.add(r, c);
          });
          ++e;
        }
        const i64 ta = b0 + a, te = b0 + e;
        auto inC = [&](i64 x) { return x >= ta && x < te; };
        // Blocks to evaluate (one per class) and contributions per row.
        std::vector<BlockReq> reqs;   // per entry; .off: its class's raw block
        std::vector<BlockReq> evals;  // per class: what fetch() evaluates
        std::vector<i64> cls;         // per entry: its class
        std::vector<char> to_row, to_col;
        std::vector<std::vector<std::pair<i64, bool>>> contrib(e - a);  // (entry, as row)
        i64 off = 0;
        classes.clear();
        auto add = [&](i64 r, i64 c, i64 bidx, bool row_side, bool col_side) {
          const i64 q = static_cast<i64>(reqs.size());
          i64 u = classes.find(r, c);
          if (u < 0) {
            u = classes.add(r, c);
            evals.push_back({r, c, bidx, off});
            off += i64(r0[r]) * r0[c];
          }
          reqs.push_back({r, c, bidx, evals[u].off});
          cls.push_back(u);
          to_row.push_back(row_side);
          to_col.push_back(col_side);
          if (row_side) contrib[r - ta].push_back({q, true});
          if (col_side) contrib[c - ta].push_back({q, false});
        };
        for (i64 t = ta; t < te; ++t) {
          const i64 i = t - b0;
          for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
            const i64 s = col[b];
            if (symmetric) {
              if (inC(s) && s < t) continue;
              add(t, s, b, true, inC(s) && s != t);
            } else {
              add(t, s, b, true, inC(s));
            }
          }
          if (!symmetric)
            for (i64 b = ptr[i]; b < ptr[i + 1]; ++b) {
              const i64 s = col[b];  // structurally symmetric: (s, t) exists
              if (inC(s)) continue;
              const i64 mb = findCouplingBlock(*B, l, s, t);
              if (mb < 0) throw std::logic_error("frach2::compress: block structure is not symmetric");
              add(s, t, mb, false, true);
            }
        }
        blocks_requested += static_cast<i64>(reqs.size());
        blocks_evaluated += static_cast<i64>(evals.size());
        double tk = compressClock();
        growHost(raw, off, "frach2::compress::raw");
        fetch(l, evals, raw.data());
        t_kernel += compressClock() - tk;
        tk = compressClock();
        // S~ = R_r S R_c^T once per class (congruent rows share R: orthogonalize's classes).
        std::vector<i64> toff(evals.size() + 1, 0);
        for (std::size_t u = 0; u < evals.size(); ++u)
          toff[u + 1] = toff[u] + i64(r1[evals[u].row]) * r1[evals[u].col];
        growHost(til, toff.back(), "frach2::compress::tilde");
        // Gram weights: per class the products its entries add, S~ S~^T (as a row: block (t, s))
        // and S~^T S~ (as a column: block (s, t)), once per class.
        std::vector<i64> prow_off, pcol_off;
        if (gram) {
          std::vector<char> as_row(evals.size(), 0), as_col(evals.size(), 0);
          for (std::size_t q = 0; q < reqs.size(); ++q) {
            if (to_row[q]) as_row[cls[q]] = 1;
            if (to_col[q]) as_col[cls[q]] = 1;
          }
          prow_off.assign(evals.size() + 1, 0);
          pcol_off.assign(evals.size() + 1, 0);
          i64 po = 0;
          for (std::size_t u = 0; u < evals.size(); ++u) {
            prow_off[u] = po;
            po += as_row[u] ? i64(r1[evals[u].row]) * r1[evals[u].row] : 0;
            pcol_off[u] = po;
            po += as_col[u] ? i64(r1[evals[u].col]) * r1[evals[u].col] : 0;
          }
          prow_off[evals.size()] = pcol_off[evals.size()] = po;
          growHost(gprod, po, "frach2::compress::gram_products");
        }
        std::vector<double> nrm(evals.size(), 0.0);
        hostParallelFor(0, static_cast<i64>(evals.size()),
            [&](const i64 u) {
              const BlockReq& rq = evals[u];
              const i64 r = rq.row, c = rq.col;
              CMapM S(raw.data() + rq.off, r0[r], r0[c]);
              CMapM Rr(R.data() + R_off[r], r1[r], r0[r]);
              CMapM Rc(R.data() + R_off[c], r1[c], r0[c]);
              MapM St(til.data() + toff[u], r1[r], r1[c]);
              // (the product R_r S in thread scratch: an Eigen temporary per block was a fresh
              // heap block, i.e. page faults and zeroing, on every call)
              MapM RS(scratch(1, std::size_t(r1[r]) * r0[c]), r1[r], r0[c]);
              RS.noalias() = Rr * S;
              St.noalias() = RS * Rc.transpose();
              nrm[u] = St.squaredNorm();
              if (gram) {
                if (pcol_off[u] > prow_off[u])
                  MapM(gprod.data() + prow_off[u], r1[r], r1[r]).noalias() = St * St.transpose();
                if (prow_off[u + 1] > pcol_off[u])
                  MapM(gprod.data() + pcol_off[u], r1[c], r1[c]).noalias() = St.transpose() * St;
              }
            });
        for (std::size_t q = 0; q < reqs.size(); ++q)
          norm2_far += count * nrm[cls[q]] * (symmetric ? double(to_row[q] + to_col[q]) : double(to_row[q]));
        if (on_device) {
          // G_t for the rows of the chunk in Device's execution space: the same sums as the host
          // branch below (w_t and the rows' product lists here, the products by gramRowsOnDevice).
          GramRowBatch gb;
          for (i64 t = ta; t < te; ++t) {
            const int rt = r1[t];
            if (rt == 0 || w[t] == 0) continue;
            const i64 p = ClusterTree::parent(t);
            const int wp = (l > top) ? w[p] : 0;
            i64 height = wp;
            const std::size_t c_begin = gb.c_off.size();
            for (const auto& cq : contrib[t - ta]) {
              const i64 u = cls[cq.first];
              gb.c_off.push_back(cq.second ? prow_off[u] : pcol_off[u]);
              height += r1[cq.second ? reqs[cq.first].col : reqs[cq.first].row];
            }
            w[t] = static_cast<int>(std::min<i64>(height, rt));
            if (w[t] == 0) {
              gb.c_off.resize(c_begin);
              continue;
            }
            gb.g_off.push_back(zg_off[t]);
            gb.gp_off.push_back(wp > 0 ? zg_off[p] : -1);
            gb.e_off.push_back(wp > 0 ? E1_off[t] : 0);
            gb.rt.push_back(rt);
            gb.rp.push_back(wp > 0 ? r1[p] : 0);
            gb.c_ptr.push_back(static_cast<i64>(gb.c_off.size()));
          }
          const i64 po = prow_off[evals.size()];
          if (static_cast<i64>(prod_d.extent(0)) < po) {
            const i64 cap = std::max<i64>(po, static_cast<i64>(1.25 * double(prod_d.extent(0))));
            prod_d = DevVals();
            prod_d = DevVals(Kokkos::view_alloc("frach2::compress::gram_products_device", Kokkos::WithoutInitializing),
                             static_cast<std::size_t>(cap));
          }
          if (po > 0)
            Kokkos::deep_copy(Kokkos::subview(prod_d, std::make_pair(i64(0), po)),
                              Kokkos::subview(gprod, std::make_pair(i64(0), po)));
          gramRowsOnDevice<Device>(Zg_d, E1_d, prod_d, gb, work_d, device_work_bytes);
          t_la += compressClock() - tk;
          a = e;
          continue;
        }
        // Z_t for the rows of the chunk.
        hostParallelFor(ta, te, [&](const i64 t) {
              const int rt = r1[t];
              if (rt == 0 || w[t] == 0) return;
              const i64 p = ClusterTree::parent(t);
              const int wp = (l > top) ? w[p] : 0;
              if (gram) {  // G_t = E'_t G_p E'_t^T + the class products of its blocks
                MapM G(scratch(2, std::size_t(rt) * rt), rt, rt);
                if (wp > 0) {
                  CMapM Et(E1.data() + E1_off[t], rt, r1[p]);
                  double* Gp = scratch(0, std::size_t(r1[p]) * r1[p]);
                  unpackGram(p, Gp);
                  MapM EG(scratch(1, std::size_t(rt) * r1[p]), rt, r1[p]);  // (scratch: see S~)
                  EG.noalias() = Et * CMapM(Gp, r1[p], r1[p]);
                  G.noalias() = EG * Et.transpose();
                } else {
                  G.setZero();
                }
                i64 height = wp;  // the QR path's stack height: rank(W_t) <= min(height, r1_t)
                for (const auto& cq : contrib[t - ta]) {
                  const i64 u = cls[cq.first];
                  G += CMapM(gprod.data() + (cq.second ? prow_off[u] : pcol_off[u]), rt, rt);
                  height += r1[cq.second ? reqs[cq.first].col : reqs[cq.first].row];
                }
                // w_t: the most singular values W_t can have (the truncation keeps no more: the
                // other eigenvalues of G_t are rounding noise, which a tau below ~1e-8 sigma_max
                // would otherwise keep); 0: no far field
                w[t] = static_cast<int>(std::min<i64>(height, rt));
                if (w[t] > 0) packGram(t, G.data());
                return;
              }
              i64 m = wp;
              for (const auto& cq : contrib[t - ta]) {
                const BlockReq& rq = reqs[cq.first];
                m += r1[cq.second ? rq.col : rq.row];
              }
              MapCol M(scratch(0, std::size_t(m) * rt), m, rt);
              i64 row = 0;
              if (wp > 0) {
                M.topRows(wp).noalias() = (CMapM(Zn[p].data(), r1[p], wp).transpose() *
                                           CMapM(E1.data() + E1_off[t], rt, r1[p]).transpose());
                row = wp;
              }
              for (const auto& cq : contrib[t - ta]) {
                const BlockReq& rq = reqs[cq.first];
                CMapM St(til.data() + toff[cls[cq.first]], r1[rq.row], r1[rq.col]);
                if (cq.second) {  // block (t, s): S~^T is r1_s x r1_t
                  M.middleRows(row, r1[rq.col]) = St.transpose();
                  row += r1[rq.col];
                } else {  // block (s, t): S~ is r1_s x r1_t
                  M.middleRows(row, r1[rq.row]) = St;
                  row += r1[rq.row];
                }
              }
              if (m == 0) { w[t] = 0; return; }
              const int wt = static_cast<int>(std::min<i64>(m, rt));
              Eigen::HouseholderQR<Eigen::Ref<ColMat>> qr(M);
              const RowMat Rt = qr.matrixQR().topRows(wt).template triangularView<Eigen::Upper>();
              if (!(z_drop > 0)) {
                w[t] = wt;
                Zn[t].resize(std::size_t(rt) * wt);
                MapM(Zn[t].data(), rt, wt) = Rt.transpose();
                return;
              }
              // Z_t only matters through Z_t Z_t^T = Rt^T Rt: keep the leading rows of a pivoted
              // QR of Rt (Rt P = Q2 R2) whose trailing rows have Frobenius norm <= z_drop, so
              // that Z' Z'^T differs from Z Z^T by <= z_drop^2 in norm (see z_drop).
              Eigen::ColPivHouseholderQR<RowMat> pqr(Rt);
              const RowMat R2 = pqr.matrixR().topRows(wt).template triangularView<Eigen::Upper>();
              int kp = wt;
              double tail = 0;
              const double drop2 = z_drop * z_drop;
              while (kp > 0) {
                const double rn = R2.row(kp - 1).squaredNorm();
                if (tail + rn > drop2) break;
                tail += rn;
                --kp;
              }
              w[t] = kp;
              Zn[t].resize(std::size_t(rt) * kp);
              if (kp > 0)
                MapM(Zn[t].data(), rt, kp) = (R2.topRows(kp) * pqr.colsPermutation().transpose()).transpose();
            });
        t_la += compressClock() - tk;
        a = e;
      }
    }
    if (on_device) {  // the truncation reads G on the host
      const double tk = compressClock();
      Kokkos::deep_copy(Zg, Zg_d);
      t_la += compressClock() - tk;
    }
    if (distributed()) norm2_far = exchange->sumAll(norm2_far);
  }

  // ---------------------------------------------------------------- 3 truncation (upsweep)
  /// One upsweep at threshold tau; returns D (dropped sigma^2).  Fills k, G, P.
  double truncate(double tau) {
    k.assign(nn, 0);
    if (top < 0) return 0.0;
    // A previous try's factors go first: G and P are never held twice.
    std::vector<std::vector<double>>(nn).swap(Gn);
    std::vector<std::vector<double>>(nn).swap(Pn);
    releaseFreedHeap();
    std::vector<double> drop(nn, 0.0);
    const double tau2 = tau * tau;
    // A part: before the shared levels, every node's rank and the split level's G from its owner.
    bool exchanged = false;
    auto exchangeK = [&] {
      exchanged = true;
      gatherOwned(k);
      const int split = splitLevel();
      exchangeNeeded([&](i64 t) { return i64(k[t]) * r1[t]; },
                     [&](i64 t) { return Gn[t].data(); },
                     [&](i64 t) {
                       Gn[t].assign(std::size_t(k[t]) * r1[t], 0.0);
                       return Gn[t].data();
                     },
                     [&](i64 t) { return ClusterTree::levelOf(t) == split; });
    };
    for (int l = L; l >= top; --l) {
      if (distributed() && l + 1 == splitLevel()) exchangeK();
      hostParallelFor(rowBegin(l), rowEnd(l),
          [&](const i64 t) {
            const int rt = r1[t], wt = w[t];
            if (rt == 0) return;
            RowMat Ehat;  // (rows x rt): old orthonormal coords of t -> new child coords
            int m1 = 0, m2 = 0;
            if (l == L) {
              Ehat = RowMat::Identity(rt, rt);
            } else {
              const i64 c1 = 2 * t + 1, c2 = 2 * t + 2;
              m1 = k[c1];
              m2 = k[c2];
              Ehat.resize(m1 + m2, rt);
              if (m1 > 0)
                Ehat.topRows(m1) = CMapM(Gn[c1].data(), m1, r1[c1]) * CMapM(E1.data() + E1_off[c1], r1[c1], rt);
              if (m2 > 0)
                Ehat.bottomRows(m2) = CMapM(Gn[c2].data(), m2, r1[c2]) * CMapM(E1.data() + E1_off[c2], r1[c2], rt);
            }
            const int mrows = static_cast<int>(Ehat.rows());
            int kt = 0;
            Eigen::MatrixXd Ukeep;
            if (wt > 0 && mrows > 0 && gram) {
              // The left singular vectors and sigma^2 of Ehat Z_t: the eigenpairs of Ehat G_t Ehat^T
              // (ascending; negative rounding noise counts as 0).
              double* Gt = scratch(2, std::size_t(rt) * rt);
              unpackGram(t, Gt);
              Eigen::MatrixXd C;
              if (l == L) {  // (Ehat = I)
                C = CMapM(Gt, rt, rt);
              } else {
                MapM EG(scratch(1, std::size_t(mrows) * rt), mrows, rt);  // (scratch: see S~)
                EG.noalias() = Ehat * CMapM(Gt, rt, rt);
                C.noalias() = EG * Ehat.transpose();
              }
              Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(C);
              const auto& ev = es.eigenvalues();
              const int kmax = std::min(wt, mrows);  // (rank(Ehat Z_t) <= w_t)
              double d = 0;
              for (int i = mrows - 1; i >= 0; --i) {
                const double lam = std::max(ev(i), 0.0);
                if (std::sqrt(lam) > tau && kt == mrows - 1 - i && kt < kmax) ++kt;
                else d += lam;
              }
              drop[t] = d;
              Ukeep = es.eigenvectors().rightCols(kt).rowwise().reverse();
            } else if (wt > 0 && mrows > 0) {
              Eigen::MatrixXd W = Ehat * CMapM(Zn[t].data(), rt, wt);
              Eigen::BDCSVD<Eigen::MatrixXd> svd(W, Eigen::ComputeThinU);
              const auto& sv = svd.singularValues();
              double d = 0;
              for (int i = 0; i < sv.size(); ++i) {
                if (sv(i) > tau) kt = i + 1;
                else d += sv(i) * sv(i);
              }
              // sigma sorted decreasingly: kt = number above tau.
              drop[t] = d;
              Ukeep = svd.matrixU().leftCols(kt);
            } else {
              // No weight: nothing of this node is ever used; rank 0, nothing dropped.
              drop[t] = 0.0;
            }
            (void)tau2;
            k[t] = kt;
            Gn[t].assign(std::size_t(kt) * rt, 0.0);
            if (kt > 0) MapM(Gn[t].data(), kt, rt) = Ukeep.transpose() * Ehat;
            if (l < L) {
              Pn[t].assign(std::size_t(m1 + m2) * kt, 0.0);
              if (kt > 0) MapM(Pn[t].data(), m1 + m2, kt) = Ukeep;
            }
          });
    }
    if (distributed() && !exchanged) exchangeK();
    double D = 0;
    for (i64 t = 0; t < nn; ++t) D += countsLevel(ClusterTree::levelOf(t)) ? drop[t] : 0.0;
    return distributed() ? exchange->sumAll(D) : D;
  }

  /// Threshold search (see the rank criterion at the top of the file).
  double kappa = 8.0;
  void chooseRanks(double eps, CompressionStats& st, double tau_fixed = -1.0, double norm2_fixed = -1.0) {
    const double c = symmetric ? 2.0 : 1.0;
    if (tau_fixed > 0) {  // refinement pass: the first pass's threshold and norm
      const double D = truncate(tau_fixed);
      st.threshold = tau_fixed;
      st.dropped = D;
      st.threshold_tries = 1;
      st.norm_fro = std::sqrt(norm2_fixed);
      st.error_bound = norm2_fixed > 0 ? std::sqrt(c * D / norm2_fixed) : 0.0;
      return;
    }
    const double norm2 = norm2_far + norm2_dense;
    const double budget = eps * eps * norm2 / c;
    i64 nb = 0;
    double sum_r1 = 0;
    for (i64 t = 0; t < nn; ++t)
      if (active(t) && r1[t] > 0) { ++nb; sum_r1 += r1[t]; }
    double tau = nb > 0 ? std::sqrt(budget / (kappa * double(nb))) : 0.0;
    double D = truncate(tau);
    int tries = 1;
    while (c * D > eps * eps * norm2 && tries < 9) {
      tau *= 0.9 * std::sqrt(budget / D);
      D = truncate(tau);
      ++tries;
    }
    if (c * D > eps * eps * norm2) {  // strict threshold: D <= sum_t r1_t tau^2 = budget
      tau = std::sqrt(budget / std::max(sum_r1, 1.0));
      D = truncate(tau);
      ++tries;
    }
    st.threshold = tau;
    st.dropped = D;
    st.threshold_tries = tries;
    st.norm_fro = std::sqrt(norm2);
    st.norm_fro_dense = std::sqrt(norm2_dense);
    st.error_bound = norm2 > 0 ? std::sqrt(c * D / norm2) : 0.0;
  }

  /// H_t = G_t R_t (k_t x r0_t): maps a raw block's row space to the new basis.
  std::vector<i64> H_off;
  HostVals H;
  void makeProjectors() {
    H_off.assign(nn + 1, 0);
    for (i64 t = 0; t < nn; ++t) H_off[t + 1] = H_off[t] + (active(t) && present[t] ? i64(k[t]) * r0[t] : 0);
    H = hostAlloc("frach2::compress::H", H_off[nn]);
    hostParallelFor(0, nn, [&](const i64 t) {
      if (!active(t) || k[t] == 0 || !isRow(t)) return;
      MapM(H.data() + H_off[t], k[t], r0[t]) =
          CMapM(Gn[t].data(), k[t], r1[t]) * CMapM(R.data() + R_off[t], r1[t], r0[t]);
    });
    // A part: the projectors of the coupling columns of other parts.
    exchangeNeeded([&](i64 t) { return active(t) ? i64(k[t]) * r0[t] : i64(0); },
                   [&](i64 t) { return H.data() + H_off[t]; }, [&](i64 t) { return H.data() + H_off[t]; },
                   [](i64) { return true; });
  }

  // ---------------------------------------------------------------- 4 output
  /// Fill the low-rank part of `out` (ranks k): leaf bases Q_t G_t^T, transfers from P,
  /// couplings S' = H_t S H_s^T from fetch(); dense is the caller's.
  /// device_fetch (optional; with device_la): (l, reqs) -> a Device View holding the raw blocks
  /// at their .off; the projection then runs in Device's execution space and writes `out` there.
  template <class Device, class FetchFn, class DeviceFetchFn = std::nullptr_t>
  void fillOutput(H2Matrix<Device>& out, FetchFn&& fetch, double& t_kernel, double& t_la,
                  DeviceFetchFn&& device_fetch = nullptr) {
    using dmem = typename Device::memory_space;
    using DevVals = Kokkos::View<double*, dmem>;
    double tk = compressClock();
    // Bases.
    {
      auto Uo = Kokkos::create_mirror_view(out.basis());
      auto uoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), out.basisOffset());
      const i64 lb = rowBegin(L);  // (a part: its leaves)
      hostParallelFor(0, rowEnd(L) - lb,
                           [&](const i64 i) {
                             const i64 t = lb + i;
                             const int kt = k[t], n = static_cast<int>(T->size(t));
                             if (kt == 0) return;
                             MapM(Uo.data() + uoff(i), n, kt) =
                                 CMapM(Q.data() + q_off[t], n, r1[t]) *
                                 CMapM(Gn[t].data(), kt, r1[t]).transpose();
                           });
      Kokkos::deep_copy(out.basis(), Uo);
    }
    // Transfers: E''_c = rows of P_parent.
    for (int l = 1; l <= L; ++l) {
      auto Eo = Kokkos::create_mirror_view(out.transfer(l));
      auto eoff = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), out.transferOffset(l));
      // (a part: its transfer range, TreeShare; the parents are its rows or shared ones)
      const i64 b0 = distributed() ? shares[me].transfer_begin[l] : ClusterTree::levelBegin(l);
      const i64 b1 = distributed() ? shares[me].transfer_end[l] : ClusterTree::levelEnd(l);
      for (i64 c = b0; c < b1; ++c) {
        const i64 p = ClusterTree::parent(c);
        const int kc = k[c], kp = k[p];
        if (kc == 0 || kp == 0) continue;
        const i64 first = (c == 2 * p + 1) ? 0 : k[2 * p + 1];
        const double* src = Pn[p].data() + first * kp;
        std::copy(src, src + i64(kc) * kp, Eo.data() + eoff(c - b0));
      }
      Kokkos::deep_copy(out.transfer(l), Eo);
    }
    makeProjectors();
    // Only H (and the raw blocks) are needed from here on.
    std::vector<std::vector<double>>().swap(Gn);
    std::vector<std::vector<double>>().swap(Pn);
    til = HostVals();
    gprod = HostVals();
    Q = HostVals();
    R = HostVals();
    E1 = HostVals();
    releaseWeights();
    releaseFreedHeap();
    // The projectors on Device (device_la with a device source of the raw blocks).
    constexpr bool has_device_fetch = !std::is_same<std::decay_t<DeviceFetchFn>, std::nullptr_t>::value;
    DevVals H_d, work_d;
    if (has_device_fetch && device_la) {
      H_d = DevVals(Kokkos::view_alloc("frach2::compress::H_device", Kokkos::WithoutInitializing), H.extent(0));
      Kokkos::deep_copy(H_d, H);
    }
    t_la += compressClock() - tk;
    // Couplings, a chunk of blocks at a time (the raw blocks of its classes within chunk_bytes).
    for (int l = top < 0 ? L + 1 : top; l <= L; ++l) {
      if (B->numCoupling(l) == 0) continue;
      const auto Pb = primaryBlocksOf(l);
      const auto& ooff = out.couplingOffsetHost(l);
      const auto& col = B->couplingCol(l);
      const i64 np = static_cast<i64>(Pb.block.size());
      const bool on_device = has_device_fetch && device_la;
      // (host: the level's values in a host mirror, copied up at the end; device: written in place)
      auto So = on_device ? typename H2Matrix<Device>::values_type::HostMirror()
                          : Kokkos::create_mirror_view(out.coupling(l));
      CongruentBlocks classes(*T, distributed() ? nullptr : block_congruence);
      i64 a = 0;
      while (a < np) {
        std::vector<BlockReq> reqs;   // per block; .off: its class's raw block
        std::vector<BlockReq> evals;  // one per class (CongruentBlocks): what fetch() evaluates
        classes.clear();
        i64 off = 0;
        i64 e = a;
        while (e < np) {
          const i64 t = Pb.row[e], s = col[Pb.block[e]];
          i64 u = classes.find(t, s);
          if (u < 0) {
            const i64 sz = i64(r0[t]) * r0[s];
            if (e > a && double(off + sz) * 8.0 > chunk_bytes) break;
            u = classes.add(t, s);
            evals.push_back({t, s, Pb.block[e], off});
            off += sz;
          }
          reqs.push_back({t, s, Pb.block[e], evals[u].off});
          ++e;
        }
        blocks_requested += static_cast<i64>(reqs.size());
        blocks_evaluated += static_cast<i64>(evals.size());
        if constexpr (has_device_fetch) {
          if (on_device) {  // the raw blocks stay on Device; S' written in place there
            ProjectBatch pb;
            for (const BlockReq& rq : reqs) {
              pb.ht_off.push_back(H_off[rq.row]);
              pb.hs_off.push_back(H_off[rq.col]);
              pb.raw_off.push_back(rq.off);
              pb.out_off.push_back(ooff[localEntry(l, rq.bidx)]);
              pb.kt.push_back(k[rq.row]);
              pb.ks.push_back(k[rq.col]);
              pb.r0t.push_back(r0[rq.row]);
              pb.r0s.push_back(r0[rq.col]);
            }
            tk = compressClock();
            DevVals raw_d = device_fetch(l, evals);
            t_kernel += compressClock() - tk;
            tk = compressClock();
            projectBlocksOnDevice<Device>(H_d, raw_d, out.coupling(l), pb, work_d, device_work_bytes);
            t_la += compressClock() - tk;
            a = e;
            continue;
          }
        }
        const bool in_place = static_cast<bool>(stored_block);
        tk = compressClock();
        if (!in_place) {
          growHost(raw, off, "frach2::compress::raw");
          fetch(l, evals, raw.data());
        }
        t_kernel += compressClock() - tk;
        tk = compressClock();
        hostParallelFor(0, e - a, [&](const i64 q) {
          const BlockReq& rq = reqs[q];
          const i64 t = rq.row, s = rq.col;
          const int kt = k[t], ks = k[s];
          if (kt == 0 || ks == 0) return;
          CMapM Ht(H.data() + H_off[t], kt, r0[t]);
          CMapM Hs(H.data() + H_off[s], ks, r0[s]);
          MapM SH(scratch(0, std::size_t(r0[t]) * ks), r0[t], ks);  // S H_s^T (thread scratch: see S~)
          bool transposed = false;
          const double* src = in_place ? stored_block(l, rq, transposed) : raw.data() + rq.off;
          if (transposed)
            SH.noalias() = CMapM(src, r0[s], r0[t]).transpose() * Hs.transpose();
          else
            SH.noalias() = CMapM(src, r0[t], r0[s]) * Hs.transpose();
          // (symmetric: the mirror shares it)
          MapM(So.data() + ooff[localEntry(l, rq.bidx)], kt, ks).noalias() = Ht * SH;
        });
        t_la += compressClock() - tk;
        a = e;
      }
      if (!on_device) Kokkos::deep_copy(out.coupling(l), So);
    }
  }

  std::vector<int> outputRanks() const {
    std::vector<int> r(nn, 0);
    for (i64 t = 0; t < nn; ++t) r[t] = active(t) ? k[t] : 0;
    return r;
  }

  void rankStats(CompressionStats& st) const {
    st.top_level = top;
    st.rank_min.assign(L + 1, 0);
    st.rank_max.assign(L + 1, 0);
    st.rank_mean.assign(L + 1, 0.0);
    st.input_rank_max.assign(L + 1, 0);
    st.ortho_rank_max.assign(L + 1, 0);
    for (int l = 0; l <= L; ++l) {
      int mn = std::numeric_limits<int>::max(), mx = 0;
      double sum = 0;
      for (i64 t = ClusterTree::levelBegin(l); t < ClusterTree::levelEnd(l); ++t) {
        const int kt = active(t) ? k[t] : 0;
        mn = std::min(mn, kt);
        mx = std::max(mx, kt);
        sum += kt;
        st.input_rank_max[l] = std::max(st.input_rank_max[l], r0[t]);
        st.ortho_rank_max[l] = std::max(st.ortho_rank_max[l], r1[t]);
      }
      st.rank_min[l] = mn;
      st.rank_max[l] = mx;
      st.rank_mean[l] = sum / double(ClusterTree::levelSize(l));
    }
  }
};

/// Host Views of an H2Matrix's stored data (no copy when Device is host-accessible).
template <class Device>
struct HostMirrorOf {
  using mv = Kokkos::View<double*, Kokkos::HostSpace>;
  using ov = Kokkos::View<std::int64_t*, Kokkos::HostSpace>;
  typename H2Matrix<Device>::values_type::HostMirror basis;
  typename H2Matrix<Device>::offsets_type::HostMirror basis_off;
  std::vector<typename H2Matrix<Device>::values_type::HostMirror> transfer, coupling;
  std::vector<typename H2Matrix<Device>::offsets_type::HostMirror> transfer_off;
  explicit HostMirrorOf(const H2Matrix<Device>& A) {
    basis = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basis());
    basis_off = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.basisOffset());
    const int nl = A.clusterTree().numLevels();
    transfer.resize(nl);
    coupling.resize(nl);
    transfer_off.resize(nl);
    for (int l = 0; l < nl; ++l) {
      coupling[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.coupling(l));
      if (l >= 1) {
        transfer[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transfer(l));
        transfer_off[l] = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), A.transferOffset(l));
      }
    }
  }
};

/// Kernel-generated raw coupling blocks S_ts = k(grid_t, grid_s) on Device, copied to host.
template <class Device, class Kernel>
struct KernelBlockSource {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using member_type = typename Kokkos::TeamPolicy<exec>::member_type;
  Kernel kernel;
  int d = 0;
  Kokkos::View<double*, mem> grids;               // Chebyshev grids of all nodes
  Kokkos::View<std::int64_t*, mem> goff;          // grid offset (points) per node
  Kokkos::View<int*, mem> rank;                   // r0 per node
  std::vector<int> rank_host;
  Kokkos::View<double*, mem> buf;
  /// The raw blocks of reqs into buf (Device memory) at their .off; returns the entries used.
  i64 evaluate(const std::vector<BlockReq>& reqs) {
    const i64 nq = static_cast<i64>(reqs.size());
    if (nq == 0) return 0;
    std::vector<i64> rows(nq), cols(nq), offs(nq);
    for (i64 q = 0; q < nq; ++q) {
      rows[q] = reqs[q].row;
      cols[q] = reqs[q].col;
      offs[q] = reqs[q].off;
    }
    auto rv = toDevice<mem>(rows, "frach2::compress::req_row");
    auto cv = toDevice<mem>(cols, "frach2::compress::req_col");
    auto ov = toDevice<mem>(offs, "frach2::compress::req_off");
    // Buffer: offsets increase, the last block ends the buffer.
    const i64 last = nq - 1;
    const i64 need = reqs[last].off + i64(rank_host[reqs[last].row]) * rank_host[reqs[last].col];
    if (static_cast<i64>(buf.extent(0)) < need) {
      const i64 cap = std::max<i64>(need, static_cast<i64>(1.25 * double(buf.extent(0))));
      buf = Kokkos::View<double*, mem>();
      buf = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::blocks", Kokkos::WithoutInitializing), cap);
      if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(buf.data(), buf.extent(0) * sizeof(double));
    }
    auto b = buf;
    auto g = grids;
    auto go = goff;
    auto rk = rank;
    auto kr = kernel;
    const int dd = d;
    Kokkos::parallel_for(
        "frach2::compress::gen_couplings", Kokkos::TeamPolicy<exec>(nq, Kokkos::AUTO),
        KOKKOS_LAMBDA(const member_type& team) {
          const i64 q = team.league_rank();
          const i64 t = rv(q), s = cv(q);
          const int rt = rk(t), rs = rk(s);
          const i64 ot = go(t), os = go(s);
          double* B = b.data() + ov(q);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rt), [&](const int a) {
            const double* xa = &g((ot + a) * dd);
            double* row = B + static_cast<i64>(a) * rs;
            for (int j = 0; j < rs; ++j) row[j] = kr(xa, &g((os + j) * dd));
          });
        });
    Kokkos::fence();
    if (isDeviceOnlyMemory<mem>()) checkDeviceErrors("frach2::buildCompressedH2Matrix (the coupling blocks' kernel)");
    return need;
  }
  /// The raw blocks of reqs, copied to the host at out + .off.
  void operator()(int /*l*/, const std::vector<BlockReq>& reqs, double* out) {
    const i64 need = evaluate(reqs);
    if (need == 0) return;
    Kokkos::View<double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> hout(out, need);
    Kokkos::deep_copy(hout, Kokkos::subview(buf, std::make_pair(i64(0), need)));
  }
};

}  // namespace detail

namespace detail {
/// One compression pass of A's low-rank part (dense NOT copied into the result).
/// tau_fixed > 0: use that threshold (refinement), with norm2_fixed for the bound.
/// A part of a distributed matrix (A.share()): `partition` and `exchange` of its parts (every
/// part calls this alike); only symmetric matrices (a non-symmetric part's weights would need
/// the other parts' blocks (s, t) of its columns).
template <class Device>
H2Matrix<Device> compressPass(const H2Matrix<Device>& A, const CompressionParams& params, CompressionStats& st,
                              double tau_fixed = -1.0, double norm2_fixed = -1.0,
                              const TreePartition* partition = nullptr, PartExchange* exchange = nullptr) {
  const ClusterTree& T = A.clusterTree();
  const BlockTree& B = A.blockTree();
  const bool part = !A.share().whole();
  if (part && (!partition || !exchange))
    throw std::invalid_argument("frach2::compress: a part of a distributed matrix needs its partition and exchange");
  if (part && !A.isSymmetric())
    throw std::invalid_argument(
        "frach2::compress: recompressing a part of a distributed non-symmetric matrix is not supported; expected a "
        "symmetric kernel or \"Maximum refinement passes\" = 0");
  HostMirrorOf<Device> H(A);
  traceMemory("pass: host mirror");
  CompressCore core;
  core.configure(params, st);
  core.init(T, B, A.isSymmetric(), A.rankHost());
  if (part) core.setPartition(*partition, A.share().part, exchange);
  if (tau_fixed <= 0) {
    core.norm2_dense = denseNormSquared<typename Device::execution_space, typename Device::memory_space>(
        T, B, A.denseOffsetHost(), A.dense(), core.rowBegin(T.leafLevel()), core.rowEnd(T.leafLevel()));
    if (part) core.norm2_dense = exchange->sumAll(core.norm2_dense);
  }
  double t0 = compressClock();
  const i64 lb = core.rowBegin(T.leafLevel());
  core.orthogonalize([&](i64 t) { return H.basis.data() + H.basis_off(t - lb); }, [&](int) {},
                     [&](i64 c) {
                       const int l = ClusterTree::levelOf(c);
                       return H.transfer[l].data() + H.transfer_off[l](c - A.share().transfer_begin[l]);
                     });
  st.t_ortho += compressClock() - t0;
  traceMemory("pass: orthogonalised");
  auto fetch = [&](int l, const std::vector<BlockReq>& reqs, double* out) {
    const auto& off = A.couplingOffsetHost(l);
    hostParallelFor(0, static_cast<i64>(reqs.size()),
                         [&](const i64 q) {
                           const BlockReq& rq = reqs[q];
                           const int rt = core.r0[rq.row], rs = core.r0[rq.col];
                           const double* src = H.coupling[l].data() + off[core.localEntry(l, rq.bidx)];
                           if (core.readsTransposed(rq.row, rq.col)) {
                             // Stored once as (s, t), rs x rt: hand out its transpose.
                             for (int a = 0; a < rt; ++a)
                               for (int j = 0; j < rs; ++j) out[rq.off + i64(a) * rs + j] = src[i64(j) * rt + a];
                           } else {
                             std::copy(src, src + i64(rt) * rs, out + rq.off);
                           }
                         });
  };
  core.weights<Device>(fetch, st.t_weights_kernel, st.t_weights_la);
  core.gprod = HostVals();  // (the weights' class products: not needed from here on)
  core.raw = HostVals();
  traceMemory("pass: weights");
  core.stored_block = [&](int l, const BlockReq& rq, bool& transposed) -> const double* {
    transposed = core.readsTransposed(rq.row, rq.col);
    return H.coupling[l].data() + A.couplingOffsetHost(l)[core.localEntry(l, rq.bidx)];
  };
  t0 = compressClock();
  core.chooseRanks(params.eps, st, tau_fixed, norm2_fixed);
  st.t_truncate += compressClock() - t0;
  core.releaseWeights();
  releaseFreedHeap();
  traceMemory("pass: truncated");
  H2Matrix<Device> out(A.clusterTreePtr(), A.blockTreePtr(), core.outputRanks(), A.isSymmetric(),
                       A.chebPoints(), /*zero_fill=*/false,  // dense: allocated (A's layout), not touched here
                       A.denseOffsetHost(), A.share());
  core.fillOutput(out, fetch, st.t_project_kernel, st.t_project_la);
  core.rankStats(st);
  traceMemory("pass: projected");
  return out;
}

/// Refinement to a fixed point: the first pass's row weights still hold the parts that
/// the column projection removes, so a second pass at the same tau may drop a few more
/// singular values.  Repeat (cheap: the ranks are the compressed ones) until no rank
/// changes (at most 4 times); the dropped energies add to the bound (triangle inequality),
/// and a pass that would take the bound above eps is not taken.
template <class Device>
H2Matrix<Device> refineToFixedPoint(H2Matrix<Device> C, const CompressionParams& params, CompressionStats& st,
                                    const TreePartition* partition = nullptr, PartExchange* exchange = nullptr) {
  const double norm2 = st.norm_fro * st.norm_fro;
  const double tau = st.threshold;
  st.refinement_passes = 0;
  for (int it = 0; it < params.max_refinement_passes && tau > 0; ++it) {
    CompressionStats s2;
    H2Matrix<Device> C2 = compressPass(C, params, s2, tau, norm2, partition, exchange);
    st.t_ortho += s2.t_ortho;
    st.t_weights_la += s2.t_weights_kernel + s2.t_weights_la;
    st.t_truncate += s2.t_truncate;
    st.t_project_la += s2.t_project_kernel + s2.t_project_la;
    ++st.refinement_passes;
    const bool same = C2.rankHost() == C.rankHost();
    if (!same && st.error_bound + s2.error_bound > params.eps) {
      // The bound must stay <= eps: keep the previous pass (only possible for small kappa).
      st.refinement_stopped_by_bound = true;
      break;
    }
    if (!same) {
      st.dropped_refinement += s2.dropped;
      st.error_bound += s2.error_bound;
      st.rank_min = s2.rank_min;
      st.rank_max = s2.rank_max;
      st.rank_mean = s2.rank_mean;
      C = std::move(C2);
    } else {
      break;  // fixed point: keep C (C2 equals it up to rounding)
    }
  }
  return C;
}
}  // namespace detail

/// Compress an H^2 matrix to relative tolerance eps (see the criterion at the top).
template <class Device>
H2Matrix<Device> compress(const H2Matrix<Device>& A, const CompressionParams& params,
                          CompressionStats* stats = nullptr) {
  using namespace detail;
  checkCompressionTolerance(params.eps);
  checkKappa(params.kappa);
  checkRefinementPasses(params.max_refinement_passes);
  if (A.numRows() == 0) throw std::invalid_argument("frach2::compress: the matrix is empty");
  CompressionStats st;
  st.eps = params.eps;
  st.before = A.memoryStats();
  H2Matrix<Device> out = refineToFixedPoint(compressPass(A, params, st), params, st);
  Kokkos::deep_copy(out.dense(), A.dense());
  Kokkos::fence();
  st.after = out.memoryStats();
  st.peak_rss_bytes = peakResidentBytes();
  requireFiniteValues(out, "compression");
  if (stats) *stats = st;
  return out;
}

template <class Device>
H2Matrix<Device> compress(const H2Matrix<Device>& A, double eps, CompressionStats* stats = nullptr) {
  CompressionParams p;
  p.eps = eps;
  return compress(A, p, stats);
}

namespace detail {
/// The rows an error check samples: all n if nrows >= n, else nrows drawn from g.
inline std::vector<std::int64_t> sampledRows(std::int64_t n, std::int64_t nrows, std::mt19937_64& g) {
  std::vector<std::int64_t> rows;
  if (nrows >= n) {
    for (std::int64_t i = 0; i < n; ++i) rows.push_back(i);
  } else {
    std::uniform_int_distribution<std::int64_t> ui(0, n - 1);
    for (std::int64_t q = 0; q < nrows; ++q) rows.push_back(ui(g));
  }
  return rows;
}
}  // namespace detail

/// Relative error of A against direct kernel sums on `nrows` sampled rows for a random
/// vector (input order).  Returns {error, rows used}.
template <class Device, class Kernel>
std::pair<double, std::int64_t> measureRelativeError(const H2Matrix<Device>& A, const Kernel& kernel,
                                                     const double* coords, std::int64_t n, int dim,
                                                     std::int64_t nrows, unsigned seed = 12345) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using MVd = typename H2Matrix<Device>::multivector_type;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  MVd X("frach2::check_x", n, 1), Y("frach2::check_y", n, 1);
  auto Xh = Kokkos::create_mirror_view(X);
  for (std::int64_t i = 0; i < n; ++i) Xh(i, 0) = u(g);
  Kokkos::deep_copy(X, Xh);
  A.apply(X, Y);
  auto Yh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Y);
  const std::vector<std::int64_t> rows = detail::sampledRows(n, nrows, g);
  Kokkos::View<double*, mem> P("frach2::check_points", n * dim);
  {
    Kokkos::View<const double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> ph(coords, n * dim);
    Kokkos::deep_copy(P, ph);
  }
  double num = 0, den = 0;
  for (std::int64_t i : rows) {
    double s = 0;
    auto kr = kernel;
    auto x = X;
    auto p = P;
    const std::int64_t ii = i;
    const int d = dim;
    Kokkos::parallel_reduce(
        "frach2::check_row", Kokkos::RangePolicy<exec>(0, n),
        KOKKOS_LAMBDA(const std::int64_t j, double& acc) { acc += kr(&p(ii * d), &p(j * d)) * x(j, 0); }, s);
    const double e = Yh(i, 0) - s;
    num += e * e;
    den += s * s;
  }
  return {den > 0 ? std::sqrt(num / den) : std::sqrt(num), static_cast<std::int64_t>(rows.size())};
}

/// measureRelativeError for a part of a distributed matrix (collective over `ex`): the same
/// random vector and rows on every part, the product by the parts' applies with their exchange,
/// each sampled row summed by its owner.
template <class Device, class Kernel>
std::pair<double, std::int64_t> measureRelativeErrorPart(const H2Matrix<Device>& A, const TreePartition& partition,
                                                         PartExchange& ex, const Kernel& kernel, const double* coords,
                                                         std::int64_t n, int dim, std::int64_t nrows,
                                                         unsigned seed = 12345) {
  using MVd = typename H2Matrix<Device>::multivector_type;
  std::mt19937_64 g(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> x(n);
  for (std::int64_t i = 0; i < n; ++i) x[i] = u(g);
  const auto& perm = A.clusterTree().perm();  // cluster position -> input index
  std::vector<std::int64_t> pos(n);
  MVd Xc("frach2::check_xc", n, 1), Z("frach2::check_z", n, 1);
  {
    auto Xh = Kokkos::create_mirror_view(Xc);
    for (std::int64_t c = 0; c < n; ++c) {
      Xh(c, 0) = x[perm[c]];
      pos[perm[c]] = c;
    }
    Kokkos::deep_copy(Xc, Xh);
  }
  A.multiplyClusterOrder(Xc, Z, partHatExchange(A, partition, ex));
  auto Zh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Z);
  const std::vector<std::int64_t> rows = detail::sampledRows(n, nrows, g);
  std::vector<double> sums(2, 0.0);  // the owners' num, den
  const TreeShare& sh = A.share();
  for (std::int64_t i : rows) {
    const std::int64_t c = pos[i];
    if (c < sh.point_begin || c >= sh.point_end) continue;
    double s = 0;
    for (std::int64_t j = 0; j < n; ++j) s += kernel(coords + i * dim, coords + j * dim) * x[j];
    const double e = Zh(c, 0) - s;
    sums[0] += e * e;
    sums[1] += s * s;
  }
  ex.sumAll(sums);
  return {sums[1] > 0 ? std::sqrt(sums[0] / sums[1]) : std::sqrt(sums[0]), static_cast<std::int64_t>(rows.size())};
}

namespace detail {
/// buildCompressedH2Matrix (ex == nullptr or one part) and buildCompressedH2MatrixPart.
template <class Device, class Kernel>
H2Matrix<Device> buildCompressed(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                 const H2Params& hp, const CompressionParams& cp, CompressionStats* stats,
                                 PartExchange* ex, TreePartition* partition_out) {
  using exec = typename Device::execution_space;
  using mem = typename Device::memory_space;
  using team_policy = Kokkos::TeamPolicy<exec>;
  using member_type = typename team_policy::member_type;
  checkCompressionTolerance(cp.eps);
  checkKappa(cp.kappa);
  checkRefinementPasses(cp.max_refinement_passes);
  checkChebPoints(hp.cheb_points);
  if (!(cp.device_work_bytes > 0) || !std::isfinite(cp.device_work_bytes)) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: CompressionParams::device_work_bytes = " << cp.device_work_bytes
       << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  if (!(hp.eta > 0.0) || !std::isfinite(hp.eta)) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: \"Eta\" = " << hp.eta << ", expected a finite number > 0";
    throw std::invalid_argument(os.str());
  }
  if (kernel.dim() != dim) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: kernel dimension " << kernel.dim()
       << " does not match the points' dimension, expected " << dim;
    throw std::invalid_argument(os.str());
  }
  constexpr bool symmetric = kernel_is_symmetric<Kernel>::value;
  CompressionStats st;
  st.eps = cp.eps;
  double t0 = compressClock();
  ClusterTreeParams tp;
  tp.leaf_size = hp.leaf_size;
  BlockTreeParams bp;
  bp.eta = hp.eta;
  bp.admissibility = hp.admissibility;
  bp.min_gap = hp.min_gap;
  auto tree = std::make_shared<const ClusterTree>(coords, n, dim, tp);
  auto blocks = std::make_shared<const BlockTree>(*tree, bp);
  const ClusterTree& T = *tree;
  const BlockTree& B = *blocks;
  // A part of a distributed matrix: the tree split into ex->parts() parts of whole subtrees
  // (every part computes the same split: the same points, the same tree).
  const bool part = ex != nullptr && ex->parts() > 1;
  TreePartition partition;
  if (part) partition = partitionTree(T, ex->parts());
  const TreeShare share = part ? shareOf(T, partition, ex->part()) : wholeTreeShare(T);
  const double part_fraction = part ? double(partition.numPoints(ex->part())) / double(T.numPoints()) : 1.0;
  // CompressionParams::linear_algebra (the whole matrix only: a part stays on the host threads)
  const bool device_la = !part && (cp.linear_algebra == CompressionParams::LinearAlgebra::Device ||
                                   (cp.linear_algebra == CompressionParams::LinearAlgebra::Auto &&
                                    isDeviceOnlyMemory<mem>()));
  st.t_tree = compressClock() - t0;
  traceMemory("trees");
  const int m = hp.cheb_points;
  const double rd = std::pow(double(m), dim);
  if (rd > 4096) {
    std::ostringstream os;
    os << "frach2::buildCompressedH2Matrix: \"Chebyshev points per dimension\" m = " << m << " gives rank " << rd
       << " (> 4096), expected a smaller m";
    throw std::invalid_argument(os.str());
  }
  const int r = static_cast<int>(rd);
  const i64 nn = T.numNodes();
  const int L = T.leafLevel();
  // Interpolation ranks: r, or |t| for a point node (|t| <= r: its own points are its grid;
  // FracH2_H2Build.hpp, POINT NODES).
  const std::vector<int> ranks0 = interpolationRanks(T, m);
  // The dense layout (congruent blocks shared where the kernel allows it); a part's: its rows'.
  const std::vector<i64> whole_dense_layout = denseLayoutFor<Kernel>(T, B, hp.share_congruent_dense);
  PartDenseLayout part_dense;
  if (part) part_dense = partDenseLayout(T, B, share, whole_dense_layout, symmetric);
  const std::vector<i64>& dense_layout = part ? part_dense.offsets : whole_dense_layout;
  // Interpolation bases depend on the geometry alone: congruent subtrees are orthogonalised
  // once (any kernel).  owned: the fraction of nodes that keep their own Q, R and E'.
  std::vector<i64> congruent = congruentNodes(T);
  if (!cp.share_congruent_bases) std::iota(congruent.begin(), congruent.end(), i64(0));
  double owned = 0;
  for (i64 t = 0; t < nn; ++t) owned += congruent[t] == t ? 1.0 : 0.0;
  owned /= std::max<double>(1.0, static_cast<double>(nn));
  // Memory: estimate of the uncompressed matrix ("before") and of this construction's peak.
  {
    auto est = estimateH2Memory(T, B, std::vector<double>(ranks0.begin(), ranks0.end()), symmetric);
    est.dense = 8.0 * static_cast<double>(dense_layout.back());
    st.before.dense_bytes = static_cast<i64>(est.dense);
    st.before.basis_bytes = static_cast<i64>(est.basis);
    st.before.transfer_bytes = static_cast<i64>(est.transfer);
    st.before.coupling_bytes = static_cast<i64>(est.coupling);
    st.before.index_bytes = static_cast<i64>(est.index);
    st.before_estimated = true;
    // Peak: during the truncation dense + Z (cut by z_drop: measured ~0.55 x the transfers on
    // grids, <= 1 x) + G + R, E' (each <= the transfers, times the fraction of nodes that own
    // theirs) + bases + block buffers; at the end dense twice (temporary and output) + the
    // compressed low-rank part (<= the bases).  Case 1, Nx = 1,281, 1e-6: 6.3 GB estimated;
    // peak RSS of the whole run 5.0-5.9 GB (benchmarks/paper/README.md).
    // (Gram weights: G_t's triangle, r1_t (r1_t + 1) / 2 per node, <= 0.5 x the transfers, uncut)
    const double lowrank = ((cp.gramWeights() ? 0.9 : 0.8) + 2.0 * owned) * est.transfer + (1.0 + owned) * est.basis;
    const double peak = std::max(est.dense + lowrank + 3.0 * cp.chunk_bytes, 2.0 * est.dense + est.basis) +
                        est.workspace;
    // (a part: its share of the low-rank part, its own dense layout)
    const double dense_here = 8.0 * static_cast<double>(dense_layout.back());
    const double peak_here =
        part ? std::max(dense_here + part_fraction * lowrank + 3.0 * cp.chunk_bytes, 2.0 * dense_here + part_fraction * est.basis) +
                   part_fraction * est.workspace
             : peak;
    std::ostringstream what;
    what << "frach2::buildCompressedH2Matrix" << (part ? " (this part: dense " : " (dense ") << formatBytes(dense_here)
         << " twice while the output is assembled, bases/transfers/weights " << formatBytes(part_fraction * lowrank)
         << ")";
    std::string failure;
    try {
      requireHostMemory(peak_here, what.str(), "expected fewer points or a smaller \"Chebyshev points per dimension\"",
                        1.0, true);
      if (isDeviceOnlyMemory<typename Device::memory_space>()) {
        // On the GPU: the dense blocks twice at the end (the interpolation's and the output's),
        // the output's low-rank part (<= the interpolation's bases and transfers), the blocks'
        // buffer and the Chebyshev grids; the weights and the truncation stay on the host.
        double device_peak = 2.0 * dense_here + part_fraction * (est.basis + est.transfer + est.workspace) +
                             cp.chunk_bytes;
        // (device_la: during the projection also the projectors H (<= the transfers) and the work;
        // with Gram weights, during the weights the pool (<= 0.5 x the transfers), E' (<= the
        // transfers' owned fraction), the class products (in the chunk) and the work)
        if (device_la) {
          device_peak += est.transfer + cp.device_work_bytes;
          if (cp.gramWeights())
            device_peak = std::max(device_peak, dense_here + (0.5 + owned) * est.transfer + est.workspace +
                                                    2.0 * cp.chunk_bytes + cp.device_work_bytes);
        }
        requireDeviceMemory(device_peak, what.str(),
                            "expected fewer points or a smaller \"Chebyshev points per dimension\"", true);
      }
    } catch (const std::exception& e) {
      if (!part) throw;
      failure = e.what();
    }
    if (part && ex->anyFailed(!failure.empty()))  // every part throws, none waits for the others
      throw std::runtime_error(failure.empty() ? "frach2::buildCompressedH2MatrixPart: another part is out of memory"
                                               : failure);
  }
  traceMemory("layouts and estimate");
  CompressCore core;
  core.configure(cp, st);
  core.device_la = device_la;
  st.device_linear_algebra = device_la;
  core.init(T, B, symmetric, ranks0);
  if (part) {
    core.setPartition(partition, ex->part(), ex);
    congruent = core.localCongruence(congruent);
  }
  const int top = core.top;

  // ---- Chebyshev grids, leaf bases, transfers (generated on Device).
  t0 = compressClock();
  Kokkos::View<double*, mem> nodes("frach2::cheb_nodes", m), weights("frach2::cheb_weights", m);
  {
    auto nh = Kokkos::create_mirror_view(nodes);
    auto wh = Kokkos::create_mirror_view(weights);
    for (int q = 0; q < m; ++q) { nh(q) = cheb::node(q, m); wh(q) = cheb::weight(q, m); }
    Kokkos::deep_copy(nodes, nh);
    Kokkos::deep_copy(weights, wh);
  }
  Kokkos::View<double*, mem> lo("frach2::box_lo", nn * 3), hi("frach2::box_hi", nn * 3);
  {
    auto loh = Kokkos::create_mirror_view(lo);
    auto hih = Kokkos::create_mirror_view(hi);
    for (i64 i = 0; i < nn * 3; ++i) { loh(i) = T.boxLoArray()[i]; hih(i) = T.boxHiArray()[i]; }
    Kokkos::deep_copy(lo, loh);
    Kokkos::deep_copy(hi, hih);
  }
  Kokkos::View<double*, mem> X("frach2::points", T.numPoints() * dim);
  {
    Kokkos::View<const double*, Kokkos::HostSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>> xh(
        T.clusterCoords().data(), T.clusterCoords().size());
    Kokkos::deep_copy(X, xh);
  }
  auto nbeg = toDevice<mem>(T.beginArray(), "frach2::node_begin");
  auto nend = toDevice<mem>(T.endArray(), "frach2::node_end");
  std::vector<i64> goff_h(nn + 1, 0);  // (a part: the grids of the nodes it stores factors of)
  for (i64 t = 0; t < nn; ++t) goff_h[t + 1] = goff_h[t] + (core.present[t] ? ranks0[t] : 0);
  auto goff = toDevice<mem>(goff_h, "frach2::grid_offset");
  Kokkos::View<int*, mem> rank0("frach2::compress::r0", nn);
  {
    auto h = Kokkos::create_mirror_view(rank0);
    for (i64 t = 0; t < nn; ++t) h(t) = ranks0[t];
    Kokkos::deep_copy(rank0, h);
  }
  Kokkos::View<double*, mem> grid(Kokkos::view_alloc("frach2::cheb_grids", Kokkos::WithoutInitializing),
                                  goff_h[nn] * dim);
  const int d = dim;
  Kokkos::parallel_for(
      "frach2::compress::grids", team_policy(nn, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
        const i64 t = team.league_rank();
        const i64 o = goff(t);
        const i64 b = nbeg(t);
        const bool pt = nend(t) - b <= r;  // a point node: its points are its grid
        Kokkos::parallel_for(Kokkos::TeamThreadRange(team, static_cast<int>(goff(t + 1) - o)), [&](const int q) {
          if (pt)
            for (int k = 0; k < d; ++k) grid((o + q) * d + k) = X((b + q) * d + k);
          else
            cheb::tensorNode(q, d, m, nodes.data(), &lo(3 * t), &hi(3 * t), &grid((o + q) * d));
        });
      });
  const i64 lb = ClusterTree::levelBegin(L), nl = T.numLeaves();
  // Leaf bases of the classes' representatives only (the others are never read).
  std::vector<i64> uoff_h(nl + 1, 0);
  for (i64 i = 0; i < nl; ++i)
    uoff_h[i + 1] = uoff_h[i] + (congruent[lb + i] == lb + i && core.isRow(lb + i) ? T.size(lb + i) * ranks0[lb + i] : 0);
  Kokkos::View<double*, mem> U;
  if (top >= 0) {
    auto uoff = toDevice<mem>(uoff_h, "frach2::compress::u_off");
    U = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::U", Kokkos::WithoutInitializing), uoff_h[nl]);
    if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(U.data(), U.extent(0) * sizeof(double));
    auto Ud = U;
    Kokkos::parallel_for(
        "frach2::compress::bases", team_policy(nl, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
          const i64 i = team.league_rank();
          if (uoff(i + 1) == uoff(i)) return;  // shares a congruent leaf's basis (or empty)
          const i64 t = lb + i;
          const i64 b = nbeg(t);
          const int np = static_cast<int>(nend(t) - b);
          const int rt = rank0(t);
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, np), [&](const int p) {
            double* row = &Ud(uoff(i) + static_cast<i64>(p) * rt);
            if (np <= r) {  // a point node: U_t = I
              for (int k = 0; k < rt; ++k) row[k] = k == p ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&X((b + p) * d), d, &lo(3 * t), &hi(3 * t), xi);
            tensorLagrangeAll(xi, d, m, nodes.data(), weights.data(), row);
          });
        });
  }
  auto Uh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), U);
  Kokkos::fence();
  st.t_bases = compressClock() - t0;

  // ---- Dense near field into a temporary with the H2Matrix layout (also gives ||D||_F).
  t0 = compressClock();
  Kokkos::View<double*, mem> Dtmp;
  {
    const std::vector<i64>& off = dense_layout;
    Dtmp = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::dense", Kokkos::WithoutInitializing),
                                      off.back());
    if (std::is_same<mem, Kokkos::HostSpace>::value)
      adviseHugePages(Dtmp.data(), static_cast<std::size_t>(off.back()) * sizeof(double));
    if (part) {  // one block per run of the part's storage, in its orientation
      std::vector<i64> rows, cols, offs;
      for (const auto& run : part_dense.runs) {
        rows.push_back(run.row);
        cols.push_back(run.col);
        offs.push_back(run.at);
      }
      fillDenseBlockList<exec, mem>(kernel, dim, rows, cols, offs, X, nbeg, nend, Dtmp);
      core.norm2_dense = ex->sumAll(denseNormSquared<exec, mem>(T, B, off, Dtmp, share.row_begin[L], share.row_end[L]));
    } else {
      fillDenseBlocks<exec, mem>(kernel, T, B, symmetric, off, X, nbeg, nend, Dtmp);
      core.norm2_dense = denseNormSquared<exec, mem>(T, B, off, Dtmp);
    }
  }
  Kokkos::fence();
  st.t_dense = compressClock() - t0;
  traceMemory("bases and dense");

  // ---- Orthogonalise (transfers generated level by level, then dropped).
  t0 = compressClock();
  double t_gen = 0;
  Kokkos::View<double*, mem> Elev;
  typename Kokkos::View<double*, mem>::HostMirror Elev_h;
  std::vector<i64> elev_slot;  // level's child -> slot in Elev (-1: its parent shares a congruent one's)
  int elev_l = -1;
  auto prep = [&](int l) {
    const double tg = compressClock();
    const i64 b0 = ClusterTree::levelBegin(l), ns = ClusterTree::levelSize(l);
    // Transfers only of the children of representative parents (the only ones read).
    elev_slot.assign(ns, -1);
    std::vector<i64> gen;
    for (i64 i = 0; i < ns; ++i) {
      const i64 p = ClusterTree::parent(b0 + i);
      if (congruent[p] == p && core.isRow(p)) {
        elev_slot[i] = static_cast<i64>(gen.size());
        gen.push_back(b0 + i);
      }
    }
    const i64 ng = static_cast<i64>(gen.size());
    elev_l = l;
    if (ng == 0) return;
    auto genv = toDevice<mem>(gen, "frach2::compress::transfer_nodes");
    if (static_cast<i64>(Elev.extent(0)) < ng * r * r)
    {
      Elev = Kokkos::View<double*, mem>();
      Elev = Kokkos::View<double*, mem>(Kokkos::view_alloc("frach2::compress::E", Kokkos::WithoutInitializing),
                                        ng * r * r);
      if (std::is_same<mem, Kokkos::HostSpace>::value) adviseHugePages(Elev.data(), Elev.extent(0) * sizeof(double));
    }
    auto E = Elev;
    Kokkos::parallel_for(
        "frach2::compress::transfers", team_policy(ng, Kokkos::AUTO), KOKKOS_LAMBDA(const member_type& team) {
          const i64 c = genv(team.league_rank());
          const i64 p = (c - 1) / 2;
          const i64 oc = goff(c);
          const int rc = rank0(c), rp = rank0(p);  // E_c: rc x rp, row-major, in a slot of r x r
          const bool parent_pt = nend(p) - nbeg(p) <= r;
          const i64 shift = nbeg(c) - nbeg(p);  // the child's rows within the parent's
          Kokkos::parallel_for(Kokkos::TeamThreadRange(team, rc), [&](const int q) {
            double* row = &E(i64(team.league_rank()) * r * r + static_cast<i64>(q) * rp);
            if (parent_pt) {  // both point nodes: the selection of the child's rows
              for (int j = 0; j < rp; ++j) row[j] = j == shift + q ? 1.0 : 0.0;
              return;
            }
            double xi[3] = {0.0, 0.0, 0.0};
            cheb::toReference(&grid((oc + q) * d), d, &lo(3 * p), &hi(3 * p), xi);
            tensorLagrangeAll(xi, d, m, nodes.data(), weights.data(), row);
          });
        });
    Elev_h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), Elev);
    elev_l = l;
    t_gen += compressClock() - tg;
  };
  core.orthogonalize([&](i64 t) { return Uh.data() + uoff_h[t - lb]; }, prep,
                     [&](i64 c) { return Elev_h.data() + elev_slot[c - ClusterTree::levelBegin(elev_l)] * i64(r) * r; },
                     &congruent);
  st.congruent_nodes_shared = core.shared_nodes;
  // Congruent coupling blocks (translates of one another for a kernel of x - y) are evaluated,
  // and transformed in the weights, once per class (CongruentBlocks); the whole matrix only.
  if (kernel_is_translation_invariant<Kernel>::value && cp.share_congruent_bases && !part)
    core.block_congruence = &congruent;
  Elev = Kokkos::View<double*, mem>();
  Elev_h = decltype(Elev_h)();
  U = Kokkos::View<double*, mem>();
  Uh = decltype(Uh)();
  st.t_ortho = compressClock() - t0 - t_gen;
  traceMemory("orthogonalised");
  st.t_bases += t_gen;

  // ---- Weights with regenerated couplings.
  KernelBlockSource<Device, Kernel> src{kernel, dim, grid, goff, Kokkos::View<int*, mem>(), core.r0, {}};
  {
    src.rank = rank0;
  }
  {
    // Every tau chooseRanks tries is >= 0.9 tau_strict (it lowers tau only while D > budget,
    // and D <= sum r1 tau^2), and tau_strict = sqrt(eps^2 ||A||_F^2 / (c sum r1)) >= the same
    // with the dense part's norm alone (known now): 1e-3 of that bound makes the weights'
    // truncation invisible next to tau (see CompressCore::z_drop).
    double sum_r1 = 0;
    for (i64 t = 0; t < nn; ++t)
      if (core.active(t)) sum_r1 += core.r1[t];
    const double c = symmetric ? 2.0 : 1.0;
    core.z_drop = sum_r1 > 0 ? 1e-3 * 0.9 * std::sqrt(cp.eps * cp.eps * core.norm2_dense / (c * sum_r1)) : 0.0;
  }
  core.weights<Device>(src, st.t_weights_kernel, st.t_weights_la);
  core.raw = core.til = core.gprod = HostVals();  // the block buffers are regrown by the projection
  traceMemory("weights");
  t0 = compressClock();
  core.chooseRanks(cp.eps, st);
  traceMemory("truncated");
  st.t_truncate = compressClock() - t0;
  core.releaseWeights();
  releaseFreedHeap();

  H2Matrix<Device> out1(tree, blocks, core.outputRanks(), symmetric, m, /*zero_fill=*/false, dense_layout, share);
  traceMemory("output allocated");
  core.fillOutput(out1, src, st.t_project_kernel, st.t_project_la,
                  [&](int, const std::vector<BlockReq>& reqs) {
                    src.evaluate(reqs);
                    return src.buf;
                  });
  st.coupling_blocks_requested = core.blocks_requested;
  st.coupling_blocks_evaluated = core.blocks_evaluated;
  traceMemory("projected");
  src.buf = Kokkos::View<double*, mem>();
  core.releaseWorkspace();  // before the refinement passes build their own
  core.rankStats(st);
  H2Matrix<Device> out =
      refineToFixedPoint(std::move(out1), cp, st, part ? &partition : nullptr, part ? ex : nullptr);
  traceMemory("refined");
  t0 = compressClock();
  Kokkos::deep_copy(out.dense(), Dtmp);
  Dtmp = Kokkos::View<double*, mem>();
  Kokkos::fence();
  st.t_dense += compressClock() - t0;
  traceMemory("dense copied");
  {  // input/orthonormal ranks of the first pass (refinement keeps the rank_* of the result)
    CompressionStats tmp;
    core.rankStats(tmp);
    st.input_rank_max = tmp.input_rank_max;
    st.ortho_rank_max = tmp.ortho_rank_max;
  }
  st.after = out.memoryStats();
  st.peak_rss_bytes = peakResidentBytes();
  if (cp.check_rows > 0) {
    t0 = compressClock();
    const auto me = part ? measureRelativeErrorPart(out, partition, *ex, kernel, coords, n, dim, cp.check_rows)
                         : measureRelativeError(out, kernel, coords, n, dim, cp.check_rows);
    st.measured_error = me.first;
    st.measured_rows = me.second;
    st.t_check = compressClock() - t0;
    if (!(st.measured_error <= 2.0 * cp.eps)) {
      st.tolerance_reached = false;
      std::ostringstream os;
      os << "\"Compression tolerance\" eps = " << cp.eps << " not reached: measured relative error "
         << st.measured_error << " on " << st.measured_rows << " sampled rows (> 2 eps; compression alone "
         << "contributes <= " << st.error_bound << "), so the interpolation with \"Chebyshev points per "
         << "dimension\" m = " << m << " is not accurate enough for this eps: increase m (or eta stricter)";
      st.warning = os.str();
      if (cp.print_warning) std::fprintf(stderr, "frach2 WARNING: %s\n", st.warning.c_str());
    }
  }
  traceMemory("error measured");
  requireFiniteValues(out, "the kernel (compressed build)");
  traceMemory("values checked");
  if (stats) *stats = st;
  if (partition_out) *partition_out = part ? partition : TreePartition{};
  return out;
}
}  // namespace detail

/// Build the compressed H^2 matrix directly, never holding the uncompressed couplings
/// (memory-lean construction, see the top of the file).
template <class Device, class Kernel>
H2Matrix<Device> buildCompressedH2Matrix(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                         const H2Params& hp, const CompressionParams& cp,
                                         CompressionStats* stats = nullptr) {
  return detail::buildCompressed<Device>(coords, n, dim, kernel, hp, cp, stats, nullptr, nullptr);
}

/// Part ex.part() of the same matrix distributed over ex.parts() parts (one per MPI rank; every
/// part calls this alike, with all n points): the tree split into parts of whole subtrees
/// (partitionTree, returned in *partition), and only this part's share built and compressed
/// (TreeShare: the bases of its leaves, the transfers of its subtrees and of the shared levels,
/// the couplings of its block rows, the dense blocks of its leaves).  Every stage of the
/// compression runs on the part's rows; what crosses between parts (PartExchange) is the R
/// factors, ranks, truncation factors G (split level) and projectors H of the clusters its
/// coupling blocks need, the sums of the norm and of the dropped energy: per cluster, never a
/// block.  The result equals sliceH2Matrix(buildCompressedH2Matrix(...), *partition, part) (to
/// rounding: the same ranks, the same products), and its apply needs the same exchange as a
/// slice's (haloNodes(), haloPoints(); partHatExchange).  The tree and the block structure
/// (geometry and indices, O(N) small) are replicated on every part; matrix data is not.
/// One part (ex.parts() == 1): buildCompressedH2Matrix.  Non-symmetric kernels need
/// CompressionParams::max_refinement_passes = 0 (a clear error otherwise).
template <class Device, class Kernel>
H2Matrix<Device> buildCompressedH2MatrixPart(const double* coords, std::int64_t n, int dim, const Kernel& kernel,
                                             const H2Params& hp, const CompressionParams& cp, PartExchange& ex,
                                             CompressionStats* stats = nullptr, TreePartition* partition = nullptr) {
  if (!detail::kernel_is_symmetric<Kernel>::value && cp.max_refinement_passes > 0 && ex.parts() > 1)
    throw std::invalid_argument(
        "frach2::buildCompressedH2MatrixPart: a non-symmetric kernel on more than one part needs \"Maximum "
        "refinement passes\" = 0 (the refinement of a part would need the other parts' blocks), got " +
        std::to_string(cp.max_refinement_passes));
  return detail::buildCompressed<Device>(coords, n, dim, kernel, hp, cp, stats, &ex, partition);
}

}  // namespace frach2

#endif
