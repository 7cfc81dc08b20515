// Explicit instantiation of FracH2's Tpetra operators for the types Debian's
// Trilinos instantiates (FracH2_TpetraTypes.hpp).  Users include only _decl headers.
#include "FracH2_DenseOperator_def.hpp"
#include "FracH2_H2Operator_def.hpp"
#include "FracH2_BlockJacobi_def.hpp"
#include "FracH2_ApproximateInverse_def.hpp"

#include <string>

namespace frach2 {


template class ReplicatedInputOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class DiagonalInverseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class BlockJacobiOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
template class ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>;

Teuchos::RCP<const operator_type> negatedOperator(const Teuchos::RCP<const operator_type>& A) {
  if (A.is_null()) throw std::invalid_argument("negatedOperator: the operator is null");
  return Teuchos::rcp(new ScaledOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(A, -1.0));
}
template void requireSameMap<LocalOrdinal, GlobalOrdinal, Node>(
    const map_type&, const map_type&, const std::string&);

}  // namespace frach2
