/// \file
/// FracH2_KernelOperator.hpp -- the H2 operator of any kernel on any point set, as a
/// distributed Tpetra::Operator, from a parameter list: the one factory behind
/// createFractionalSystem (the DD kernel) and a user's own kernel.
///
///   struct MyKernel {                                    // FracH2_Kernels.hpp: the kernel concept
///     KOKKOS_INLINE_FUNCTION int dim() const { return 2; }
///     KOKKOS_INLINE_FUNCTION double operator()(const double* x, const double* y) const;
///     static constexpr bool is_symmetric = true;
///     static constexpr bool is_translation_invariant = true;  // k(x - y): congruent blocks shared
///   };
///   frach2::KernelOperator op = frach2::createKernelOperator(map, points, MyKernel{...}, l, h2List);
///   // or the exact operators of the same kernel: createDenseKernelOperator(map, points, kernel),
///   // createFFTKernelOperator(map, points, kernel) (uniform grids, translation-invariant kernels)
///   // op.A: A = K diag(V), K the H2 matrix of the kernel; give it to Belos (GMRES, or CG when SPD)
///
/// h2List is H2Operator::getValidParameters() ("Leaf size", "Eta", "Minimum gap" in units of
/// lengthScale, "Chebyshev points per dimension", "Compression tolerance", ...), validated
/// here: a misspelt name is an std::invalid_argument naming it.  A compressed operator is
/// measured against direct kernel sums on 64 rows; where that misses the tolerance by more
/// than kAutomaticMMargin it is rebuilt with m + 2 (at most kAutomaticMTries times, for
/// tolerances >= kAutomaticMMinTolerance, unless automaticM is false), and what is still
/// missed is in op.warnings.  Collective over map's communicator: on several ranks each rank
/// builds (and compresses) only its part.
#pragma once

#include "FracH2_CollectiveStage.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_FFTOperator_decl.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_Timers.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_ParameterList.hpp>
#include <Tpetra_Map_decl.hpp>

#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace frach2 {

/// Automatic m: rebuild with m + 2 while the measured error exceeds this x the Compression
/// tolerance (the margin covers the 64-row estimate's own error: benchmarks/compression.md) ...
constexpr double kAutomaticMMargin = 0.8;
/// ... at most this many times (m = 10 -> 14) ...
constexpr int kAutomaticMTries = 2;
/// ... for tolerances >= this only (below it the 64-row estimate and the kernel's rounding are at
/// the level of the tolerance itself).
constexpr double kAutomaticMMinTolerance = 1e-9;

/// What createKernelOperator built.
struct KernelOperator {
  using h2_operator_type = DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  Teuchos::RCP<h2_operator_type> A;  ///< A = K diag(V), this rank's part of K (one rank: all of it)
  double seconds = 0;                ///< construction (and compression), automatic-m rebuilds included
  double sampledError = 0;           ///< ||A - A_exact|| / ||A_exact|| measured on 64 sampled rows
  int chebyshevPoints = 0;           ///< the m it was built with (after automatic m)
  std::string automaticMNote;        ///< what automatic m did ("" when it did nothing)
  bool compressed = false;           ///< a Compression tolerance was given
  CompressionStats compression;      ///< when compressed (this rank's part)
  std::vector<std::string> warnings; ///< what the caller must know (a missed tolerance)
};

