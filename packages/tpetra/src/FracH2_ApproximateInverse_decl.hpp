/// \file
/// The hyperpower approximate inverse of an H^2 operator as a Tpetra::Operator, with
/// Ifpack2's preconditioner life cycle:
///
///   ApproximateInverse<...> P(rowMap, K, volumes);   // A = K diag(V), K the whole H2 matrix
///   P.setParameters(list);                 // validated against getValidParameters()
///   P.initialize();                        // checks what can be checked without work
///   P.compute();                           // the hyperpower iterations (FracH2_Hyperpower.hpp)
///   P.apply(X, Y);                         // Y = X_inv X, X_inv ~ (-A + sigma I)^{-1}
///
/// It approximates the inverse of the SPD operator -A (what CG solves with: use
/// negatedOperator(A) as the Krylov operator), regularised by sigma.  Uniform volumes only
/// (then -A = -v K is symmetric); non-uniform volumes are refused at initialize() with a
/// message naming GMRES and the Block Jacobi preconditioner.  The inverse is built from the
/// H^2 matrix of A, recompressed to "Operator tolerance" first when that is coarser than A's
/// own accuracy: the preconditioner only sets the iteration count, the operator inside the
/// Krylov solver sets the answer, so a cheap operator behind the preconditioner costs
/// nothing in accuracy (docs/ARCHITECTURE.md, "Accuracy").
///
/// Distribution: the iterations run on every rank alike from the whole K (the same seeds, the
/// same numbers); compute() then keeps only this rank's part of the inverse and applies it as
/// DistributedH2Operator applies A (the block rows of the rank's subtrees, halo exchanges only:
/// no gather of the whole input).  So after compute() the inverse is distributed; while it is
/// built, every rank holds the whole K and the iterates (a distributed construction, products
/// through the parts' applies, is still to come).
#pragma once

#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_HyperpowerStats.hpp"

#include <Teuchos_ParameterList.hpp>

#include <memory>
#include <string>
#include <vector>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class ApproximateInverse : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;
  using h2_operator_type = H2Operator<SC, LO, GO, NO>;
  using matrix_type = H2Matrix<HostDevice>;
  using distributed_type = DistributedH2Operator<SC, LO, GO, NO>;

  /// rowMap: the domain and range (global indices 0 .. N-1, the points' input order, any
  /// distribution); K: the whole H^2 matrix of the kernel (the same on every rank), or this
  /// rank's part of it (a DistributedH2Operator's part(): then compute() builds the inverse
  /// distributed, each rank its part, and no rank holds the whole K or a whole iterate); kept
  /// until the object goes, so that compute() can run again; volumes: V_j, N entries, input
  /// order.  Errors (std::invalid_argument): a null map or K, sizes that differ, a part that is
  /// not this rank's.
  ApproximateInverse(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const matrix_type> K,
                     std::vector<double> volumes);
  /// The same from a replicated H2Operator (its map, matrix and volumes).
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
  /// Whether compute() builds the inverse distributed (K is this rank's part) rather than
  /// from the whole K on every rank.
  bool builtDistributed() const { return K_ && !K_->share().whole(); }
  /// Built distributed: the level the parts split the cluster tree at, and the largest part's
  /// points over the mean (1 = balanced).  0 and 1 otherwise.
  int splitLevel() const { return K_ ? K_->share().split : 0; }
  double splitImbalance() const {
    if (!K_ || K_->share().whole()) return 1.0;
    return split_imbalance_;
  }
  bool isInitialized() const { return initialized_; }
  bool isComputed() const { return computed_; }

  Teuchos::RCP<const map_type> getDomainMap() const override { return rowMap_; }
  Teuchos::RCP<const map_type> getRangeMap() const override { return rowMap_; }
  bool hasTransposeApply() const override { return false; }
  /// Y = beta Y + alpha X_inv X (NO_TRANS only; X_inv symmetric), after compute().
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override;

  /// One line: computed or not, the iterations, the residual estimate, this rank's bytes.
  std::string description() const override;
  void describe(Teuchos::FancyOStream& out,
                const Teuchos::EVerbosityLevel verbLevel = Teuchos::Describable::verbLevel_default) const override;

  /// After compute(): what the iterations did (per iteration residual estimate, times).
  const HyperpowerStats& stats() const;
  /// After compute(): this rank's part of the inverse (cluster order of K's tree; on one
  /// rank the whole inverse).
  const matrix_type& inverse() const;
  /// After compute(): the distributed operator that applies the inverse (its exchange stats).
  const distributed_type& distributedInverse() const;
  /// After compute(): bytes the inverse's parts store, summed over the ranks (collective).
  std::int64_t storedBytesAllRanks() const;
  /// Seconds of compute().
  double computeSeconds() const { return compute_seconds_; }
  /// Applies the computed inverse on a device (DistributedH2Operator::setExecutionSpace: "Host" or
  /// "Cuda" with FracH2's CUDA operator library, one MPI rank); frach2 follows Operator/H2/Execution
  /// space.  The inverse is computed on the host either way.  Throws std::logic_error before compute().
  void setExecutionSpace(const std::string& space, const std::string& library = "");
  /// The device copy that applies the inverse (null: the host).
  std::shared_ptr<const DeviceMatrix> deviceMatrix() const;

 private:
  void requireComputed(const char* what) const;
  Teuchos::RCP<const map_type> rowMap_;
  std::shared_ptr<const matrix_type> K_;
  std::vector<double> volumes_;
  Teuchos::ParameterList params_;
  bool initialized_ = false, computed_ = false;
  double volume_ = 0;
  double compute_seconds_ = 0;
  double split_imbalance_ = 1.0;  ///< compute(): the parts' TreePartition::imbalance()
  Teuchos::RCP<distributed_type> X_;  ///< the inverse, this rank's part
  std::shared_ptr<HyperpowerStats> stats_;
};

/// -A as a Tpetra operator: the SPD operator a Krylov solver (CG) needs for the fractional
/// Laplacian, whose A is negative definite.
Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>> negatedOperator(
    const Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>>& A);

/// c A + shift I as a Tpetra operator (ShiftedOperator): e.g. I/tau - A, the SPD operator of an
/// implicit step of u' = A u, is shiftedOperator(A, -1, 1/tau); its approximate inverse is
/// ApproximateInverse with "Regularization" = 1/tau.
Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>> shiftedOperator(
    const Teuchos::RCP<const Tpetra::Operator<double, int, long long, Tpetra::Map<>::node_type>>& A, double c,
    double shift);

}  // namespace frach2
