/// \file
/// FracH2_FractionalSystem.hpp -- one call from particles, the fractional kernel and a
/// Teuchos::ParameterList to the operator a Krylov solver needs and its preconditioner, as
/// Ifpack2::Factory does for preconditioners:
///
///   auto sys = frach2::createFractionalSystem(map, particles, alpha, s, params);
///   // sys.A: the H2 operator A = K diag(V) (the DD fractional Laplacian, ARCHITECTURE.md §4),
///   //        distributed over map's ranks (DistributedH2Operator: each rank holds the block rows
///   //        of its subtrees; compressed on more than one rank: built and compressed there)
///   // sys.negA: -A, symmetric positive definite on uniform volumes: give it to Belos CG
///   // sys.preconditioner: for Belos' setRightPrec / setLeftPrec (null for "None")
///
/// The parameters (getValidFractionalSystemParameters(), validated: a misspelt name or a
/// value out of range is an std::invalid_argument naming it):
///   "H2" sublist:   H2Operator::getValidParameters(), with the steady solve's accuracy as the
///                   default here (Chebyshev points 14, Compression tolerance 1e-10: the steady
///                   solve amplifies the operator's error ~1e5, ARCHITECTURE.md §9 "Accuracy");
///   "Preconditioner": "Automatic" (default: Block Jacobi, the circulant, the skeleton
///                   factorization ("Consider skeleton factorization", true) or the approximate
///                   inverse, whichever is predicted to reach the answers of "Number of solves" (1) CG solves to
///                   "Convergence tolerance" (1e-10) sooner; sys.choice says which and why:
///                   FracH2_PreconditionerChoice.hpp), "Approximate inverse" (the hyperpower H2
///                   inverse of -A + sigma I), "Block Jacobi", "Ifpack2" ("Ifpack2 type", sublist
///                   "Ifpack2"), "MueLu" (sublist "MueLu"): both on -A's near field as a
///                   Tpetra::CrsMatrix (nearFieldMatrix, "Near field drop tolerance"),
///                   "Hierarchical factorization" (-A + sigma I ~ L L^T on the cluster tree,
///                   sublist "Hierarchical factorization": HierarchicalFactorizationOperator),
///                   "Skeleton factorization" (-A + sigma I ~ F F^T by strong recursive
///                   skeletonization on the H2 matrix's own trees, no products: sublist
///                   "Skeleton factorization": SkeletonFactorizationOperator),
///                   "Circulant" (Strang's or T. Chan's circulant of -A by FFT, uniform grids
///                   of equal volumes only: CirculantPreconditioner, "Circulant type",
///                   "Circulant size"), "Diagonal" or "None";
///   "Circulant type": "Strang" (default) or "T. Chan"; "Circulant size": "2,3,5-smooth"
///                   (default: the next 2,3,5-smooth size >= Nx per dimension) or "Grid" (Nx);
///   "Approximate inverse" sublist: ApproximateInverse::getValidParameters();
///   "Block size":   Block Jacobi's points per block (256);
///   "Automatic m":  true (default): an operator compressed to a tolerance >= 1e-9 that measures
///                   above 0.8 x it is rebuilt with m + 2, at most twice (createKernelOperator,
///                   FracH2_KernelOperator.hpp, builds A: the same factory takes any kernel).
/// Declarations only: defined and instantiated for FracH2's Tpetra types in
/// FracH2_TpetraOperators.cpp (Tpetra headers stay in few translation units).
#pragma once

#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_GridFFTOperator_decl.hpp"
#include "FracH2_HierarchicalFactorizationOperator_decl.hpp"
#include "FracH2_SkeletonFactorizationOperator_decl.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_H2Stats.hpp"
#include "FracH2_NearFieldPreconditioners.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_PreconditionerChoice.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_ParameterList.hpp>
#include <Teuchos_RCP.hpp>

#include <functional>
#include <string>
#include <vector>

