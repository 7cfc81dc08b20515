#include "FracH2_OperatorFactory.hpp"

#include "FracH2_Collective.hpp"
#include "FracH2_CommPartExchange.hpp"
#include "FracH2_DenseOperator_decl.hpp"
#include "FracH2_GridFFTOperator_decl.hpp"
#include "FracH2_H2Build.hpp"
#include "FracH2_H2Compress.hpp"
#include "FracH2_DistributedH2Operator_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_KernelOperator.hpp"
#include "FracH2_DDKernel.hpp"
#include "FracH2_ParticleSet.hpp"

#include <Teuchos_CommHelpers.hpp>
#include <Tpetra_Map.hpp>

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace frach2 {
namespace app {

// Operator/Automatic m: the library's rule (kAutomaticMMargin, kAutomaticMTries, kAutomaticMMinTolerance in
// FracH2_KernelOperator.hpp).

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
    // The library's factories (FracH2_KernelOperator.hpp) build all three operator types.
    auto dense = collectively(comm, "build", [&] { return createDenseKernelOperator(rowMap, particles, kernel); });
    std::size_t local = dense->localMemoryBytes(), global = 0;
    Teuchos::reduceAll(comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
    b.A = dense;
    b.name = "Dense (exact N x N)";
    b.memoryBytes = global;
    b.describe = [global](JsonObject& j) { j.set("type", "Dense").set("dense_bytes", static_cast<long long>(global)); };
    return b;
  }
  if (type == "FFT") {
    // The whole spectrum on every rank (built alike on each; an error is every rank's).
    auto op = collectively(comm, "build", [&] {
      try {
        return createFFTKernelOperator(rowMap, particles, kernel, "Operator/Type = FFT");
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(std::string(e.what()) + "; the particle set is " + particles.description +
                                    ": Operator/Type = FFT needs a uniform grid of equal volumes (Discretization/"
                                    "Particles = Grid, or a file of such points); use Dense or H2 for other particle sets");
      }
    });
    const ToeplitzGridOperator* engine = &op->engine();
    const std::size_t local = op->localMemoryBytes();
    std::size_t global = 0;
    Teuchos::reduceAll(comm, Teuchos::REDUCE_SUM, local, Teuchos::outArg(global));
    const auto& m = engine->fftSize();
    std::string sizes;
    for (int k = 0; k < dim; ++k) sizes += (k ? " x " : "") + std::to_string(m[k]);
    b.A = op;
    b.name = "FFT (exact, " + engine->grid().describe() + ", circulant " + sizes + ")";
    b.memoryBytes = global;
    auto mb = [](std::size_t bytes) {
      std::ostringstream os;
      os << std::setprecision(3) << bytes / 1e6 << " MB";
      return os.str();
    };
    b.memoryDetail = " (spectrum and point positions " + mb(engine->memoryBytes()) +
                     (comm.getSize() > 1 ? " on each of the " + std::to_string(comm.getSize()) + " ranks" : std::string()) +
                     "; each apply allocates " + mb(engine->applyWorkBytes()) + ")";
    const long long work = static_cast<long long>(engine->applyWorkBytes());
    const bool realSpectrum = engine->realSpectrum();
    b.describe = [local, sizes, work, realSpectrum](JsonObject& j) {
      j.set("type", "FFT").set("fft_size", sizes).set("bytes_per_rank", static_cast<long long>(local))
          .set("apply_work_bytes", work).set("real_spectrum", realSpectrum);
    };
    return b;
  }
  if (type == "H2") {
    const auto& hp = params.sublist("Operator").sublist("H2");
    // The library's factory (createKernelOperator, FracH2_KernelOperator.hpp) builds it: validated
    // H2 list, the Cuda placement refused before the build, each rank its part on several ranks,
    // the measured error and Operator/Automatic m (rebuilt with m + 2 where the tolerance is missed).
    Teuchos::ParameterList libraryList(hp);
    libraryList.remove("Block structure PNG", false);  // (frach2's own output)
    libraryList.validateParametersAndSetDefaults(*H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters());
    const KernelOperator op = createKernelOperator(rowMap, particles, kernel, s, libraryList,
                                                   params.sublist("Operator").get<bool>("Automatic m"));
    const double eps = libraryList.get<double>("Compression tolerance");
    const bool compressed = op.compressed;
    const bool distributed = comm.getSize() > 1;
    const bool builtAsParts = distributed;  // (on several ranks each rank builds only its part)
    CommPartExchange exchange(rowMap->getComm());
    auto cstats = std::make_shared<CompressionStats>(op.compression);
    H2Params h2 = h2ParamsFromList(libraryList, s);
    h2.cheb_points = op.chebyshevPoints;
    b.mNote = op.automaticMNote;
    if (comm.getRank() == 0)
      for (const auto& w : op.warnings)
        std::cerr << "frach2: warning: " << w
                  << (params.sublist("Operator").get<bool>("Automatic m") || eps < kAutomaticMMinTolerance
                          ? ""
                          : " (or set Operator/Automatic m = true)")
                  << std::endl;
    const std::shared_ptr<const H2Matrix<HostDevice>> K = op.A->partPtr();
    auto st = K->structure();
    if (builtAsParts) {  // no rank has the whole matrix: its parts' sizes, added
      std::vector<double> m = {double(st.memory.dense_bytes), double(st.memory.basis_bytes),
                               double(st.memory.transfer_bytes), double(st.memory.coupling_bytes),
                               double(st.memory.index_bytes), double(st.num_dense_stored_blocks)};
      exchange.sumAll(m);
      st.num_dense_stored_blocks = static_cast<std::int64_t>(m[5]);  // (stored in all parts together)
      st.memory.dense_bytes = static_cast<std::int64_t>(m[0]);
      st.memory.basis_bytes = static_cast<std::int64_t>(m[1]);
      st.memory.transfer_bytes = static_cast<std::int64_t>(m[2]);
      st.memory.coupling_bytes = static_cast<std::int64_t>(m[3]);
      st.memory.index_bytes = static_cast<std::int64_t>(m[4]);
    }
    // FRACH2_TRACE_COMPRESSION=1: the compression's own report (ranks per level, the phases'
    // seconds, blocks evaluated) on stderr, rank 0 (benchmarks/paper/README.md uses it).
    if (compressed && comm.getRank() == 0) {
      const char* trace = std::getenv("FRACH2_TRACE_COMPRESSION");
      if (trace != nullptr && std::string(trace) == "1") std::cerr << cstats->summary();
    }
    b.sampledRelativeError = op.sampledError;  // (64 sampled rows against direct kernel sums)
    const std::string png = hp.get<std::string>("Block structure PNG");
    // Rank 0 writes, every rank learns the outcome (a failed write must not leave the
    // other ranks waiting in the next collective).
    collectively(comm, "output", [&] {
      if (!png.empty() && comm.getRank() == 0) writeBlockStructurePNG(K->clusterTree(), K->blockTree(), png);
    });
    std::string partNote;
    double largestPart = 0;
    const auto D = op.A;  // (this rank's part; Operator/H2/Execution space already placed it)
    if (D->deviceMatrix() && comm.getRank() == 0) std::cout << "  operator on the device: " << D->deviceMatrix()->description() << "\n";
    b.A = D;
    if (distributed) {
      double mine = static_cast<double>(D->exchangeStats().stored_bytes), largest = 0;
      Teuchos::reduceAll(comm, Teuchos::REDUCE_MAX, 1, &mine, &largest);
      largestPart = largest;
      std::ostringstream os;
      os << "; distributed over " << comm.getSize() << " ranks: largest part " << std::fixed << std::setprecision(1)
         << largest / 1e6 << " MB";
      partNote = os.str();
    }
    std::ostringstream epsText;
    if (compressed) epsText << "compressed to eps = " << eps << ", ";
    b.name = "H2 (" + epsText.str() + "Chebyshev m = " + std::to_string(h2.cheb_points) + ", eta = " + std::to_string(h2.eta).substr(0, 4) +
             ", leaf " + std::to_string(h2.leaf_size) + ", " + std::to_string(st.num_levels) + " levels)";
    b.memoryBytes = static_cast<std::size_t>(st.memory.totalBytes());
    b.memoryDetail = " (dense " + std::to_string(st.memory.dense_bytes / 1000000) + " MB in " +
                     std::to_string(st.num_dense_stored_blocks) + " stored of " + std::to_string(st.num_dense_blocks) +
                     " blocks, low rank " +
                     std::to_string(st.memory.lowRankBytes() / 1000000) + " MB: bases " +
                     std::to_string(st.memory.basis_bytes / 1000000) + ", transfers " +
                     std::to_string(st.memory.transfer_bytes / 1000000) + ", couplings " +
                     std::to_string(st.memory.coupling_bytes / 1000000) + (builtAsParts ? "; the " + std::to_string(comm.getSize()) + " parts added (built on their ranks)"
                                  : "") +
                     (compressed ? "; low rank before compression " +
                                       std::to_string(cstats->before.lowRankBytes() / 1000000) + " MB, max rank " +
                                       std::to_string(*std::max_element(cstats->rank_max.begin(), cstats->rank_max.end()))
                                 : std::string()) + partNote + ")";
    const double sampled = b.sampledRelativeError;
    const int ranks = comm.getSize();
    const std::string device = D->deviceMatrix() ? D->deviceMatrix()->description() : std::string();
    b.describe = [st, compressed, cstats, sampled, distributed, largestPart, ranks, device](JsonObject& j) {
      j.set("type", "H2").set("sampled_relative_error", sampled)
          .set("execution_space", device.empty() ? "Host" : "Cuda");
      if (!device.empty()) j.set("device", device);
      j
          .set("ranks", static_cast<long long>(ranks))
          .set("largest_part_bytes", distributed ? largestPart : static_cast<double>(st.memory.totalBytes())).set("levels", st.num_levels).set("leaves", static_cast<long long>(st.num_leaves))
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
          .set("weights", std::string(cstats->gram_weights ? "Gram" : "QR"))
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
