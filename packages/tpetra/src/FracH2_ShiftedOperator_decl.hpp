// An operator made from another one by scalars, applied through its own apply: c A + shift I
// (ShiftedOperator): the negated operator -A that the SPD solves take (shift 0, negatedOperator),
// an implicit time step or a regularised system (shiftedOperator).  Header only: its apply is one
// call of A's (and one update when shift != 0), for any SC, LO, GO, NO.
#pragma once

#include <Teuchos_RCP.hpp>
#include <Teuchos_ScalarTraits.hpp>
#include <Tpetra_Map_decl.hpp>
#include <Tpetra_MultiVector_decl.hpp>
#include <Tpetra_Operator.hpp>

#include <stdexcept>

namespace frach2 {

/// c A + shift I: -A (c = -1, shift = 0), the operator of an implicit time step ((I/tau - A)
/// u_new = u_old / tau is shiftedOperator(A, -1, 1/tau)) or of a regularised system.  With a
/// shift A's domain and range maps must be the same (std::invalid_argument otherwise).
template <class SC, class LO, class GO, class NO>
class ShiftedOperator : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;
  ShiftedOperator(const Teuchos::RCP<const Tpetra::Operator<SC, LO, GO, NO>>& A, SC c,
                  SC shift = Teuchos::ScalarTraits<SC>::zero())
      : A_(A), c_(c), shift_(shift) {
    if (A_.is_null()) throw std::invalid_argument("ShiftedOperator: the operator is null");
    if (shift_ != Teuchos::ScalarTraits<SC>::zero() && !A_->getDomainMap()->isSameAs(*A_->getRangeMap()))
      throw std::invalid_argument("ShiftedOperator: the operator's domain and range maps differ (c A + shift I "
                                  "needs one map)");
  }
  Teuchos::RCP<const map_type> getDomainMap() const override { return A_->getDomainMap(); }
  Teuchos::RCP<const map_type> getRangeMap() const override { return A_->getRangeMap(); }
  /// Y = beta Y + alpha (c A X + shift X) (NO_TRANS; TRANS applies A^T).
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override {
    A_->apply(X, Y, mode, alpha * c_, beta);
    if (shift_ != Teuchos::ScalarTraits<SC>::zero()) Y.update(alpha * shift_, X, Teuchos::ScalarTraits<SC>::one());
  }

 private:
  Teuchos::RCP<const Tpetra::Operator<SC, LO, GO, NO>> A_;
  SC c_, shift_;
};

}  // namespace frach2
