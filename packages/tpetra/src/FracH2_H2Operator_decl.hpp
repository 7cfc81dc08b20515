// The H^2 operator as a Tpetra::Operator: A = K diag(V), K the H^2 matrix of a kernel
// on the points, V the particle volumes.  Tpetra order (the row map's global indices)
// is the points' input order; the permutation to cluster order happens inside the
// engine.  Every rank holds the whole H^2 matrix and applies it to the gathered input:
// kept only as the reference for DistributedH2Operator (a part of the matrix per rank, halo
// exchanges only: what frach2, createFractionalSystem and ApproximateInverse use) in tests and
// the MPI benchmark; results are identical on any number of ranks.
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"

#include <Kokkos_Core.hpp>
#include <Teuchos_Comm.hpp>
#include <Teuchos_ParameterList.hpp>

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace frach2 {

template <class Device>
class H2Matrix;
struct H2Params;

/// The H2Params of a validated "H2" parameter list (H2Operator::getValidParameters; frach2's
/// Operator/H2): the one place where the list's names become the engine's fields
/// ("Minimum gap" is in smoothing lengths: min_gap = value * smoothingLength).
H2Params h2ParamsFromList(const Teuchos::ParameterList& h2List, double smoothingLength);
/// Where a validated "H2" list places the built operator: its "Execution space" ("Host" or
/// "Cuda") and "Device library" ("" = the default search), defaults where absent, for
/// DistributedH2Operator::setExecutionSpace.
std::pair<std::string, std::string> h2PlacementFromList(const Teuchos::ParameterList& h2List);
/// Refuses a placement that cannot work before anything is built: Cuda on more than one rank, or
/// without FracH2's CUDA operator library (requireDeviceLibrary); std::invalid_argument naming it.
void requireH2Placement(const Teuchos::ParameterList& h2List, const Teuchos::Comm<int>& comm);

/// The device the host H^2 engine runs on inside the Tpetra adapter.
using HostDevice = Kokkos::Device<Kokkos::DefaultHostExecutionSpace, Kokkos::HostSpace>;

template <class SC, class LO, class GO, class NO>
class H2Operator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  using matrix_type = H2Matrix<HostDevice>;

  /// K: the H^2 matrix of the kernel on the N points (input order = the map's global
  /// indices); volumes: V_j, N entries.
  H2Operator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const matrix_type> K,
             std::vector<double> volumes);

  /// "Leaf size" (int, 64), "Eta" (double, 0.8, eta |c_t - c_s| > (D_t + D_s)/2), "Minimum
  /// gap" (double, 4: in smoothing lengths s; H2Params::min_gap = value * s),
  /// "Chebyshev points per dimension" (int, 10), "Share congruent dense blocks" (bool, true:
  /// near-field blocks that are translates of each other stored once): the H2Params of
  /// buildH2Matrix (h2ParamsFromList), and
  /// "Compression tolerance" (double, 0 = none): CompressionParams::eps, "Compression weights"
  /// (string, "Auto"; "QR", "Gram": CompressionParams::weights), with the meanings
  /// and defaults frach2's Operator/H2 sublist uses (createFractionalSystem builds from it).
  static Teuchos::RCP<const Teuchos::ParameterList> getValidParameters();

  std::string operatorName() const override { return "H2 operator"; }
  const matrix_type& matrix() const { return *K_; }
  std::shared_ptr<const matrix_type> matrixPtr() const { return K_; }
  /// V_j, input order.
  const std::vector<double>& volumes() const { return volumes_; }

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const matrix_type> K_;
  std::vector<double> volumes_;
};

}  // namespace frach2
