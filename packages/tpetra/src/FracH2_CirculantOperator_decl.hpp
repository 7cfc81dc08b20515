// The circulant preconditioner P^{-1} of -A (CirculantPreconditioner, packages/core: Strang's or
// T. Chan's circulant on a uniform grid, applied by FFT) as a Tpetra::Operator, for Belos'
// setLeftPrec / setRightPrec ("Preconditioner = Circulant").  Any map, any number of ranks: every
// rank holds the whole spectrum (~8 m^d bytes), gathers the input (ReplicatedInputOperator) and
// keeps its own rows of the product.
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"
#include "FracH2_CirculantPreconditioner.hpp"

#include <memory>
#include <string>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class CirculantOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;

  /// rowMap: global indices 0 .. N-1 = the engine's point indices (any distribution over the
  /// ranks); engine: the circulant preconditioner of the points (its size must be N).
  CirculantOperator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const CirculantPreconditioner> engine);

  std::string operatorName() const override { return "Circulant preconditioner"; }
  const CirculantPreconditioner& engine() const { return *engine_; }
  /// Bytes this rank keeps (the whole 1/lambda and positions: every rank holds them).
  std::size_t localMemoryBytes() const { return engine_->memoryBytes(); }
  /// "frach2::CirculantOperator: N = ..., the grid, the FFT sizes, bytes per rank" (Teuchos::Describable)
  std::string description() const override;

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const CirculantPreconditioner> engine_;
};

}  // namespace frach2
