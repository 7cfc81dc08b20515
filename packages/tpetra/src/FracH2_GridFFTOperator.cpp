// Explicit instantiation of the grid FFT adapters (the exact FFT operator and the circulant
// preconditioner) for FracH2's Tpetra types (FracH2_TpetraTypes.hpp); their base,
// ReplicatedInputOperator, is instantiated in FracH2_TpetraOperators.cpp.
#include "FracH2_GridFFTOperator_def.hpp"
#include "FracH2_TpetraTypes.hpp"

namespace frach2 {
template class GridFFTOperator<ToeplitzGridOperator, Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class GridFFTOperator<CirculantPreconditioner, Scalar, LocalOrdinal, GlobalOrdinal, Node>;
}  // namespace frach2
