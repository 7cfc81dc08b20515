// Explicit instantiation of the circulant preconditioner's Tpetra adapter for FracH2's Tpetra types
// (FracH2_TpetraTypes.hpp); its base, ReplicatedInputOperator, is instantiated in
// FracH2_TpetraOperators.cpp.
#include "FracH2_CirculantOperator_def.hpp"
#include "FracH2_TpetraTypes.hpp"

namespace frach2 {
template class CirculantOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
}  // namespace frach2
