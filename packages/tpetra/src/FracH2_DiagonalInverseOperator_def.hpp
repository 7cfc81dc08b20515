#pragma once

#include "FracH2_DiagonalInverseOperator_decl.hpp"
#include "FracH2_ReplicatedApply_decl.hpp"  // (requireSameMap)

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace frach2 {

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
