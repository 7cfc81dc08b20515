#pragma once

#include "FracH2_GridFFTOperator_decl.hpp"

#include <Tpetra_Map.hpp>

#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace frach2 {

template <class Engine, class SC, class LO, class GO, class NO>
GridFFTOperator<Engine, SC, LO, GO, NO>::GridFFTOperator(const Teuchos::RCP<const map_type>& rowMap,
                                                         std::shared_ptr<const Engine> engine)
    : base_type(rowMap), engine_(std::move(engine)) {
  const std::string name = GridFFTEngineNames<Engine>::name;
  if (!engine_) throw std::invalid_argument(name + ": null engine");
  if (static_cast<GO>(engine_->size()) != this->globalSize())
    throw std::invalid_argument(name + ": the row map has " + std::to_string(this->globalSize()) +
                                " global entries but the " + name + "'s grid has " + std::to_string(engine_->size()) +
                                " points");
}

template <class Engine, class SC, class LO, class GO, class NO>
void GridFFTOperator<Engine, SC, LO, GO, NO>::applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal,
                                                             std::size_t ldy, std::size_t nv) const {
  static_assert(std::is_same<SC, double>::value, "GridFFTOperator: Scalar must be double");
  const std::size_t n = static_cast<std::size_t>(this->globalSize());
  const std::size_t nLocal = this->rowMap_->getNodeNumElements();
  // One rank holding rows 0 .. N-1 in order: the product straight into Y.
  if (nLocal == n && this->rowMap_->isContiguous() && this->rowMap_->getMinGlobalIndex() == 0) {
    engine_->apply(xFull, ldx, yLocal, ldy, nv);
    return;
  }
  // The whole product on every rank, then this rank's rows.
  std::vector<double> yFull(n * nv);
  engine_->apply(xFull, ldx, yFull.data(), n, nv);
  for (std::size_t i = 0; i < nLocal; ++i) {
    const std::size_t g = static_cast<std::size_t>(this->rowMap_->getGlobalElement(static_cast<LO>(i)));
    for (std::size_t c = 0; c < nv; ++c) yLocal[c * ldy + i] = yFull[c * n + g];
  }
}

template <class Engine, class SC, class LO, class GO, class NO>
std::string GridFFTOperator<Engine, SC, LO, GO, NO>::description() const {
  std::ostringstream os;
  os << GridFFTEngineNames<Engine>::className << ": N = " << this->getRangeMap()->getGlobalNumElements() << " on "
     << this->getRangeMap()->getComm()->getSize() << " rank(s); " << engine_->description() << ", "
     << engine_->memoryBytes() / 1e6 << " MB on every rank; x gathered on every rank per apply";
  return os.str();
}

}  // namespace frach2
