#include "FracH2_OperatorFactory.hpp"

#include "FracH2_Collective.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Map.hpp>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <sstream>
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
  if (type == "H2") {
    const auto& hp = params.sublist("Operator").sublist("H2");
    const H2Params h2 = h2ParamsFromList(hp, s);
    // Every rank builds the whole matrix (the distributed tree comes later).
    const bool compressed = hp.isParameter("Compression tolerance") && hp.get<double>("Compression tolerance") > 0;
    auto cstats = std::make_shared<CompressionStats>();
    auto K = collectively(comm, [&] {
      if (!compressed)
        return std::make_shared<const H2Matrix<HostDevice>>(
            buildH2Matrix<HostDevice>(particles.coords.data(), particles.size(), dim, kernel, h2));
      CompressionParams cp;
      cp.eps = hp.get<double>("Compression tolerance");
      cp.print_warning = false;  // reported once, below, by rank 0
      return std::make_shared<const H2Matrix<HostDevice>>(buildCompressedH2Matrix<HostDevice>(
          particles.coords.data(), particles.size(), dim, kernel, h2, cp, cstats.get()));
    });
    if (compressed && !cstats->tolerance_reached && comm.getRank() == 0)
      std::cerr << "frach2: warning: " << cstats->warning << std::endl;
    const auto st = K->structure();
    // Measured on 64 sampled rows (the compressed build measures it itself).
    b.sampledRelativeError = compressed ? cstats->measured_error
                                        : measureRelativeError(*K, kernel, particles.coords.data(),
                                                               particles.size(), dim, 64).first;
    const std::string png = hp.get<std::string>("Block structure PNG");
    // Rank 0 writes, every rank learns the outcome (a failed write must not leave the
    // other ranks waiting in the next collective).
    collectively(comm, [&] {
      if (!png.empty() && comm.getRank() == 0) writeBlockStructurePNG(K->clusterTree(), K->blockTree(), png);
    });
    b.A = Teuchos::rcp(new H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>(rowMap, K, particles.volumes));
    std::ostringstream eps;
    if (compressed) eps << "compressed to eps = " << hp.get<double>("Compression tolerance") << ", ";
    b.name = "H2 (" + eps.str() + "Chebyshev m = " + std::to_string(h2.cheb_points) + ", eta = " + std::to_string(h2.eta).substr(0, 4) +
             ", leaf " + std::to_string(h2.leaf_size) + ", " + std::to_string(st.num_levels) + " levels)";
    b.memoryBytes = static_cast<std::size_t>(st.memory.totalBytes());
    b.memoryDetail = " (dense " + std::to_string(st.memory.dense_bytes / 1000000) + " MB in " +
                     std::to_string(st.num_dense_stored_blocks) + " stored of " + std::to_string(st.num_dense_blocks) +
                     " blocks, low rank " +
                     std::to_string(st.memory.lowRankBytes() / 1000000) + " MB: bases " +
                     std::to_string(st.memory.basis_bytes / 1000000) + ", transfers " +
                     std::to_string(st.memory.transfer_bytes / 1000000) + ", couplings " +
                     std::to_string(st.memory.coupling_bytes / 1000000) + "; per rank" +
                     (compressed ? "; low rank before compression " +
                                       std::to_string(cstats->before.lowRankBytes() / 1000000) + " MB, max rank " +
                                       std::to_string(*std::max_element(cstats->rank_max.begin(), cstats->rank_max.end()))
                                 : std::string()) + ")";
    const double sampled = b.sampledRelativeError;
    b.describe = [st, compressed, cstats, sampled](JsonObject& j) {
      j.set("type", "H2").set("sampled_relative_error", sampled).set("levels", st.num_levels).set("leaves", static_cast<long long>(st.num_leaves))
          .set("chebyshev_points", st.cheb_points).set("eta", st.eta)
          .set("coupling_blocks", static_cast<long long>(st.num_coupling_blocks))
          .set("dense_blocks", static_cast<long long>(st.num_dense_blocks))
          .set("dense_stored_blocks", static_cast<long long>(st.num_dense_stored_blocks))
          .set("sparsity_constant", static_cast<long long>(st.sparsity_constant))
          .set("dense_bytes", static_cast<long long>(st.memory.dense_bytes))
          .set("basis_bytes", static_cast<long long>(st.memory.basis_bytes))
          .set("transfer_bytes", static_cast<long long>(st.memory.transfer_bytes))
          .set("coupling_bytes", static_cast<long long>(st.memory.coupling_bytes))
          .set("low_rank_bytes", static_cast<long long>(st.memory.lowRankBytes()));
      if (!compressed) return;
      auto& c = j.object("compression");
      c.set("tolerance", cstats->eps).set("error_bound", cstats->error_bound)
          .set("measured_error", cstats->measured_error).set("tolerance_reached", cstats->tolerance_reached)
          .set("low_rank_bytes_before", static_cast<long long>(cstats->before.lowRankBytes()))
          .set("low_rank_bytes_after", static_cast<long long>(cstats->after.lowRankBytes()))
          .set("interpolation_seconds", cstats->interpolationSeconds())
          .set("compression_seconds", cstats->compressionSeconds());
      std::string mx, mn, mean;
      for (std::size_t l = 0; l < cstats->rank_max.size(); ++l) {
        mx += (l ? " " : "") + std::to_string(cstats->rank_max[l]);
        mn += (l ? " " : "") + std::to_string(cstats->rank_min[l]);
        mean += (l ? " " : "") + std::to_string(static_cast<int>(std::lround(cstats->rank_mean[l])));
      }
      c.set("rank_max_per_level", mx).set("rank_min_per_level", mn).set("rank_mean_per_level", mean);
    };
    return b;
  }
  throw std::invalid_argument("Operator/Type = \"" + type + "\" is not available in this build");
}

}  // namespace app
}  // namespace frach2