namespace detail {
inline void checkKernelOperatorInput(const Teuchos::RCP<const map_type>& map, const ParticleSet& ps, int kernelDim,
                                     double lengthScale) {
  const char* who = "createKernelOperator";
  if (map.is_null()) throw std::invalid_argument(std::string(who) + ": the map is null");
  if (ps.dim < 1 || ps.dim > 3)
    throw std::invalid_argument(std::string(who) + ": particle dimension " + std::to_string(ps.dim) +
                                " (expected 1, 2 or 3)");
  validateParticleSet(ps, std::string(who) + ": the particle set");
  if (kernelDim != ps.dim)
    throw std::invalid_argument(std::string(who) + ": the kernel is " + std::to_string(kernelDim) +
                                "D, the particles " + std::to_string(ps.dim) + "D");
  if (!(lengthScale >= 0) || !std::isfinite(lengthScale))
    throw std::invalid_argument(std::string(who) + ": lengthScale = " + std::to_string(lengthScale) +
                                " (expected finite and >= 0: the unit of \"Minimum gap\")");
  if (map->getGlobalNumElements() != static_cast<Tpetra::global_size_t>(ps.size()) || map->getMinAllGlobalIndex() != 0)
    throw std::invalid_argument(std::string(who) + ": the map has " + std::to_string(map->getGlobalNumElements()) +
                                " global indices from " + std::to_string(map->getMinAllGlobalIndex()) +
                                "; expected the " + std::to_string(ps.size()) + " particles 0 .. N-1");
}
}  // namespace detail

/// The H2 operator A = K diag(V) of `kernel` on `particles` (V = particles.volumes) on `map`
/// (global indices 0 .. N-1 in the particles' order; makeTreeMap's Map needs no Import).
/// lengthScale: the unit of h2List's "Minimum gap" (the DD kernel: its smoothing length; 0: no
/// minimum gap).  See the file comment.
template <class Kernel>
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const Kernel& kernel, double lengthScale, const Teuchos::ParameterList& h2List,
                                    bool automaticM = true) {
  detail::checkKernelOperatorInput(map, particles, kernel.dim(), lengthScale);
  Teuchos::TimeMonitor monitor(*frach2Timer("H2 build"));
  Teuchos::ParameterList hp(h2List);
  try {
    hp.validateParametersAndSetDefaults(*H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("createKernelOperator: H2: ") + e.what());
  }
  requireH2Placement(hp, *map->getComm());  // (before the build: a refusal costs nothing)
  const auto& comm = *map->getComm();
  prepareStageAgreement(comm);  // (a failure on one rank in a stage stops all)
  H2Params h2 = h2ParamsFromList(hp, lengthScale);
  const double eps = hp.get<double>("Compression tolerance");
  KernelOperator op;
  op.compressed = eps > 0;
  const bool oneRank = comm.getSize() == 1;
  const double* x = particles.coords.data();
  const std::int64_t n = particles.size();
  const int d = particles.dim;
  const auto t0 = std::chrono::steady_clock::now();
  std::shared_ptr<const H2Matrix<HostDevice>> K;
  auto build = [&] {
    K.reset();
    collectiveStage(comm, "compression", [&] {
      CommPartExchange exchange(map->getComm());
      if (op.compressed) {
        CompressionParams cp;
        cp.eps = eps;
        cp.weights = CompressionParams::weightsFromName(hp.get<std::string>("Compression weights"));
        cp.print_warning = false;  // (the caller gets op.warnings)
        // A part of a non-symmetric kernel cannot refine its ranks without the other parts' blocks
        // (buildCompressedH2MatrixPart refuses it): the one-pass truncation, still within eps.
        if (!oneRank && !detail::kernel_is_symmetric<Kernel>::value) cp.max_refinement_passes = 0;
        op.compression = CompressionStats();
        K = std::make_shared<const H2Matrix<HostDevice>>(
            oneRank ? buildCompressedH2Matrix<HostDevice>(x, n, d, kernel, h2, cp, &op.compression)
                    : buildCompressedH2MatrixPart<HostDevice>(x, n, d, kernel, h2, cp, exchange, &op.compression));
        op.sampledError = op.compression.measured_error;
      } else if (oneRank) {
        K = std::make_shared<const H2Matrix<HostDevice>>(buildH2Matrix<HostDevice>(x, n, d, kernel, h2));
        op.sampledError = measureRelativeError(*K, kernel, x, n, d, 64).first;
      } else {
        const int P = comm.getSize();
        K = std::make_shared<const H2Matrix<HostDevice>>(
            buildH2MatrixPart<HostDevice>(x, n, d, kernel, h2, P, comm.getRank()));
        op.sampledError =
            measureRelativeErrorPart(*K, partitionTree(K->clusterTree(), P), exchange, kernel, x, n, d, 64).first;
      }
    });
  };
  build();
  // The promise of a Compression tolerance is a measured error below it: on irregular clouds
  // m = 10 can miss it (ARCHITECTURE.md §9 "Accuracy"), so rebuild with m + 2 while it is missed.
  const bool ruleApplies = op.compressed && eps >= kAutomaticMMinTolerance;
  if (ruleApplies && automaticM) {
    const int m0 = h2.cheb_points;
    for (int tries = 0; tries < kAutomaticMTries && op.sampledError > kAutomaticMMargin * eps; ++tries) {
      std::ostringstream note;
      note << "m = " << h2.cheb_points << " measured " << op.sampledError << " > " << kAutomaticMMargin << " x eps; ";
      op.automaticMNote += note.str();
      h2.cheb_points += 2;
      build();
    }
    if (h2.cheb_points != m0) {
      std::ostringstream note;
      note << "rebuilt with m = " << h2.cheb_points << ": " << op.sampledError << " (Automatic m)";
      op.automaticMNote += note.str();
    }
  }
  op.chebyshevPoints = h2.cheb_points;
  if ((ruleApplies && op.sampledError > eps) || (op.compressed && !op.compression.tolerance_reached)) {
    std::ostringstream w;
    w << "the H2 operator's measured relative error " << op.sampledError << " (64 rows against direct kernel sums) "
      << "exceeds its Compression tolerance " << eps << ": raise H2/Chebyshev points per dimension (now "
      << h2.cheb_points << ") or loosen the tolerance";
    op.warnings.push_back(w.str());
  }
  op.A = Teuchos::rcp(new KernelOperator::h2_operator_type(map, K, particles.volumes));
  K.reset();  // (the operator keeps this rank's part)
  collectiveStage(comm, "device", [&] {
    const auto place = h2PlacementFromList(hp);
    op.A->setExecutionSpace(place.first, place.second);
  });
  op.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return op;
}

