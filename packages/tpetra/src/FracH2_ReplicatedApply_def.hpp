#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_MultiVector.hpp>

#include <numeric>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace frach2 {

template <class LO, class GO, class NO>
void requireSameMap(const Tpetra::Map<LO, GO, NO>& expected, const Tpetra::Map<LO, GO, NO>& actual,
                    const std::string& what) {
  if (!expected.isSameAs(actual)) {
    std::ostringstream msg;
    msg << what << ": map mismatch: expected a map with " << expected.getGlobalNumElements()
        << " global entries distributed like the operator's (this rank: "
        << expected.getNodeNumElements() << " entries), got " << actual.getGlobalNumElements()
        << " global entries (this rank: " << actual.getNodeNumElements() << ")"
        << (expected.getGlobalNumElements() == actual.getGlobalNumElements() &&
                    expected.getNodeNumElements() == actual.getNodeNumElements()
                ? ": the same sizes, but other global indices or another order on some rank (a Map must "
                  "list the same global indices on each rank in the same order)"
                : "");
    throw std::invalid_argument(msg.str());
  }
}

template <class SC, class LO, class GO, class NO>
void requireApplyArguments(const Tpetra::Map<LO, GO, NO>& map, const Tpetra::MultiVector<SC, LO, GO, NO>& X,
                           const Tpetra::MultiVector<SC, LO, GO, NO>& Y, Teuchos::ETransp mode,
                           const std::string& who) {
  if (mode != Teuchos::NO_TRANS) throw std::invalid_argument(who + ": only mode = NO_TRANS is supported");
  requireSameMap(map, *X.getMap(), who + ": input X");
  requireSameMap(map, *Y.getMap(), who + ": output Y");
  if (X.getNumVectors() != Y.getNumVectors()) {
    std::ostringstream msg;
    msg << who << ": X has " << X.getNumVectors() << " columns but Y has " << Y.getNumVectors();
    throw std::invalid_argument(msg.str());
  }
}

template <class SC, class LO, class GO, class NO>
void updateApplyResult(Tpetra::MultiVector<SC, LO, GO, NO>& Y, SC alpha,
                       const Tpetra::MultiVector<SC, LO, GO, NO>& AX, SC beta) {
  if (beta == Teuchos::ScalarTraits<SC>::zero())
    Y.update(alpha, AX, Teuchos::ScalarTraits<SC>::zero());
  else
    Y.update(alpha, AX, beta);
}

template <class SC, class LO, class GO, class NO>
ReplicatedInputOperator<SC, LO, GO, NO>::ReplicatedInputOperator(
    const Teuchos::RCP<const map_type>& rowMap)
    : rowMap_(rowMap) {
  if (rowMap_.is_null()) throw std::invalid_argument("operator row map is null");
  const GO n = static_cast<GO>(rowMap_->getGlobalNumElements());
  if (n <= 0) throw std::invalid_argument("operator row map is empty (no points)");
  if (rowMap_->getMinAllGlobalIndex() != 0 || rowMap_->getMaxAllGlobalIndex() != n - 1)
    throw std::invalid_argument(
        "operator row map: global indices must be the point indices 0 .. N-1");
  // Every rank holds all N entries: the target of the gather.
  std::vector<GO> all(static_cast<std::size_t>(n));
  std::iota(all.begin(), all.end(), GO(0));
  replicatedMap_ = Teuchos::rcp(new map_type(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                             Teuchos::ArrayView<const GO>(all.data(), all.size()),
                                             0, rowMap_->getComm()));
  gather_ = Teuchos::rcp(new Tpetra::Import<LO, GO, NO>(rowMap_, replicatedMap_));
}

template <class SC, class LO, class GO, class NO>
void ReplicatedInputOperator<SC, LO, GO, NO>::apply(const mv_type& X, mv_type& Y,
                                                    Teuchos::ETransp mode, SC alpha,
                                                    SC beta) const {
  requireApplyArguments(*rowMap_, X, Y, mode, operatorName() + "::apply");
  const std::size_t nv = X.getNumVectors();
  mv_type xFull(replicatedMap_, nv, false);
  xFull.doImport(X, *gather_, Tpetra::INSERT);
  const std::size_t nLocal = rowMap_->getNodeNumElements();
  mv_type ax(rowMap_, nv, false);
  {
    auto xv = xFull.getLocalViewHost(Tpetra::Access::ReadOnly);
    auto yv = ax.getLocalViewHost(Tpetra::Access::OverwriteAll);
    applyLocalRows(xv.data(), xv.stride(1), yv.data(), yv.stride(1), nv);
    (void)nLocal;
  }
  updateApplyResult(Y, alpha, ax, beta);
}

}  // namespace frach2