namespace frach2 {

struct FractionalSystem {
  using h2_operator_type = DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  using inverse_type = ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  Teuchos::RCP<const h2_operator_type> A;            ///< A = K diag(V), this rank's part of K
  Teuchos::RCP<const operator_type> negA;            ///< -A (what CG solves with)
  Teuchos::RCP<const operator_type> preconditioner;  ///< approximates (-A)^{-1}; null for "None"
  Teuchos::RCP<const inverse_type> approximateInverse;  ///< the same, when it is the approximate inverse (stats)
  using factorization_operator_type = HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  /// the same, when it is the hierarchical factorization (its description, seconds, memory)
  Teuchos::RCP<const factorization_operator_type> hierarchicalFactorization;
  using skeleton_operator_type = SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
  /// the same, when it is the skeleton factorization (its description, seconds, memory)
  Teuchos::RCP<const skeleton_operator_type> skeletonFactorization;
  double operatorSeconds = 0;        ///< construction (and compression) of A
  double preconditionerSeconds = 0;  ///< initialize + compute of the preconditioner
  double operatorSampledError = 0;   ///< ||A - A_exact|| / ||A_exact|| measured on 64 sampled rows
  int operatorChebyshevPoints = 0;   ///< the m A was built with ("Automatic m" may have raised it)
  std::string automaticMNote;        ///< what "Automatic m" did ("" when nothing)
  H2MemoryStats operatorMemory;      ///< of this rank's part of A's H2 matrix (one rank: all of it)
  PreconditionerChoice choice;       ///< "Automatic": what it chose and why (empty choice otherwise)
  Teuchos::RCP<const crs_matrix_type> nearField;  ///< "Ifpack2" / "MueLu": -A's near field they precondition
  NearFieldStats nearFieldStats;                  ///< of nearField (entries, bytes, seconds)
  std::int64_t preconditionerBlocks = 0;  ///< "Block Jacobi" (Automatic's too): its blocks over all ranks
  /// createPreconditioner with sys.A null (the solve's operator sys.negA is Dense or FFT): the
  /// seconds it spent building the H2 operator of the kernel the preconditioner needed (0: none)
  double preconditionerSourceSeconds = 0;
  double approximateInverseSeconds = 0;  ///< of the approximate inverse alone (whole K, initialize, compute)
  /// What the caller must know and nothing stopped: the operator's measured error above 2 x its
  /// Compression tolerance, non-uniform volumes (-A not symmetric: GMRES, not CG), the approximate
  /// inverse's diverged / best-earlier / rejected-final iterate or a residual estimate >= 1.  Empty:
  /// none.  (frach2 prints them; a library caller should.)
  std::vector<std::string> warnings;
};

/// The valid parameters of createFractionalSystem, with their defaults and documentation.
Teuchos::RCP<const Teuchos::ParameterList> getValidFractionalSystemParameters();

/// The H2 operator of the DD kernel (alpha in (0, 2), smoothing length s > 0) on the
/// particles, -A and the preconditioner the parameters name.  map: the rows of this rank
/// (global indices 0 .. N-1 over the particles; makeTreeMap's Map is the fast one: Block Jacobi's
/// leaves then lie within one rank).  Non-uniform volumes make -A non-symmetric: "Automatic" and
/// "Approximate inverse" are refused (std::invalid_argument naming the volumes), the others come
/// with a warning (GMRES, not CG).  What the caller should know is in sys.warnings.  Collective
/// over map's communicator.
FractionalSystem createFractionalSystem(const Teuchos::RCP<const map_type>& map, const ParticleSet& particles,
                                        double alpha, double smoothingLength, const Teuchos::ParameterList& params);

/// The preconditioner of -A alone, for an operator of the same kernel built otherwise (every
/// parameter as above; params is validated against getValidFractionalSystemParameters()).
/// sys.A: the H2 operator, or null when the solve's operator is another one (a dense or FFT
/// operator: then set sys.negA to its negative; the preconditioners that need an H2 matrix,
/// "Automatic", "Approximate inverse", "Ifpack2" and "MueLu", build one from the "H2" sublist on
/// the host and keep only what they need: sys.preconditionerSourceSeconds).  sys.negA, when null,
/// is made from sys.A; Automatic times CG with it.  Fills sys.preconditioner,
/// sys.approximateInverse, sys.choice, sys.nearField, sys.preconditionerBlocks, the
/// preconditioner's sys.warnings and sys.preconditionerSeconds.  The approximate inverse is built
/// distributed on several ranks (createApproximateInverse says from which parts), else from the
/// whole K (wholeMatrixForInverse), and applied distributed.
void createPreconditioner(FractionalSystem& sys, const ParticleSet& particles, double alpha, double smoothingLength,
                          const Teuchos::ParameterList& params);

/// The whole H2 matrix of the kernel an approximate inverse of A is built from (the same on
/// every rank): A's own matrix when A is whole (one rank); otherwise built on every rank with
/// the structure h2 and compressed to operatorTolerance (the tolerance the iterations' products
/// use anyway: ApproximateInverse's "Operator tolerance").  Collective over A's ranks.
std::shared_ptr<const H2Matrix<HostDevice>> wholeMatrixForInverse(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, double operatorTolerance);

/// This rank's part of the H2 matrix of the kernel, built distributed (buildCompressedH2MatrixPart,
/// compressed to operatorTolerance) on the split PartitionRule::AtOrAboveTopCoupling gives for A's
/// ranks: where A's own split lies below the top coupling level (3 ranks), the part an approximate
/// inverse can be built distributed from.  Collective over A's ranks.
std::shared_ptr<const H2Matrix<HostDevice>> inversePartOfMatrix(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, double operatorTolerance);

/// Whether the approximate inverse can be built distributed from this part (a part of a
/// symmetric matrix whose tree is split at or above its top coupling level: 2^k <= 2^top ranks,
/// 2, 4 and 8 for the grids of frach2's Case 2; other counts: inversePartOfMatrix).
bool distributedInverseApplies(const H2Matrix<HostDevice>& part);

/// The approximate inverse of -A + sigma I, computed (setParameters(inverseList), initialize,
/// compute): on several ranks distributed from A's parts where distributedInverseApplies (each
/// rank samples and compresses its part; products through the parts' applies), else from the
/// parts of inversePartOfMatrix where the tree splits into as many parts at or above its top
/// coupling level (splitsAtOrAboveTopCoupling: 3 ranks), else from wholeMatrixForInverse; applied
/// distributed (on the inverse's own parts, reached from A's map by Import).  Collective.
Teuchos::RCP<ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createApproximateInverse(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const ParticleSet& particles,
    double alpha, double smoothingLength, const H2Params& h2, const Teuchos::ParameterList& inverseList);

/// The hierarchical factorization -A + sigma I ~ L L^T (HierarchicalFactorizationOperator: the
/// "Hierarchical factorization" list, validated) from wholeMatrixForInverse recompressed to its
/// "Operator tolerance", applied as (L L^T)^{-1} on A's map.  Uniform volumes only (else
/// std::invalid_argument naming them).  Collective.
Teuchos::RCP<const HierarchicalFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>>
createHierarchicalFactorization(const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A,
                                const ParticleSet& particles, double alpha, double smoothingLength, const H2Params& h2,
                                const Teuchos::ParameterList& list);

/// The strong skeletonization factorization -A + sigma I ~ F F^T (SkeletonFactorizationOperator: the
/// "Skeleton factorization" list, validated) from A's matrix (several ranks: wholeMatrixForInverse),
/// recompressed to its "Operator tolerance" where that is > 0, applied as (F F^T)^{-1} on A's map.  Uniform volumes only (else
/// std::invalid_argument naming them).  Collective.
Teuchos::RCP<const SkeletonFactorizationOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>>
createSkeletonFactorization(const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A,
                            const ParticleSet& particles, double alpha, double smoothingLength, const H2Params& h2,
                            const Teuchos::ParameterList& list);

/// The warnings an approximate inverse's statistics call for (FractionalSystem::warnings' wording).
std::vector<std::string> inverseWarnings(const HyperpowerStats& stats);

/// Point Jacobi for -A: the inverse of -diag(A) = -K(x_i, x_i) V_i on map's rows.
Teuchos::RCP<const operator_type> createDiagonalPreconditioner(const Teuchos::RCP<const map_type>& map,
                                                               const ParticleSet& particles, double alpha,
                                                               double smoothingLength);

/// The circulant preconditioner of -A (Strang's or T. Chan's, CirculantPreconditioner) on map's
/// rows: the particles must be all the nodes of one uniform grid (any order) with equal volumes,
/// else std::invalid_argument ("Preconditioner = Circulant needs a uniform grid of equal
/// volumes"); a non-positive circulant eigenvalue is refused by name.  Built alike on every rank
/// (no communication in the build; the apply gathers x).
Teuchos::RCP<const CirculantOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>> createCirculantPreconditioner(
    const Teuchos::RCP<const map_type>& map, const ParticleSet& particles, double alpha, double smoothingLength,
    CirculantType type = CirculantType::Strang, CirculantSize size = CirculantSize::Smooth);

/// Block Jacobi for -A: exact (LU) inverses of the diagonal blocks of -A on the leaves of a
/// k-d tree of the particles with at most blockSize points each (spatially compact
/// clusters), each leaf cut to the rows of each rank (so an apply needs no communication; a
/// map of whole subtrees, makeTreeMap, cuts none).  Checks the LU memory before it factors
/// (std::invalid_argument naming "Block size").  numBlocks, if given, receives the number of
/// blocks over all ranks (collective then).
Teuchos::RCP<const operator_type> createBlockJacobiPreconditioner(const Teuchos::RCP<const map_type>& map,
                                                                  const ParticleSet& particles, double alpha,
                                                                  double smoothingLength, int blockSize,
                                                                  std::int64_t* numBlocks = nullptr);

}  // namespace frach2
