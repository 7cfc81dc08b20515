// FracH2_NearFieldPreconditioners.hpp -- the near field of an H^2 operator as a distributed
// Tpetra::CrsMatrix, and the Trilinos preconditioners (Ifpack2, MueLu) built on it.
//
// An H^2 operator A = K diag(V) is dense, so no Trilinos preconditioner can read it.  Its near
// field (the dense blocks D_ts of neighbouring leaf clusters, stored exactly) is sparse: for
// the DD fractional Laplacian it holds the diagonal and every strong coupling (the kernel
// decays as |x - y|^-(d + alpha)), so a sparse preconditioner of the near field is one of A:
//
//   auto M = frach2::nearFieldMatrix(*A, particles.volumes);               // -A's near field
//   auto P = frach2::createIfpack2Preconditioner(M, "RELAXATION", ifpackList);
//   //   or frach2::createMueLuPreconditioner(M, mueluList, &particles);
//   // P: a Tpetra::Operator on A's maps, for Belos' setRightPrec
//
// Each rank holds the rows of its own points (the operator's tree map: A->treeMap()), built from
// its part of K alone: no rank holds another's rows, and an apply of P communicates at most a
// halo (whatever the Ifpack2 / MueLu method does).  Defined and instantiated in
// FracH2_NearFieldPreconditioners.cpp (Ifpack2 and MueLu headers stay in that translation unit).
#pragma once

#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_ParticleSet.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_ParameterList.hpp>
#include <Teuchos_RCP.hpp>
#include <Tpetra_CrsMatrix_fwd.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace frach2 {

using crs_matrix_type = Tpetra::CrsMatrix<Scalar, LocalOrdinal, GlobalOrdinal, Node>;

/// The defaults createFractionalSystem uses for "Preconditioner" = "Ifpack2" / "MueLu"
/// (benchmarks/mpi/README.md "Near-field preconditioners" compares them with the others):
/// Ifpack2's block relaxation (Jacobi) on the H2 operator's leaves with Ifpack2's own parameters
/// (positive definite for any near field: its blocks are principal blocks of -A), and MueLu's
/// smoothed aggregation with a symmetric Gauss-Seidel smoother (and createMueLuPreconditioner's
/// "coarse: max size" rule).
inline constexpr const char* kDefaultIfpack2Type = "BLOCK_RELAXATION";
void defaultMueLuParameters(Teuchos::ParameterList& list);

/// What nearFieldMatrix built (this rank's numbers, and the sums over the ranks).
struct NearFieldStats {
  std::int64_t local_entries = 0;    ///< entries this rank stores
  std::int64_t global_entries = 0;   ///< over every rank
  std::int64_t dropped_entries = 0;  ///< over every rank: |a_ij| < tol sqrt(|a_ii a_jj|)
  double local_bytes = 0;            ///< this rank's values and column indices (12 bytes an entry)
  double seconds = 0;                ///< to build it (the slowest rank)
};

/// How nearFieldMatrix forms the matrix.
struct NearFieldOptions {
  /// the matrix is scale x A's near field; -1: that of -A, what CG preconditions (finite, non-zero)
  double scale = -1.0;
  /// off-diagonal entries with |a_ij| < drop_tolerance sqrt(|a_ii| |a_jj|) are left out, in [0, 1)
  double drop_tolerance = 0.0;
  /// a_ii += diagonal_shift |a_ii| (>= 0).  The DD kernel's near field is NOT positive definite
  /// (its smoothed kernel has positive neighbours; benchmarks/mpi/README.md), so factorizations of
  /// it (RILUK, ILUT) can break CG; a shift makes it definite at a price in iterations.  Block
  /// relaxation and SGS need none.
  double diagonal_shift = 0.0;
};

/// The near field of A = K diag(V) times options.scale: the entries a_ij = scale K_ij V_j of every
/// dense block (t, s) of A's H^2 matrix (the kernel's exact values), as a Tpetra::CrsMatrix whose
/// rows, domain and range are A's map; entries dropped and the diagonal shifted as options say
/// (symmetric when A is).  volumes: V_j of the N points (input order).  Collective over A's ranks.
/// Errors (std::invalid_argument, every rank alike): a volume count other than N, options out of
/// range.
Teuchos::RCP<const crs_matrix_type> nearFieldMatrix(
    const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A, const std::vector<double>& volumes,
    const NearFieldOptions& options = NearFieldOptions(), NearFieldStats* stats = nullptr);

/// The leaf cluster of each of M's local rows, numbered 0, 1, ... on each rank (a leaf whose
/// points lie on several ranks: each rank's piece is one block), where M = nearFieldMatrix(A, ...):
/// Ifpack2 BLOCK_RELAXATION's "partitioner: map" for blocks that are A's leaves.
std::vector<LocalOrdinal> leafOfLocalRow(const DistributedH2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>& A,
                                         const crs_matrix_type& M);

/// An Ifpack2 preconditioner of M: Ifpack2::Factory's `type` ("RELAXATION", "CHEBYSHEV", "RILUK",
/// "ILUT", "SCHWARZ", "BLOCK_RELAXATION", ...), setParameters(params), initialize(), compute().
/// BLOCK_RELAXATION without a "partitioner: type" gets blocks = `blockOfLocalRow` when given
/// ("partitioner: type" = "user"; createFractionalSystem passes leafOfLocalRow), and without a
/// "relaxation: container" the "Dense" one (Ifpack2's default, "TriDi", keeps a block's
/// tridiagonal part only).  Errors: Ifpack2's own (an unknown type,
/// an invalid parameter, a zero pivot), as std::invalid_argument / std::runtime_error naming Ifpack2
/// and the type.  Collective over M's ranks.
Teuchos::RCP<const operator_type> createIfpack2Preconditioner(const Teuchos::RCP<const crs_matrix_type>& M,
                                                              const std::string& type,
                                                              const Teuchos::ParameterList& params,
                                                              const std::vector<LocalOrdinal>* blockOfLocalRow = nullptr);

/// A MueLu (algebraic multigrid) preconditioner of M from MueLu's parameter list (its "simple"
/// format, e.g. "multigrid algorithm" = "sa", "smoother: type", "coarse: max size", ...: MueLu
/// validates it).  particles (optional): their coordinates go to MueLu as "user data/Coordinates"
/// (rows of M's map) for the methods that use them.  Without a "coarse: max size" the coarse level
/// is at most min(1000, N / 8) rows (at least two levels: a one-level hierarchy stalls CG on
/// several ranks).  Collective over M's ranks.
Teuchos::RCP<const operator_type> createMueLuPreconditioner(const Teuchos::RCP<const crs_matrix_type>& M,
                                                            const Teuchos::ParameterList& params,
                                                            const ParticleSet* particles = nullptr);

/// Checks an Ifpack2 type and its parameters (the same calls on a 4-point diagonal matrix of this
/// process alone), or a MueLu parameter list (MueLu's ParameterListInterpreter: no matrix), before
/// anything large is built.  Throws
/// std::invalid_argument with Ifpack2's or MueLu's message (an unknown type, a misspelt name,
/// a value of the wrong type).  Not collective.
void validateIfpack2Parameters(const std::string& type, const Teuchos::ParameterList& params);
void validateMueLuParameters(const Teuchos::ParameterList& params);

}  // namespace frach2
