#include "FracH2_OperatorFactory.hpp"

#include "FracH2_Collective.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Map.hpp>

#include <stdexcept>

namespace frach2 {
namespace app {

OperatorBundle makeOperator(const Teuchos::ParameterList& params, const ParticleSet& particles, int dim,
                            double alpha, double s, const Teuchos::RCP<const map_type>& rowMap) {
  const std::string type = params.sublist("Operator").get<std::string>("Type");
  const auto& comm = *rowMap->getComm();
  const DDKernel<> kernel(dim, alpha, s);
  OperatorBundle b;
  const ParticleSet* ps = &particles;
  b.diagonal = [kernel, ps, dim](GlobalOrdinal i) {
    const double* x = ps->coords.data() + i * dim;
    return kernel(x, x) * ps->volumes[i];
  };
  if (type == "Dense") {
    using Dense = DenseOperator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
    const std::int64_t n = particles.size();
    auto dense = collectively(comm, [&] {
      return Teuchos::rcp(new Dense(rowMap, [&](GlobalOrdinal i, double* row) {
        const double* xi = particles.coords.data() + i * dim;
        for (std::int64_t j = 0; j < n; ++j)
          row[j] = kernel(xi, particles.coords.data() + j * dim) * particles.volumes[j];
      }));
    });
    std::size_t local = dense->localMemoryBytes(), global = 0;
    Teuchos::reduceAll(comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
    b.A = dense;
    b.name = "Dense (exact N x N)";
    b.memoryBytes = global;
    b.describe = [global](JsonObject& j) { j.set("type", "Dense").set("dense_bytes", static_cast<long long>(global)); };
    return b;
  }
  throw std::invalid_argument("Operator/Type = \"" + type + "\" is not available in this build");
}

}  // namespace app
}  // namespace frach2
