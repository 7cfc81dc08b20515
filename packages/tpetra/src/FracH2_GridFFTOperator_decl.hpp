// An FFT engine on a uniform grid as a Tpetra::Operator: the exact operator A = K diag(V) of a
// translation-invariant kernel (FFTOperator: ToeplitzGridOperator, packages/core: O(N log N) per
// vector, O(N) memory, no approximation) or the circulant preconditioner P^{-1} of -A
// (CirculantOperator: CirculantPreconditioner, Strang's or T. Chan's, for Belos' setLeftPrec /
// setRightPrec, "Preconditioner = Circulant").  Any map, any number of ranks: every rank holds the
// whole spectrum (~8 (2 Nx)^d bytes for the operator, ~8 m^d for the circulant), gathers the input
// (ReplicatedInputOperator) and keeps its own rows of the product: simple and exact, not scalable
// in memory.
#pragma once

#include "FracH2_CirculantPreconditioner.hpp"
#include "FracH2_ReplicatedApply_decl.hpp"
#include "FracH2_ToeplitzGridOperator.hpp"

#include <memory>
#include <string>

namespace frach2 {

/// The names an engine's adapter goes by (errors, description()).
template <class Engine>
struct GridFFTEngineNames;
template <>
struct GridFFTEngineNames<ToeplitzGridOperator> {
  static constexpr const char* name = "FFT operator";
  static constexpr const char* className = "frach2::FFTOperator";
};
template <>
struct GridFFTEngineNames<CirculantPreconditioner> {
  static constexpr const char* name = "Circulant preconditioner";
  static constexpr const char* className = "frach2::CirculantOperator";
};

template <class Engine, class SC, class LO, class GO, class NO>
class GridFFTOperator : public ReplicatedInputOperator<SC, LO, GO, NO> {
 public:
  using base_type = ReplicatedInputOperator<SC, LO, GO, NO>;
  using map_type = typename base_type::map_type;
  using engine_type = Engine;

  /// rowMap: global indices 0 .. N-1 = the engine's point indices (any distribution over the
  /// ranks); engine: the engine of the points (its size must be N).
  GridFFTOperator(const Teuchos::RCP<const map_type>& rowMap, std::shared_ptr<const Engine> engine);

  std::string operatorName() const override { return GridFFTEngineNames<Engine>::name; }
  const Engine& engine() const { return *engine_; }
  /// Bytes this rank keeps (the whole spectrum and positions: every rank holds them).
  std::size_t localMemoryBytes() const { return engine_->memoryBytes(); }
  /// "frach2::FFTOperator: N = ..., the grid, the FFT sizes, bytes per rank" (Teuchos::Describable)
  std::string description() const override;

 protected:
  void applyLocalRows(const SC* xFull, std::size_t ldx, SC* yLocal, std::size_t ldy,
                      std::size_t numVectors) const override;

 private:
  std::shared_ptr<const Engine> engine_;
};

/// The exact operator of a translation-invariant kernel on a uniform grid, by FFT.
template <class SC, class LO, class GO, class NO>
using FFTOperator = GridFFTOperator<ToeplitzGridOperator, SC, LO, GO, NO>;
/// The circulant preconditioner of -A on a uniform grid, by FFT.
template <class SC, class LO, class GO, class NO>
using CirculantOperator = GridFFTOperator<CirculantPreconditioner, SC, LO, GO, NO>;

}  // namespace frach2
