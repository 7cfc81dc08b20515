#pragma once

#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_Memory.hpp"
#include "FracH2_ReplicatedApply_def.hpp"

#include <Teuchos_BLAS.hpp>

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
DenseOperator<SC, LO, GO, NO>::DenseOperator(const Teuchos::RCP<const map_type>& rowMap,
                                             const RowFiller& fillRow)
    : base_type(rowMap) {
  const std::size_t n = static_cast<std::size_t>(this->globalSize());
  const std::size_t nLocal = rowMap->getNodeNumElements();
  const double need = double(n) * double(nLocal) * sizeof(SC);
  requireHostMemory(need, "Dense operator: N = " + std::to_string(n) + " (the rows of this rank)",
                    "use Operator/Type = \"H2\" for problems this large", 0.8);
  rowsT_.resize(n * nLocal);
  for (std::size_t i = 0; i < nLocal; ++i)
    fillRow(rowMap->getGlobalElement(static_cast<LO>(i)), rowsT_.data() + i * n);
}

template <class SC, class LO, class GO, class NO>
void DenseOperator<SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                   std::size_t ldy, std::size_t nv) const {
  const int n = static_cast<int>(this->globalSize());
  const int nLocal = static_cast<int>(this->rowMap_->getNodeNumElements());
  if (nLocal == 0) return;
  Teuchos::BLAS<int, SC> blas;
  // yLocal (nLocal x nv) = (rowsT_)^T (nLocal x N) * xFull (N x nv)
  if (nv == 1)
    blas.GEMV(Teuchos::TRANS, n, nLocal, SC(1), rowsT_.data(), n, xFull, 1, SC(0), yLocal, 1);
  else
    blas.GEMM(Teuchos::TRANS, Teuchos::NO_TRANS, nLocal, static_cast<int>(nv), n, SC(1),
              rowsT_.data(), n, xFull, static_cast<int>(ldx), SC(0), yLocal, static_cast<int>(ldy));
}

template <class SC, class LO, class GO, class NO>
DiagonalInverseOperator<SC, LO, GO, NO>::DiagonalInverseOperator(
    const Teuchos::RCP<const map_type>& map, const std::vector<SC>& d)
    : map_(map) {
  if (d.size() != map->getNodeNumElements())
    throw std::invalid_argument("Diagonal preconditioner: diagonal length does not match the map");
  inverseDiagonal_ = Teuchos::rcp(new mv_type(map, 1));
  auto v = inverseDiagonal_->getLocalViewHost(Tpetra::Access::OverwriteAll);
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (!(std::isfinite(d[i]) && d[i] != SC(0))) {
      std::ostringstream msg;
      msg << "Diagonal preconditioner: diagonal entry of row "
          << map->getGlobalElement(static_cast<LO>(i)) << " is " << d[i]
          << " (expected finite and non-zero)";
      throw std::invalid_argument(msg.str());
    }
    v(i, 0) = SC(1) / d[i];
  }
}

template <class SC, class LO, class GO, class NO>
void DiagonalInverseOperator<SC, LO, GO, NO>::apply(const mv_type& X, mv_type& Y,
                                                    Teuchos::ETransp, SC alpha, SC beta) const {
  requireSameMap(*map_, *X.getMap(), "Diagonal preconditioner::apply: input X");
  requireSameMap(*map_, *Y.getMap(), "Diagonal preconditioner::apply: output Y");
  // elementWiseMultiply: Y = beta Y + alpha D^{-1} .* X  (beta == 0 overwrites).
  Y.elementWiseMultiply(alpha, *inverseDiagonal_->getVector(0), X, beta);
}

}  // namespace frach2
