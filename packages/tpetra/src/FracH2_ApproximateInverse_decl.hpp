// The hyperpower approximate inverse of an H^2 operator as a Tpetra::Operator, with
// Ifpack2's preconditioner life cycle:
//
//   ApproximateInverse<...> P(A);          // A: an H2Operator, A = K diag(V)
//   P.setParameters(list);                 // validated against getValidParameters()
//   P.initialize();                        // checks what can be checked without work
//   P.compute();                           // the hyperpower iterations (FracH2_Hyperpower.hpp)
//   P.apply(X, Y);                         // Y = X_inv X, X_inv ~ (-A + sigma I)^{-1}
//
// It approximates the inverse of the SPD operator -A (what CG solves with: use
// negatedOperator(A) as the Krylov operator), regularised by sigma.  Uniform volumes only
// (then -A = -v K is symmetric); non-uniform volumes are refused at initialize() with a
// message naming GMRES and the Block Jacobi preconditioner.  The inverse is built from the
// H^2 matrix of A, recompressed to "Operator tolerance" first when that is coarser than A's
// own accuracy: the preconditioner only sets the iteration count, the operator inside the
// Krylov solver sets the answer, so a cheap operator behind the preconditioner costs
// nothing in accuracy (docs/ARCHITECTURE.md, "Accuracy").  Every rank holds the whole
// inverse and builds it from the whole matrix (an H2Operator, replicated); the distributed
// operator (DistributedH2Operator) can be the Krylov operator beside it.  A distributed
// inverse (its products through the parts' applies) is still to come.
#pragma once

#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_HyperpowerStats.hpp"
#include "FracH2_ReplicatedApply_decl.hpp"

#include <Teuchos_ParameterList.hpp>

#include <memory>
#include <string>
#include <vector>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class ApproximateInverse : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  using h2_operator_type = H2Operator<SC, LO, GO, NO>;
  using matrix_type = H2Matrix<HostDevice>;

  explicit ApproximateInverse(const Teuchos::RCP<const h2_operator_type>& A);
  ~ApproximateInverse() override;

  /// The parameters and their defaults (sublist "Approximate inverse" of frach2):
  ///   "Order" (int, 4), "Regularization" (double, 1e-4), "Iterations" (int, 10),
  ///   "Residual tolerance" (double, 0: run all iterations), "Iterate tolerance" (double,
  ///   1e-5), "Loosest iterate tolerance" (double, 1e-3), "Final tolerance" (double, 1e-5), "Operator tolerance" (double, 1e-6),
  ///   "Sample block size" (int, 64), "Random seed" (int, 1), "On divergence" ("Best
  ///   iterate" | "Error"), "Verbose" (bool, false); the documentation of each in the list.
  static Teuchos::RCP<const Teuchos::ParameterList> getValidParameters();
  /// Validates (unknown names, types, ranges are errors naming the parameter) and stores.
  void setParameters(const Teuchos::ParameterList& params);
  void initialize();
  void compute();
  bool isInitialized() const { return initialized_; }
  bool isComputed() const { return computed_; }

  std::string operatorName() const override { return "Approximate inverse preconditioner"; }
  /// After compute(): what the iterations did (per iteration residual estimate, times).
  const HyperpowerStats& stats() const;
  /// After compute(): the inverse (cluster order of A's tree).
  const matrix_type& inverse() const;
  /// Seconds of compute().
  double computeSeconds() const { return compute_seconds_; }

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  Teuchos::RCP<const h2_operator_type> A_;
  Teuchos::ParameterList params_;
  bool initialized_ = false, computed_ = false;
  double volume_ = 0;
  double compute_seconds_ = 0;
  std::shared_ptr<const matrix_type> X_;
  std::shared_ptr<HyperpowerStats> stats_;
};

/// -A as a Tpetra operator: the SPD operator a Krylov solver (CG) needs for the fractional
/// Laplacian, whose A is negative definite.
Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>> negatedOperator(
    const Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>>& A);

}  // namespace frach2
