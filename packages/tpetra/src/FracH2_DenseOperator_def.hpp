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

}  // namespace frach2
