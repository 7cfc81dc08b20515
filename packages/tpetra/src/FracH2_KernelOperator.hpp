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
#include "FracH2_GridFFTOperator_decl.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Matrix.hpp"  // (op.A->part(): the matrix a rank holds)
#include "FracH2_CompressionParams.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_KernelTraits.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"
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
/// minimum gap).  See the file comment.  Compiled into libfrach2_tpetra for the DD kernel and, for
/// any other kernel type, behind AnyKernel (FracH2_KernelTraits.hpp: one virtual call per kernel
/// evaluation), so that an application compiles none of the engine's build and compression.
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const DDKernel<>& kernel, double lengthScale, const Teuchos::ParameterList& h2List,
                                    bool automaticM = true);
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const AnyKernel<true>& kernel, double lengthScale,
                                    const Teuchos::ParameterList& h2List, bool automaticM = true);
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const AnyKernel<false>& kernel, double lengthScale,
                                    const Teuchos::ParameterList& h2List, bool automaticM = true);
/// An application's kernel (the concept in the file comment).
template <class Kernel>
KernelOperator createKernelOperator(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                    const Kernel& kernel, double lengthScale, const Teuchos::ParameterList& h2List,
                                    bool automaticM = true) {
  return createKernelOperator(map, particles, AnyKernelFor<Kernel>(kernel), lengthScale, h2List, automaticM);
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
