// D^{-1} as a Tpetra operator for a given diagonal D: the "Diagonal" (point Jacobi) preconditioner
// (createDiagonalPreconditioner, FracH2_FractionalSystem.hpp, builds it from the kernel's diagonal).
#pragma once

#include <Teuchos_RCP.hpp>
#include <Tpetra_MultiVector.hpp>
#include <Tpetra_Operator.hpp>

#include <vector>

namespace frach2 {

/// Jacobi preconditioner: Y = beta Y + alpha D^{-1} X for a given diagonal D
/// (the "Diagonal" preconditioner of frach2).  Zero or non-finite diagonal entries
/// are an error at construction.
template <class SC, class LO, class GO, class NO>
class DiagonalInverseOperator : public Tpetra::Operator<SC, LO, GO, NO> {
 public:
  using map_type = Tpetra::Map<LO, GO, NO>;
  using mv_type = Tpetra::MultiVector<SC, LO, GO, NO>;
  DiagonalInverseOperator(const Teuchos::RCP<const map_type>& map, const std::vector<SC>& localDiagonal);
  Teuchos::RCP<const map_type> getDomainMap() const override { return map_; }
  Teuchos::RCP<const map_type> getRangeMap() const override { return map_; }
  void apply(const mv_type& X, mv_type& Y, Teuchos::ETransp mode = Teuchos::NO_TRANS,
             SC alpha = Teuchos::ScalarTraits<SC>::one(),
             SC beta = Teuchos::ScalarTraits<SC>::zero()) const override;

 private:
  Teuchos::RCP<const map_type> map_;
  Teuchos::RCP<mv_type> inverseDiagonal_;
};

}  // namespace frach2
