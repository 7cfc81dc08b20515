// The exact operator A = K diag(V) of a translation-invariant kernel on a uniform grid as a
// Tpetra::Operator, applied by FFT (ToeplitzGridOperator, packages/core): O(N log N) per vector
// and O(N) memory, no approximation.  On several ranks every rank holds the whole spectrum,
// gathers the input (ReplicatedInputOperator) and keeps its own rows of the product: simple and
// exact, not scalable in memory (each rank holds the whole spectrum, ~8 (2 Nx)^d bytes).
#pragma once

#include "FracH2_ReplicatedApply_decl.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"

#include <memory>
#include <string>

namespace frach2 {

template <class SC, class LO, class GO, class NO>
class FFTOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;

  /// rowMap: global indices 0 .. N-1 = the engine's point indices (any distribution over the
  /// ranks); engine: the FFT operator of the points (its size must be N).
  FFTOperator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const ToeplitzGridOperator> engine);

  std::string operatorName() const override { return "FFT operator"; }
  const ToeplitzGridOperator& engine() const { return *engine_; }
  /// Bytes this rank keeps (the whole spectrum and positions: every rank holds them).
  std::size_t localMemoryBytes() const { return engine_->memoryBytes(); }
  /// "frach2::FFTOperator: N = ..., the grid, the FFT sizes, bytes per rank" (Teuchos::Describable)
  std::string description() const override;

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const ToeplitzGridOperator> engine_;
};

}  // namespace frach2
