// Builds the operator A_ij = K(x_i, x_j) V_j that "Operator/Type" names, for the
// fractional DD kernel of the discretisation.
#pragma once

#include "FracH2_Output.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <Teuchos_ParameterList.hpp>

#include <functional>
#include <string>

namespace frach2 {
struct ParticleSet;
namespace app {

struct OperatorBundle {
  Teuchos::RCP<const operator_type> A;
  std::string name;             ///< e.g. "Dense (exact)"
  std::size_t memoryBytes = 0;  ///< all ranks together
  std::string memoryDetail;     ///< per part, for the human summary
  /// Relative error of A x against direct kernel sums on sampled rows (0 for Dense).
  double sampledRelativeError = 0;
  /// What Operator/Automatic m did (empty: nothing), for the summary.
  std::string mNote;
  std::function<double(GlobalOrdinal)> diagonal;    ///< A_ii
  std::function<void(JsonObject&)> describe;        ///< operator statistics for the summary
};

OperatorBundle makeOperator(const Teuchos::ParameterList& params, const ParticleSet& particles, int dim,
                            double alpha, double smoothingLength, const Teuchos::RCP<const map_type>& rowMap);

}  // namespace app
}  // namespace frach2