/// The exact operator A = K diag(V) of `kernel` on `particles` as a dense matrix: each rank holds
/// its rows of `map` (N doubles per row), evaluated once.  For checks and small problems (the
/// H2 operator, createKernelOperator, is the one for large N).  Collective only in its checks.
template <class Kernel>
Teuchos::RCP<const DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createDenseKernelOperator(
    const Teuchos::RCP<const map_type>& map, const ParticleSet& particles, const Kernel& kernel) {
  detail::checkKernelOperatorInput(map, particles, kernel.dim(), 0.0);
  const std::int64_t n = particles.size();
  const int d = particles.dim;
  return Teuchos::rcp(new DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(map, [&](GlobalOrdinal i, double* row) {
    const double* xi = particles.coords.data() + i * d;
    for (std::int64_t j = 0; j < n; ++j) row[j] = kernel(xi, particles.coords.data() + j * d) * particles.volumes[j];
  }));
}

/// The exact operator A = K diag(V) by FFT (ToeplitzGridOperator: the block-Toeplitz product in
/// O(N log N)) when the particles are all the nodes of one uniform grid (any order) with equal
/// volumes and the kernel declares `is_translation_invariant = true`; otherwise an
/// std::invalid_argument opening with `what`.  Every rank holds the whole spectrum; an apply
/// gathers x on every rank.
template <class Kernel>
Teuchos::RCP<const FFTOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createFFTKernelOperator(
    const Teuchos::RCP<const map_type>& map, const ParticleSet& particles, const Kernel& kernel,
    const std::string& what = "FFT operator") {
  detail::checkKernelOperatorInput(map, particles, kernel.dim(), 0.0);
  auto engine = std::make_shared<const ToeplitzGridOperator>(particles.coords.data(), particles.volumes.data(),
                                                              particles.size(), particles.dim, kernel, what);
  return Teuchos::rcp(new FFTOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(map, engine));
}

}  // namespace frach2
