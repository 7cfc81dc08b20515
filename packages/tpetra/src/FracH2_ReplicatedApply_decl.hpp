// Shared machinery of FracH2's Tpetra operators whose engine needs the whole input
// vector on every rank (the dense reference operator; the H^2 operator until the
// distributed version lands): gather X into a locally replicated multivector, let the
// engine compute the rows this rank owns, combine with alpha/beta as Tpetra defines.
#pragma once

#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_RCP.hpp>
#include <Tpetra_Import_decl.hpp>

#include <functional>
#include <string>

namespace frach2 {

/// A Tpetra::Operator for an N x N matrix whose local rows are computed from the
/// complete input vector.  Subclasses implement applyLocalRows().
template <class SC, class LO, class GO, class NO>
class ReplicatedInputOperator : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;

  /// rowMap: the distribution of the operator's rows (domain = range = rowMap).
  /// Its global indices must be exactly 0 .. N-1 (the point indices).
  explicit ReplicatedInputOperator(const Teuchos::RCP<const map_type>& rowMap);

  Teuchos::RCP<const map_type> getDomainMap() const override { return rowMap_; }
  Teuchos::RCP<const map_type> getRangeMap() const override { return rowMap_; }
  bool hasTransposeApply() const override { return false; }

  /// Y = beta Y + alpha op(A) X.  Only NO_TRANS (the operators are symmetric up to
  /// the volume scaling; TRANS is refused rather than silently wrong).  beta == 0
  /// overwrites Y, NaNs included.  X and Y must have this operator's maps.
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override;

  GO globalSize() const { return rowMap_->getGlobalNumElements(); }
  /// Human-readable name used in error messages ("Dense operator", "H2 operator").
  virtual std::string operatorName() const = 0;

 protected:
  /// xFull: N x nv, column-major, leading dimension ldx (all points, input order).
  /// yLocal: nLocal x nv, column-major, ldy; rows are this rank's rows in rowMap order.
  /// Computes yLocal = A(localRows, :) * xFull (overwrite).
  virtual void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                              std::size_t numVectors) const = 0;

  Teuchos::RCP<const map_type> rowMap_;
  Teuchos::RCP<const map_type> replicatedMap_;
  Teuchos::RCP<const Tpetra::Import<LO, GO, NO>> gather_;
};

/// Checks that two maps are the same distribution; throws std::invalid_argument with
/// a message naming `what` otherwise.
template <class LO, class GO, class NO>
void requireSameMap(const Tpetra::Map<LO, GO, NO>& expected, const Tpetra::Map<LO, GO, NO>& actual,
                    const std::string& what);

/// The checks every FracH2 operator's apply makes (std::invalid_argument naming `who`):
/// mode NO_TRANS, X and Y on `map`, as many columns in X as in Y.
template <class SC, class LO, class GO, class NO>
void requireApplyArguments(const Tpetra::Map<LO, GO, NO>& map, const Tpetra::MultiVector<SC, LO, GO, NO>& X,
                           const Tpetra::MultiVector<SC, LO, GO, NO>& Y, Teuchos::ETransp mode,
                           const std::string& who);
/// Y = beta Y + alpha AX with Tpetra's meaning of beta == 0: Y is overwritten (NaNs in Y go).
template <class SC, class LO, class GO, class NO>
void updateApplyResult(Tpetra::MultiVector<SC, LO, GO, NO>& Y, SC alpha,
                       const Tpetra::MultiVector<SC, LO, GO, NO>& AX, SC beta);

}  // namespace frach2
